"""A run's durable records: one SQLite file a run (``run.db``), written as things happen.

Each wire's record is written when the wire begins (state ``in_progress``) and again when it
ends (``done``, its outcome and reason), each in its own transaction; so are the run's events
(a skill's failure, a phase reached such as ``locate_holes``, a peak force, a safety trip),
each with the cell's state as the cell itself reports it (gripper, fixture, robot position),
and -- on a simulated cell -- the simulated world's physical state (the pins in holes and
their depths, the connector's pose, what the fingers hold). The database runs in WAL mode
with ``synchronous=FULL``: a committed record survives ``kill -9`` and a power cut, so a
crash loses at most the wire in progress (whose ``in_progress`` row says which it was).
``results.json`` is written from these records at the end (:func:`pinsert.app.jobs.run_job`).

Why SQLite: it is in the standard library, a commit is atomic and durable, one file holds
a run, and many runs' files can be queried together (``ATTACH``) with plain SQL. See
``docs/records.md``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

DB_NAME = "run.db"
"""The file name of a run's records, in the run's directory."""

SCHEMA = """
CREATE TABLE IF NOT EXISTS run (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS wires (
    seq INTEGER PRIMARY KEY,          -- 1, 2, ... in the order the wires began
    hole INTEGER NOT NULL,
    state TEXT NOT NULL,              -- in_progress | done
    inserted INTEGER NOT NULL DEFAULT 0,
    reason TEXT,
    peak_force_n REAL NOT NULL DEFAULT 0,
    started_at REAL NOT NULL,
    finished_at REAL,
    start_tick INTEGER NOT NULL,
    end_tick INTEGER,
    failures TEXT NOT NULL DEFAULT '[]',
    truth TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,                  -- cell time, s
    tick INTEGER NOT NULL,
    wire INTEGER,                     -- wires.seq, or NULL outside a wire
    kind TEXT NOT NULL,               -- wire_begin | wire_end | failure | phase | peak | trip | run_end
    detail TEXT NOT NULL DEFAULT '{}',
    cell TEXT NOT NULL DEFAULT '{}'   -- the cell's state as it reports it
);
CREATE TABLE IF NOT EXISTS world (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,
    event INTEGER REFERENCES events(id),
    state TEXT NOT NULL               -- the simulated world's physical state (truth)
);
CREATE TABLE IF NOT EXISTS taught (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,                  -- cell time, s
    tick INTEGER NOT NULL,
    kind TEXT NOT NULL,               -- reference | holes
    value TEXT NOT NULL               -- what the cell measured (pinsert.app.carry): pixels, robot mm
);
"""


def _json(value: Any) -> str:
    """JSON for a record: non-finite numbers become null (the reader must read what is written)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if v is None or isinstance(v, bool | int | float | str):
            return v
        return str(v)

    return json.dumps(clean(value), allow_nan=False)


class RunStore:
    """The records of one run, in ``directory/run.db``.

    Args:
        directory: The run's directory (created if missing).
        cell_state: Called for every event: the cell's state as it reports it (a dict).
        world_state: Called at each wire's begin and end and at the run's end: the simulated
            world's physical state (None on a real cell).
    """

    def __init__(self, directory: str | Path, cell_state: Any = None, world_state: Any = None) -> None:
        self.path = Path(directory) / DB_NAME
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, isolation_level=None)  # autocommit: each statement its transaction
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)
        self._cell_state = cell_state
        self._world_state = world_state
        self.seq: int | None = None
        self._world_key: Any = None
        self.world_key: Any = None
        """Called after every tick (:meth:`watch`): a cheap summary of the world's physical state
        (pins in holes, connector, grasp); a change is recorded with the whole state at once."""

    def close(self) -> None:
        """Close the database (safe twice)."""
        try:
            self.db.close()
        except sqlite3.Error:
            log.exception("closing %s", self.path)

    def set_meta(self, **values: Any) -> None:
        """Record facts about the run (job, seed, cell, status, reason, ...)."""
        with self.transaction():
            self.db.executemany("INSERT OR REPLACE INTO run(key, value) VALUES (?, ?)",
                                [(k, _json(v)) for k, v in values.items()])

    def meta(self) -> dict[str, Any]:
        """The run's facts."""
        return {k: json.loads(v) for k, v in self.db.execute("SELECT key, value FROM run")}

    def wire_begin(self, entry: Any, tick: int) -> None:
        """A wire began: its ``in_progress`` row and a ``wire_begin`` event (with the world's state)."""
        cur = self.db.execute(
            "INSERT INTO wires(hole, state, started_at, start_tick) VALUES (?, 'in_progress', ?, ?)",
            (int(entry.hole), float(entry.started_at), int(entry.start_tick)))
        self.seq = cur.lastrowid
        self.event("wire_begin", entry.started_at, tick, {"hole": entry.hole}, world=True)

    def wire_end(self, entry: Any, tick: int) -> None:
        """A wire ended: its row ``done`` with outcome, reason and truth, and a ``wire_end`` event."""
        if self.seq is None:
            return
        self.db.execute(
            "UPDATE wires SET state='done', inserted=?, reason=?, peak_force_n=?, finished_at=?, end_tick=?, "
            "failures=?, truth=? WHERE seq=?",
            (int(bool(entry.inserted)), entry.reason, float(entry.peak_force_n), entry.finished_at,
             entry.end_tick, _json(entry.failures), _json(entry.truth), self.seq))
        self.event("wire_end", entry.finished_at or 0.0, tick,
                   {"hole": entry.hole, "inserted": bool(entry.inserted), "reason": entry.reason}, world=True)
        self.seq = None

    def event(self, kind: str, t: float, tick: int, detail: dict[str, Any] | None = None, *,
              world: bool = False) -> None:
        """Record one event (and, with ``world``, the simulated world's state after it)."""
        cell = self._call(self._cell_state)
        state = self._call(self._world_state) if world else None
        with self.transaction():  # the event and the world's state after it: both on disk, or neither
            cur = self.db.execute("INSERT INTO events(t, tick, wire, kind, detail, cell) VALUES (?, ?, ?, ?, ?, ?)",
                                  (float(t), int(tick), self.seq, kind, _json(detail or {}), _json(cell or {})))
            if state is not None:
                self.db.execute("INSERT INTO world(t, event, state) VALUES (?, ?, ?)",
                                (float(t), cur.lastrowid, _json(state)))

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        """One transaction around several statements (the connection autocommits each statement alone)."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def watch(self, runner: Any = None) -> None:
        """A post-tick handler: record the world's physical state in the tick it changes.

        A pin left in a hole, a connector placed, a pin grasped or let go is on disk one tick
        after it happens, not only at the next wire's end.
        """
        if self.world_key is None:
            return
        key = self.world_key()
        if key != self._world_key:
            first = self._world_key is None
            self._world_key = key
            if not first:
                clock = getattr(runner, "clock", None)
                self.event("world", clock.now() if clock is not None else 0.0, getattr(runner, "ticks", 0),
                           {"pins": key[0], "connector": key[1] is not None, "holding": key[2],
                            **({"in_hole": key[3]} if len(key) > 3 and key[3] is not None else {})}, world=True)

    def taught(self, kind: str, t: float, tick: int, value: dict[str, Any]) -> None:
        """Record what the cell taught itself (``reference``, ``holes``), in its own transaction."""
        with self.transaction():
            self.db.execute("INSERT INTO taught(t, tick, kind, value) VALUES (?, ?, ?, ?)",
                            (float(t), int(tick), kind, _json(value)))

    def last_taught(self, kind: str) -> dict[str, Any] | None:
        """The latest record of ``kind`` the cell taught itself (None: none)."""
        row = self.db.execute("SELECT value FROM taught WHERE kind=? ORDER BY id DESC LIMIT 1", (kind,)).fetchone()
        return json.loads(row[0]) if row else None

    def wires(self) -> list[dict[str, Any]]:
        """Every wire's record, in the order they began."""
        cols = ("seq", "hole", "state", "inserted", "reason", "peak_force_n", "started_at", "finished_at",
                "start_tick", "end_tick", "failures", "truth")
        rows = self.db.execute(f"SELECT {', '.join(cols)} FROM wires ORDER BY seq").fetchall()
        out = []
        for row in rows:
            d = dict(zip(cols, row, strict=True))
            d["inserted"] = bool(d["inserted"])
            d["failures"] = json.loads(d["failures"])
            d["truth"] = json.loads(d["truth"])
            out.append(d)
        return out

    def last_world(self) -> dict[str, Any] | None:
        """The simulated world's last recorded state (None: none recorded)."""
        row = self.db.execute("SELECT state FROM world ORDER BY id DESC LIMIT 1").fetchone()
        return json.loads(row[0]) if row else None

    @staticmethod
    def _call(fn: Any) -> Any:
        if fn is None:
            return None
        try:
            return fn()
        except Exception as exc:  # a record must never stop the run: say what is missing instead
            log.warning("state for the run's records not available: %s", exc)
            return {"unavailable": str(exc)}


def cell_state(cell: Any) -> dict[str, Any]:
    """The cell's state as the cell reports it (no simulator truth): gripper, fixture, robot position."""
    out: dict[str, Any] = {"wall": time.time()}
    for name, get in (("gripper", lambda: cell.gripper.state()), ("fixture", lambda: cell.stations.fixture_state()),
                      ("robot", lambda: [cell.robot.position().x, cell.robot.position().y, cell.robot.position().z])):
        try:
            value = get()
            out[name] = getattr(value, "value", getattr(value, "name", value))
        except Exception as exc:
            out[name] = f"unavailable: {exc}"
    return out


def world_state(oracle: Any) -> dict[str, Any]:
    """The simulated world's physical state from its oracle: pins in holes, connector pose, grasp.

    With a world that saves itself (:meth:`pinsert.hal.sim.world.World.physical_state`): also the
    axes, the fingers and the random streams, what a resumed run restores.
    """
    world = getattr(oracle, "world", None)
    if world is not None and hasattr(world, "physical_state"):
        state: dict[str, Any] = world.physical_state()
        state["depth_mm"] = oracle.insertion_depth()
        return state
    conn = oracle.connector()
    grasp = oracle.grasp()
    return {
        "t": oracle.now(),
        "pins": [{"hole": p.hole, "pin_type": p.pin_type, "depth_mm": p.depth, "seated": p.seated,
                  "entry_error_mm": p.entry_error, "t": p.t} for p in oracle.inserted()],
        "connector": None if conn is None else {"layout": conn.layout.name, "centre": [float(x) for x in conn.centre],
                                                "rotation_deg": float(conn.rotation_deg)},
        "grasp": None if grasp is None else {k: v for k, v in vars(grasp).items() if not k.startswith("_")},
        "depth_mm": oracle.insertion_depth(),
    }


def attach(directory: str | Path, journal: Any, cell: Any, oracle: Any, tick: Any) -> RunStore:
    """A run's store in ``directory``, fed by ``journal``'s wire and event callbacks.

    Args:
        directory: The run's directory.
        journal: The run's :class:`~pinsert.app.journal.Journal`.
        cell: The cell (its own state goes with every event).
        oracle: The simulator's oracle (the world's physical state), or None on a real cell.
        tick: A callable returning the runner's current tick number.
    """
    store = RunStore(directory, cell_state=lambda: cell_state(cell),
                     world_state=(lambda: world_state(oracle)) if oracle is not None else None)
    world = getattr(oracle, "world", None)
    if world is not None:
        store.world_key = lambda: (len(world.inserted), id(world.connector) if world.connector else None,
                                   world.grasp is not None,
                                   world.grasp.captured_hole if world.grasp is not None else None)
    journal.on_wire_begin.append(lambda e: store.wire_begin(e, tick()))
    journal.on_wire_end.append(lambda e: store.wire_end(e, tick()))
    journal.on_event.append(lambda kind, detail: store.event(kind, journal.clock.now(), tick(), detail))
    return store


def write_json_atomically(path: Path, value: Any) -> None:
    """Write ``value`` as JSON to ``path`` through a temporary file and a rename (never half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w") as f:
        f.write(json.dumps(value, indent=2))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
