"""An index of a tick log and its run directory, for a viewer that asks for one tick at a time.

One pass over the log keeps, per tick, the byte offset of its line and its cell time, and
parses only the records in which something changed (a status, a feedback message, a
blackboard write, a log record): the ordinary tick line holds nothing but the visit and is
not parsed. From those records it keeps the status transitions of every node, the spans of
the skills (the tree's leaves) and checkpoints of the whole state, so that the state at any
tick is a checkpoint plus a few changes. What the run directory holds beside the log (the
wires and events of ``run.db``, the saved frames, the black box, the signal trace) is read by
:mod:`pinsert.app.view.runfiles`.

The index can grow: :meth:`RunIndex.refresh` reads the lines appended since the last call,
which is how a run in progress is followed.
"""

from __future__ import annotations

import bisect
import json
import logging
import threading
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.base.errors import ConfigError, Location

log = logging.getLogger(__name__)

CHECKPOINT_EVERY = 200
"""A full copy of the state is kept every this many change records."""

IDLE = "INVALID"
_FINAL = ("SUCCESS", "FAILURE", "INVALID")
MAX_HEADER = 64 << 20
"""The longest header line read (the tick log's own reader takes lines up to 64 MiB)."""


def find_log(source: Path, since: float | None = None) -> Path | None:
    """The tick log of ``source``: itself when a file, else the newest ``ticks*.jsonl`` in it.

    Args:
        source: A tick log or a run directory.
        since: Ignore logs last written before this time (``time.time()``): a run in progress.
    """
    if source.is_file():
        return source
    logs = sorted((p for p in source.glob("ticks*.jsonl") if since is None or p.stat().st_mtime >= since),
                  key=lambda p: p.stat().st_mtime)
    return logs[-1] if logs else None


@dataclass
class Span:
    """A skill's run: from the tick it started to the tick it ended (``end`` None: still running)."""

    node: int
    start: int
    t0: float
    end: int | None = None
    t1: float | None = None
    outcome: str = "RUNNING"

    def as_json(self) -> dict[str, Any]:
        """The span as the page reads it."""
        return {"node": self.node, "start": self.start, "t0": self.t0, "end": self.end, "t1": self.t1,
                "outcome": self.outcome}


@dataclass
class _Checkpoint:
    change: int  # index of the first change record not yet applied
    status: list[str]
    feedback: dict[int, str]
    board: dict[str, Any]


@dataclass
class RunIndex:
    """The index of one tick log (see the module's docstring).

    Attributes:
        log_path: The tick log.
        run_dir: The folder the log is in (its ``run.db``, ``frames/`` and ``blackbox/``).
        header: The log's header record.
    """

    log_path: Path
    run_dir: Path
    header: dict[str, Any] = field(default_factory=dict)
    offsets: array = field(default_factory=lambda: array("q"))
    ticks: array = field(default_factory=lambda: array("q"))
    times: array = field(default_factory=lambda: array("d"))
    change_ticks: list[int] = field(default_factory=list)
    changes: list[dict[str, Any]] = field(default_factory=list)
    transitions: list[tuple[int, float, int, str, str]] = field(default_factory=list)
    spans: list[Span] = field(default_factory=list)
    recoveries: list[Span] = field(default_factory=list)
    failures: list[dict[str, Any]] = field(default_factory=list)
    signals: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    end: dict[str, Any] | None = None
    version: int = 0

    def __post_init__(self) -> None:
        self._pos = 0
        self._lock = threading.RLock()
        self._status: list[str] = []
        self._feedback: dict[int, str] = {}
        self._board: dict[str, Any] = {}
        self._open: dict[int, Span] = {}
        self._open_branch: dict[int, Span] = {}
        self._checkpoints: list[_Checkpoint] = []
        self._leaves: set[int] = set()
        self._recovery: set[int] = set()
        self._parents: list[Any] = []
        self._fallbacks: set[int] = set()
        self._names: list[str] = []

    # ------------------------------------------------------------------ reading

    @classmethod
    def open(cls, source: str | Path, since: float | None = None) -> RunIndex:
        """Index the tick log ``source`` (a file, or a run directory holding ``ticks*.jsonl``).

        Args:
            source: A tick log or a run directory.
            since: In a directory, ignore logs last written before this time (see :func:`find_log`).

        Raises:
            ConfigError: no log there, or its first line is not a tick log's header.
        """
        path = Path(source)
        if not path.exists():
            raise ConfigError(f"no such file or directory: {path}")
        log_path = find_log(path, since)
        if log_path is None:
            raise ConfigError("no tick log (ticks*.jsonl) in this directory", Location(str(path)))
        if log_path.suffix == ".gz":
            raise ConfigError("a compressed tick log is not indexed: gunzip it, then view the .jsonl",
                              Location(str(log_path)))
        index = cls(log_path=log_path, run_dir=log_path.parent)
        if not index.refresh():
            raise ConfigError("empty file: not a tick log", Location(str(log_path), 1))
        return index

    @property
    def nodes(self) -> list[dict[str, Any]]:
        """The header's node entries (index = id)."""
        return list(self.header.get("nodes", []))

    @property
    def recovery_nodes(self) -> frozenset[int]:
        """The recovery branches: each fallback's children after its first."""
        return frozenset(self._recovery)

    @property
    def last_tick(self) -> int:
        """The last tick indexed (0 before the first)."""
        return int(self.ticks[-1]) if self.ticks else 0

    @property
    def last_time(self) -> float:
        """The cell time of the last tick indexed."""
        return float(self.times[-1]) if self.times else float(self.header.get("t0", 0.0) or 0.0)

    def refresh(self) -> bool:
        """Index the complete lines written since the last call; False when there was nothing new."""
        with self._lock:
            try:
                with self.log_path.open("rb") as fh:
                    fh.seek(self._pos)
                    data = fh.read()
            except OSError as exc:
                raise ConfigError(f"cannot read the tick log: {exc.strerror or exc}",
                                  Location(str(self.log_path))) from None
            cut = data.rfind(b"\n") + 1
            if cut == 0:
                return False
            self._scan(data[:cut], self._pos)
            self._pos += cut
            self.version += 1
            return True

    def _scan(self, data: bytes, base: int) -> None:
        offsets, ticks, times = self.offsets, self.ticks, self.times
        where = base
        lines = data.split(b"\n")
        lines.pop()  # data ends with a newline: the last item is empty
        for line in lines:
            at = where
            where += len(line) + 1
            if not self.header:
                self._begin(line)
                continue
            # The ordinary tick, {"tick":N,"t":T,"status":"S","visited":[...]}, is read without JSON:
            # any other record has a mapping after the visit, or ends with its log's list (]]}).
            if line.startswith(b'{"tick":') and line.endswith(b"]}") and not line.endswith(b"]]}"):
                try:
                    a = line.index(b",", 8)
                    b = line.index(b",", a + 5)
                    tick, t = int(line[8:a]), float(line[a + 5 : b])
                except ValueError:
                    pass
                else:
                    offsets.append(at)
                    ticks.append(tick)
                    times.append(t)
                    continue
            try:
                rec = json.loads(line)
            except ValueError:
                log.warning("%s: a line at byte %d is not JSON: left out", self.log_path, at)
                continue
            if not isinstance(rec, dict):
                continue
            if "end" in rec:
                self.end = rec["end"] if isinstance(rec["end"], dict) else {}
                self._stopped(self.end)
                continue
            n, secs = rec.get("tick"), rec.get("t")
            if isinstance(n, bool) or not isinstance(n, int) or not isinstance(secs, int | float):
                continue
            offsets.append(at)
            ticks.append(n)
            times.append(float(secs))
            self._change(rec, n, float(secs))

    def _begin(self, line: bytes) -> None:
        try:
            header = json.loads(line)
        except ValueError:
            header = None
        if not isinstance(header, dict) or "pinsert_ticklog" not in header or not isinstance(
            header.get("nodes"), list
        ):
            raise ConfigError("not a tick log: the first line is not its header", Location(str(self.log_path), 1))
        self.header = header
        nodes = header["nodes"]
        self._status = [IDLE] * len(nodes)
        self._names = [str(n.get("name", "")) if isinstance(n, dict) else "" for n in nodes]
        parents = {n.get("parent") for n in nodes if isinstance(n, dict)}
        self._leaves = {i for i in range(len(nodes)) if i not in parents}
        kinds = [str(n.get("kind", "")) if isinstance(n, dict) else "" for n in nodes]
        self._parents = [n.get("parent") if isinstance(n, dict) else None for n in nodes]
        self._fallbacks = {i for i, k in enumerate(kinds) if "fallback" in k}
        first: dict[int, int] = {}
        for i, n in enumerate(nodes):  # a fallback's later children are its recovery branches
            parent = n.get("parent") if isinstance(n, dict) else None
            if not isinstance(parent, int) or not 0 <= parent < len(nodes) or "fallback" not in kinds[parent]:
                continue
            if first.setdefault(parent, i) != i:
                self._recovery.add(i)
        board = header.get("blackboard", {})
        self._board = dict(board) if isinstance(board, dict) else {}
        self._checkpoints = [_Checkpoint(0, list(self._status), {}, dict(self._board))]

    def _change(self, rec: dict[str, Any], tick: int, t: float) -> None:
        self.change_ticks.append(tick)
        self.changes.append(rec)
        status = self._status
        nodes = rec.get("nodes", {})
        feedback = rec.get("feedback", {})
        if isinstance(feedback, dict):
            for k, v in feedback.items():
                if k.isdigit():
                    self._feedback[int(k)] = str(v)
        if isinstance(nodes, dict):
            for k, new in nodes.items():
                if not k.isdigit() or int(k) >= len(status) or not isinstance(new, str):
                    continue
                i = int(k)
                old = status[i]
                status[i] = new
                self.transitions.append((tick, t, i, old, new))
                if i in self._leaves:
                    self._skill(i, new, tick, t, rec)
                elif i in self._recovery:
                    self._branch(i, new, tick, t)
        bb = rec.get("bb", {})
        if isinstance(bb, dict):
            self._board.update(bb)
            for key, value in bb.items():
                self._signal(key, value, t)
        if len(self.changes) % CHECKPOINT_EVERY == 0:
            self._checkpoints.append(_Checkpoint(len(self.changes), list(status), dict(self._feedback),
                                                 dict(self._board)))

    def _branch(self, i: int, new: str, tick: int, t: float) -> None:
        span = self._open_branch.get(i)
        if new == "RUNNING" and span is None:
            self._open_branch[i] = Span(i, tick, t)
            self.recoveries.append(self._open_branch[i])
        elif new in _FINAL:
            if span is None:
                if new == IDLE:
                    return
                span = Span(i, tick, t)
                self.recoveries.append(span)
            span.end, span.t1, span.outcome = tick, t, new
            self._open_branch.pop(i, None)

    def _skill(self, i: int, new: str, tick: int, t: float, rec: dict[str, Any]) -> None:
        span = self._open.get(i)
        if new == "RUNNING":
            if span is None:
                self._open[i] = Span(i, tick, t)
                self.spans.append(self._open[i])
            return
        if new not in _FINAL:
            return
        if span is None:
            if new == IDLE:
                return  # reset without having run
            span = Span(i, tick, t)
            self.spans.append(span)
        span.end, span.t1, span.outcome = tick, t, new
        self._open.pop(i, None)
        if new == "FAILURE":
            logs = [entry for entry in rec.get("log", []) if isinstance(entry, list) and len(entry) == 3]
            errors = [str(e[2]) for e in logs if e[0] in ("ERROR", "WARNING")]
            if span.start == tick and not errors and self._parents[i] in self._fallbacks:
                return  # a fallback's check that failed at once, logging nothing: a branch chosen, not a failure
            self.failures.append({"tick": tick, "t": t, "node": i, "name": self._names[i],
                                  "message": self._feedback.get(i, "") or (errors[0] if errors else "")})

    def _stopped(self, end: dict[str, Any]) -> None:
        """A run stopped by a fault (not by its tree, nor by a tick or time limit) is a failure too."""
        reason = str(end.get("reason", ""))
        if end.get("status") != "FAILURE" or not self.ticks:
            return
        last = int(self.ticks[-1])
        if any(f["tick"] == last for f in self.failures):
            return  # the tree's own failure in the last tick
        running = [i for i in self._leaves if self._status[i] == "RUNNING"]
        halted = [s.node for s in self.spans if s.end == last and s.outcome == IDLE]
        node = (running or halted or [0])[-1]
        self.failures.append({"tick": last, "t": float(self.times[-1]), "node": node, "name": self._names[node],
                              "message": f"the run was stopped: {reason}" if reason else "the run was stopped"})

    def _signal(self, key: str, value: Any, t: float) -> None:
        if isinstance(value, int | float):  # a bool is an int: 0 or 1
            self.signals.setdefault(key, []).append((t, float(value)))
        elif isinstance(value, dict):
            for name, v in value.items():
                if isinstance(v, int | float) and not isinstance(v, bool) and name != "type":
                    self.signals.setdefault(f"{key}.{name}", []).append((t, float(v)))

    # ------------------------------------------------------------------ answers

    def tick_of(self, t: float) -> int:
        """The last tick at or before cell time ``t`` (the first tick when ``t`` is earlier)."""
        with self._lock:
            if not self.ticks:
                return 0
            i = bisect.bisect_right(self.times, t) - 1
            return int(self.ticks[max(i, 0)])

    def record(self, tick: int) -> dict[str, Any] | None:
        """The record of ``tick`` as written (read from its line), or None when not in the log."""
        with self._lock:
            i = bisect.bisect_left(self.ticks, tick)
            if i >= len(self.ticks) or self.ticks[i] != tick:
                return None
            offset = self.offsets[i]
        with self.log_path.open("rb") as fh:
            fh.seek(offset)
            line = fh.readline(MAX_HEADER)
        try:
            rec = json.loads(line)
        except ValueError:
            return None
        return rec if isinstance(rec, dict) else None

    def state(self, tick: int) -> dict[str, Any]:
        """The tree after ``tick`` (clamped to the log): statuses, feedback, blackboard, this tick's record."""
        with self._lock:
            tick = max(0, min(tick, self.last_tick))
            n = bisect.bisect_right(self.change_ticks, tick)
            k = bisect.bisect_right([c.change for c in self._checkpoints], n) - 1
            cp = self._checkpoints[max(k, 0)]
            status, feedback, board = list(cp.status), dict(cp.feedback), dict(cp.board)
            for change in self.changes[cp.change:n]:
                for key, v in change.get("nodes", {}).items():
                    if key.isdigit() and int(key) < len(status):
                        status[int(key)] = v
                for key, v in change.get("feedback", {}).items():
                    if key.isdigit():
                        feedback[int(key)] = v
                board.update(change.get("bb", {}))
            i = bisect.bisect_right(self.ticks, tick) - 1
            t = float(self.times[i]) if i >= 0 else float(self.header.get("t0", 0.0) or 0.0)
            shown = int(self.ticks[i]) if i >= 0 else 0
        current = self.record(shown) if shown else None
        rec: dict[str, Any] = current or {}
        return {
            "tick": shown,
            "t": t,
            "status": status,
            "feedback": {str(k): v for k, v in feedback.items()},
            "blackboard": board,
            "visited": rec.get("visited", []),
            "written": sorted(rec.get("bb", {})),
            "log": rec.get("log", []),
            "running": [i for i, s in enumerate(status) if s == "RUNNING"],
        }

    def transition_rows(
        self, *, tick: int, include: str = "", exclude: str = "", hide_idle: bool = True, around: int = 100
    ) -> dict[str, Any]:
        """Status transitions near ``tick``: ``around`` before and after, filtered by node name.

        Args:
            tick: The selected tick.
            include: Keep only nodes whose name contains one of these comma-separated texts.
            exclude: Leave out nodes whose name contains one of these comma-separated texts.
            hide_idle: Leave out transitions to INVALID (the idle status).
            around: How many rows to give on each side of ``tick``.
        """
        want = [w.strip().lower() for w in include.split(",") if w.strip()]
        drop = [w.strip().lower() for w in exclude.split(",") if w.strip()]
        names = [n.lower() for n in self._names]
        with self._lock:
            rows = [
                r for r in self.transitions
                if not (hide_idle and r[4] == IDLE)
                and (not want or any(w in names[r[2]] for w in want))
                and not any(d in names[r[2]] for d in drop)
            ]
        cut = bisect.bisect_right([r[0] for r in rows], tick)
        lo, hi = max(0, cut - around), min(len(rows), cut + around)
        return {
            "total": len(rows),
            "first": lo,
            "cursor": cut - lo,
            "rows": [{"tick": r[0], "t": r[1], "node": r[2], "from": r[3], "to": r[4]} for r in rows[lo:hi]],
        }

    def signal_window(self, t0: float, t1: float) -> dict[str, list[list[float]]]:
        """Each signal's points in ``[t0, t1]``, with the last point before ``t0`` (they are steps)."""
        out: dict[str, list[list[float]]] = {}
        with self._lock:
            for name, points in self.signals.items():
                lo = max(0, bisect.bisect_left(points, (t0, -float("inf"))) - 1)
                hi = bisect.bisect_right(points, (t1, float("inf")))
                out[name] = [[t, v] for t, v in points[lo:hi]]
        return out

    def skill_spans(self) -> list[dict[str, Any]]:
        """Every skill's span so far."""
        with self._lock:
            return [s.as_json() for s in self.spans]

    def recovery_spans(self) -> list[dict[str, Any]]:
        """Every run of a recovery branch (a fallback's child after its first) so far."""
        with self._lock:
            return [s.as_json() for s in self.recoveries]


# ---------------------------------------------------------------------- the run directory
