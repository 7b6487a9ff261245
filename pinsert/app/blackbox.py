"""The black box: what a failed skill had seen, kept in the run directory.

While a run goes on, a :class:`~pinsert.app.tape.Tape` keeps a bounded ring buffer of **what the skills
received** from the cell: the camera frames they grabbed, the force samples, axis positions
and states, beam states and light settings they read or set, and the commands they gave. It
records at the HAL boundary: :func:`~pinsert.app.tape.tap_cell` wraps every device of a cell in a recording
proxy that calls the device exactly as the skill did, once, and notes the answer. Nothing is
read again (reading a simulated device renders frames and draws noise: an extra read would
change the run), so a run with the black box is the run without it.

When a skill ends FAILURE (its own ``update()`` said so: not when it is halted, and not a
composite failing because its child did; :class:`pinsert.skills.base.CellSkill` calls
:meth:`BlackBox.skill_failed`), the box writes ``RUN_DIR/blackbox/<tick>-<node>/``:

* ``frame-<number>.png``: the last frames the skill's cell handed out (newest last), annotated
  with what the skill found (``CellSkill.annotations()``: strips, tip, holes, reference);
* ``signals.csv``: the last seconds of every signal read, one row per time, a column per signal
  (``force1``, ``robot.y``, ``robot.y.state``, ``platform.beam1``, ``back_light``, ...), empty
  where nothing was read at that time;
* ``commands.csv``: the last commands given and device errors met (time, device, call, detail);
* ``account.json``: the skill's name, path, tick, time, wire, reason, phase, parameters, inputs
  and measurements (``CellSkill.account()``).

and appends one line to ``RUN_DIR/blackbox/index.jsonl``::

    {"tick": N, "t": seconds, "node": "Root > ... > Skill", "node_id": ID, "wire": "W1" or null,
     "dir": "blackbox/<name>", "files": ["account.json", ...]}

``files`` are names inside ``dir``; ``node`` is the path as ``pinsert show`` writes it and
``node_id`` the node's index in the tick log's header. Bounds (:data:`BLACKBOX`, the cell
config's ``options.blackbox``): frames per entry, the first ``first`` entries of a run and then
only the latest one (it replaces the previous latest, and the index is rewritten), and the
bytes a run's black box may take (an entry that would pass it is written without its frames,
or not at all).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import re
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pinsert.app.tape import Tape, tap_cell
from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import Boolean, Integer, Number, Section, Values
from pinsert.bt.ticklog import structure
from pinsert.bt.values import summarise
from pinsert.hal.interfaces import Cell

log = logging.getLogger(__name__)

FOLDER = "blackbox"
"""The black box's folder inside a run directory."""
INDEX = "index.jsonl"
"""Its index: one JSON line per entry."""

BLACKBOX = Section(
    {
        "enabled": Boolean(True, doc="keep a black box for every failed skill"),
        "seconds": Number(2.0, gt=0.0, max=60.0, unit="s", doc="how far back signals.csv and commands.csv go"),
        "frames": Integer(3, min=0, max=30, doc="camera frames per entry (the newest the skills received)"),
        "first": Integer(5, min=0, max=10_000, doc="entries kept from a run's start; after them only the latest "
                                                   "failure is kept"),
        "max_bytes": Integer(8_000_000, min=0, max=10_000_000_000, unit="bytes",
                             doc="what a run's black box may take on disk (an entry past it loses its frames, then "
                                 "is left out)"),
        "scale": Integer(2, min=1, max=4, doc="enlargement of the saved frames (as the debug frames)"),
        "trace_hz": Number(100.0, min=0.0, max=1000.0, unit="Hz",
                           doc="rows a second of the run's whole signal trace, signals.jsonl (pinsert.app.trace: "
                               "what the skills read, for pinsert view); 0: none"),
    },
    title="options.blackbox",
    doc="the black box of failed skills (pinsert.app.blackbox): bounds of what a run keeps",
)
"""The declaration of the cell config's ``options.blackbox`` section."""


@dataclass(frozen=True)
class Settings:
    """The black box's bounds (see :data:`BLACKBOX`)."""

    enabled: bool = True
    seconds: float = 2.0
    frames: int = 3
    first: int = 5
    max_bytes: int = 8_000_000
    scale: int = 2
    trace_hz: float = 100.0

    @classmethod
    def from_options(cls, options: Any) -> Settings:
        """The settings of a cell's ``options`` (its ``blackbox`` section, defaults where absent).

        Raises:
            ConfigError: the section is malformed, at its FILE:LINE:COL when it came from a file.
        """
        raw = options.get("blackbox") if isinstance(options, dict) else None
        if raw is None:
            return cls()
        where = getattr(raw, "loc", None) or Location("<cell options>")
        v: Values = BLACKBOX.read(yamlio.to_locdict(raw, where), where, "options.blackbox")
        return cls(enabled=v.enabled, seconds=float(v.seconds), frames=int(v.frames), first=int(v.first),
                   max_bytes=int(v.max_bytes), scale=int(v.scale), trace_hz=float(v.trace_hz))


# -- the box: entries for failed skills ----------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    """One written entry: its index line and the bytes its files take."""

    line: dict[str, Any]
    size: int


class BlackBox:
    """Records what the skills receive and writes an entry for every failed skill (see the module docstring).

    Args:
        out_dir: The run directory (entries go to ``out_dir/blackbox/``).
        clock: The cell's clock.
        settings: The bounds (default :class:`Settings`).
        tick: The runner's current tick number (set :attr:`tick` once the runner exists).
        wire: The name of the wire in progress, or None.
    """

    def __init__(
        self,
        out_dir: str | Path,
        clock: Any,
        settings: Settings | None = None,
        *,
        tick: Callable[[], int] | None = None,
        wire: Callable[[], str | None] | None = None,
    ) -> None:
        self.settings = settings or Settings()
        self.folder = Path(out_dir) / FOLDER
        self.clock = clock
        self.tape = Tape(clock, self.settings.seconds, self.settings.frames)
        self.tick: Callable[[], int] = tick or (lambda: 0)
        self.wire: Callable[[], str | None] = wire or (lambda: None)
        self.entries: list[Entry] = []
        self.failures = 0
        """Every skill failure seen (written or not)."""
        self.dropped = 0
        """Failures not kept (past ``first``, replaced by a later one, or over the byte budget)."""
        self._ids: dict[int, int] = {}
        self._root: Any = None
        self.stop_reason: str | None = None
        """While :meth:`run_stopped` writes: the stop that ended the run (the entries' cause)."""

    def cell_for_skills(self, cell: Cell) -> Cell:
        """The cell to hand the skills (``setup(cell=...)``): every call they make is recorded."""
        return tap_cell(cell, self.tape)

    @property
    def size(self) -> int:
        """Bytes the kept entries take."""
        return sum(e.size for e in self.entries)

    # -- the skill's side -----------------------------------------------------------------------
    def skill_failed(self, skill: Any) -> None:
        """A skill's ``update()`` returned FAILURE: write its entry (within the bounds). Never raises."""
        self.failures += 1
        try:
            self._record(skill)
        except Exception as exc:  # the black box must never break the run
            log.warning("black box: could not record the failure of %s: %s", getattr(skill, "name", skill), exc)

    def run_stopped(self, runner: Any, reason: str) -> None:
        """A Runner ``on_stop`` handler: an entry for each skill a safety stop or a device fault stopped.

        The entries are of the skills running when the stop came; their account names the cause.
        Never raises.

        A skill that is halted by its tree leaves no entry; one stopped with the whole run by a dead
        sensor, a gone camera, an unexpected contact or an axis fault does: that is when a person
        most needs to see what the cell saw.
        """
        self.stop_reason = reason
        try:
            for skill in runner.running_leaves():
                if getattr(skill, "blackbox", None) is self:  # a cell skill of this run
                    self.skill_failed(skill)
        except Exception as exc:  # the black box must never break the run
            log.warning("black box: could not record the stopped skills: %s", exc)
        finally:
            self.stop_reason = None

    def _record(self, skill: Any) -> None:
        s = self.settings
        replacing = self.entries[-1] if len(self.entries) > s.first else None  # the latest gives way to this one
        tick, t = int(self.tick()), float(self.clock.now())
        node_id, path = self._where(skill)
        name = f"{tick}-{_slug(skill.name)}"
        folder, n = self.folder / name, 1
        while folder.exists():  # the same node at the same tick of an earlier part of the run (a resume)
            n += 1
            folder = self.folder / f"{name}-{n}"
        name = folder.name
        budget = s.max_bytes - self.size + (replacing.size if replacing is not None else 0)
        files = self._write(folder, skill, tick, t, node_id, path, budget)
        if files is None:
            self.dropped += 1
            log.warning("black box: %s at tick %d left out (the run's black box is at its %d bytes)",
                        skill.name, tick, s.max_bytes)
            return
        size = sum((folder / f).stat().st_size for f in files)
        line = {"tick": tick, "t": t, "node": path, "node_id": node_id, "wire": self.wire(),
                "dir": f"{FOLDER}/{name}", "files": files,
                **({"stopped_by": self.stop_reason} if self.stop_reason else {})}
        if replacing is not None:  # the index first (written whole, then renamed), the old folder after:
            self.entries.pop()     # a kill in between leaves a folder too many, never an index naming none
            self.entries.append(Entry(line, size))
            self._write_index()
            self._remove(replacing)
            self.dropped += 1
        else:
            self.entries.append(Entry(line, size))
            with (self.folder / INDEX).open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(line) + "\n")
        log.info("black box: %s failed at tick %d; kept in %s", skill.name, tick, folder)

    def _where(self, skill: Any) -> tuple[int | None, str]:
        """The skill's index in the tick log's header, and its path (``Root > ... > name``)."""
        names = []
        node, root = skill, skill
        while node is not None:
            names.append(node.name)
            root = node
            node = node.parent
        if root is not self._root:
            order, _ = structure(root)
            self._ids = {id(n): i for i, n in enumerate(order)}
            self._root = root
        return self._ids.get(id(skill)), " > ".join(reversed(names))

    def _write(self, folder: Path, skill: Any, tick: int, t: float, node_id: int | None, path: str,
               budget: int) -> list[str] | None:
        """Write an entry's files; their names (None when not even the text files fit in ``budget``)."""
        account = self._account(skill, tick, t, node_id, path)
        header, rows = self.tape.signal_rows(t)
        texts = {
            "account.json": json.dumps(account, indent=1, ensure_ascii=False),
            "signals.csv": _csv([header, *rows]),
            "commands.csv": _csv([["t", "device", "call", "detail"], *self.tape.command_rows(t)]),
        }
        text_bytes = sum(len(v.encode()) for v in texts.values())
        if text_bytes > budget:
            return None
        pngs = self._frames(skill, account)
        png_bytes = sum(len(b) for b in pngs.values())
        if text_bytes + png_bytes > budget:
            pngs = {}
            account["frames_left_out"] = "the run's black box is at its byte budget (options.blackbox.max_bytes)"
            texts["account.json"] = json.dumps(account, indent=1, ensure_ascii=False)
        folder.mkdir(parents=True, exist_ok=True)
        for fname, body in texts.items():
            (folder / fname).write_text(body, encoding="utf-8")
        for fname, data in pngs.items():
            (folder / fname).write_bytes(data)
        return [*texts, *pngs]

    def _account(self, skill: Any, tick: int, t: float, node_id: int | None, path: str) -> dict[str, Any]:
        own = _call(skill, "account")
        params = {k: summarise(v) for k, v in dict(getattr(skill, "params", {}) or {}).items()}
        return {
            "skill": type(skill).__name__,
            "node": skill.name,
            "path": path,
            "node_id": node_id,
            "tick": tick,
            "t": t,
            "wire": self.wire(),
            "reason": self.stop_reason or getattr(skill, "failure_reason", "") or skill.feedback_message,
            **({"stopped_by": self.stop_reason} if self.stop_reason else {}),
            **{k: summarise(v) for k, v in own.items()},
            "params": params,
            "inputs": _inputs(skill),
            "frames": [{"number": f.number, "timestamp": f.timestamp} for f in self.tape.frames][-self.settings.frames:]
            if self.settings.frames else [],
        }

    def _frames(self, skill: Any, account: dict[str, Any]) -> dict[str, bytes]:
        """The last frames, annotated with what the skill found, as PNG bytes by file name."""
        if self.settings.frames == 0 or not self.tape.frames:
            return {}
        import cv2

        from pinsert.perception import debugview

        overlays = _call(skill, "annotations")
        frames = list(self.tape.frames)[-self.settings.frames:]
        out: dict[str, bytes] = {}
        for i, frame in enumerate(frames):
            newest = i == len(frames) - 1
            caption = (f"{skill.name}: {account.get('phase', '')}\nframe {frame.number} t={frame.timestamp:.3f}s"
                       f"{' (newest)' if newest else ''}; failed at t={account['t']:.3f}s")
            try:
                bgr = debugview.draw(frame.image, text=caption, scale=self.settings.scale, **overlays)
            except Exception as exc:  # overlays a skill got wrong must not lose the picture
                log.debug("black box: overlays of %s not drawn: %s", skill.name, exc)
                bgr = debugview.draw(frame.image, text=caption, scale=self.settings.scale)
            ok, data = cv2.imencode(".png", bgr)
            if ok:
                out[f"frame-{frame.number:06d}.png"] = data.tobytes()
        return out

    def _remove(self, entry: Entry) -> None:
        shutil.rmtree(self.folder.parent / entry.line["dir"], ignore_errors=True)

    def _write_index(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.folder / (INDEX + ".tmp")
        tmp.write_text("".join(json.dumps(e.line) + "\n" for e in self.entries), encoding="utf-8")
        tmp.replace(self.folder / INDEX)

    def close(self) -> None:
        """Say what was kept (the log)."""
        if self.failures:
            log.info("black box: %d skill failure(s), %d kept (%d bytes) in %s", self.failures, len(self.entries),
                     self.size, self.folder)


def _call(skill: Any, method: str) -> dict[str, Any]:
    fn = getattr(skill, method, None)
    if not callable(fn):
        return {}
    try:
        out = fn()
    except Exception as exc:
        log.debug("black box: %s.%s() failed: %s", getattr(skill, "name", skill), method, exc)
        return {f"{method}_error": f"{type(exc).__name__}: {exc}"}
    return dict(out) if isinstance(out, dict) else {}


def _inputs(skill: Any) -> dict[str, Any]:
    """The values of the skill's input ports now (``"<not written>"`` where nothing wrote one)."""
    out: dict[str, Any] = {}
    for name in getattr(type(skill), "INPUT_PORTS", {}) or {}:
        try:
            out[name] = summarise(skill.get_input(name))
        except Exception:
            out[name] = "<not written>"
    return out


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_")[:60] or "node"


def _csv(rows: list[list[str]]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def read_index(run_dir: str | Path) -> Iterator[dict[str, Any]]:
    """The entries of a run's black box index (none when it has no black box)."""
    path = Path(run_dir) / FOLDER / INDEX
    if not path.is_file():
        return
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.strip():
            try:
                yield json.loads(line)
            except json.JSONDecodeError as exc:
                raise ConfigError(f"not a black box index line: {exc.msg}", Location(str(path), n)) from None


def open_blackbox(
    cell: Cell, out_dir: str | Path, enabled: bool | None = None, *, wire: Callable[[], str | None] | None = None
) -> BlackBox | None:
    """The run's black box, from the cell config's ``options.blackbox`` (None when it is off).

    Args:
        cell: The cell (its clock and options).
        out_dir: The run directory.
        enabled: On or off whatever the cell config says (None: as it says; default on).
        wire: The name of the wire in progress (a job's), or None.

    Raises:
        ConfigError: ``options.blackbox`` is malformed (at its FILE:LINE:COL).
    """
    settings = Settings.from_options(cell.options)
    if not (settings.enabled if enabled is None else enabled):
        return None
    return BlackBox(out_dir, cell.clock, settings, wire=wire)
