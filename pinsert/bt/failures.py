"""What went wrong in a run, from its tick log: failures in causal order, what the tree did, the wires.

:class:`Analysis` reads a tick log's records one at a time (so ``pinsert show --follow`` can
feed it a log as it is written) and keeps:

* the **failures**, in causal order. A *cause* is a node that returned FAILURE in a tick while no
  child of it did (a skill, or a decorator such as a timeout that fails on its own); its
  ancestors that failed in the same tick failed *because of it* (consequences, not new
  failures); the first ancestor that did not fail is the one that took it (a fallback that
  tried its next child, a retry that ran its child again), and the branch it ran is followed
  until it ends (its outcome). A halted node (stopped into INVALID) is not a failure. An error
  logged in a tick with no failing node (a device fault seen by a watchdog) is a failure of its
  own, and so is a run that the runner stopped (the end record) while the tree was running;
* the **wires** of a job: a wire starts where a ``begin_wire`` skill succeeds; each wire keeps
  the skills it went through (start, end, result, message);
* every warning and error logged, with its tick.

Nothing here reads the simulator: only the tick log, and optionally the job's
``results.json`` and the run's black box index beside it (:func:`attach_run_files`).
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from py_trees.common import Status

log = logging.getLogger(__name__)

FAILURE = Status.FAILURE.value
SUCCESS = Status.SUCCESS.value
RUNNING = Status.RUNNING.value
INVALID = Status.INVALID.value
_TERMINAL = (SUCCESS, FAILURE)
_PROBLEMS = ("WARNING", "ERROR", "CRITICAL")
_ERRORS = ("ERROR", "CRITICAL")

UNSET: Any = type("Unset", (), {"__repr__": lambda self: "UNSET"})()
"""The value of an input port whose key was never written (the port takes its default)."""


@dataclass
class Recovery:
    """What the tree did about a failure.

    Attributes:
        node: The node that took the failure (a fallback, a retry...).
        how: What it did, in words.
        branch: The node whose end is the recovery's outcome (None: nothing to follow).
        outcome: SUCCESS, FAILURE, or ``halted``, when known.
        tick: The tick of the outcome.
        t: The cell time of the outcome.
    """

    node: int | None
    how: str
    branch: int | None = None
    outcome: str | None = None
    tick: int | None = None
    t: float | None = None


@dataclass
class Failure:
    """One thing that went wrong.

    Attributes:
        number: 1 for the first.
        kind: ``failure`` (a node returned FAILURE), ``error`` (an error logged while no node
            failed) or ``stop`` (the runner stopped the run).
        tick: The tick.
        t: The cell time, s.
        node: The failing node (for ``error`` and ``stop``: the deepest node running then).
        message: The skill's message (its feedback), the error, or the reason of the stop.
        inputs: The node's input ports and their values at that tick.
        consequences: The ancestors that failed because of it (nearest first).
        halted: Nodes halted in that tick (their run was cut short).
        recovery: What the tree did about it.
        logged: Warnings and errors logged in that tick.
        within: The number of the failure whose recovery branch this happened in.
        wire: The wire (1-based) being worked on, if any.
        count: How many times the same error was logged (``error`` entries are merged).
        last_tick: The tick of the last of them.
        blackbox: The black box entry of this failure (its ``dir`` and ``files``), when the run kept one.
        instant: The node, and the branch of the node that took it, failed in the tick they started.
        choice: A branch chosen, not a failure (``if not X: Y``): a fallback's child that failed
            in the tick it started, logging nothing (a check, not an attempt: a skill that tries
            and fails logs why), so the fallback went on to its next child. Its branch is not
            a recovery: what fails in it is not "in the recovery of" the check.
    """

    number: int
    kind: str
    tick: int
    t: float
    node: int | None
    message: str
    inputs: dict[str, Any] = field(default_factory=dict)
    consequences: list[int] = field(default_factory=list)
    halted: list[int] = field(default_factory=list)
    recovery: Recovery | None = None
    logged: list[list[str]] = field(default_factory=list)
    within: int | None = None
    wire: int | None = None
    count: int = 1
    last_tick: int = 0
    blackbox: dict[str, Any] | None = None
    instant: bool = False
    choice: bool = False


@dataclass
class SkillRun:
    """One run of a skill: from the tick it started to the tick it ended."""

    node: int
    start_tick: int
    start_t: float
    end_tick: int | None = None
    end_t: float | None = None
    result: str = RUNNING
    message: str = ""


@dataclass
class Wire:
    """One wire of a job, as the tick log shows it (and ``results.json`` when beside the log).

    Attributes:
        index: 1 for the first wire the job worked on.
        hole: The hole it was meant for (the ``hole`` input of ``begin_wire``).
        start_tick: The tick its ``begin_wire`` succeeded.
        start_t: The cell time then.
        end_tick: Its last tick (the next wire's start, or the log's last tick).
        end_t: The cell time then.
        outcome: ``inserted``, ``skipped``, ``not finished`` (or ``results.json``'s outcome).
        reason: Why, when it was not inserted.
        name: The job's name of the wire (``W1``), from ``results.json``.
        skills: The skills it went through, in order.
        entered: The hole it entered.
    """

    index: int
    hole: Any
    start_tick: int
    start_t: float
    end_tick: int = 0
    end_t: float = 0.0
    outcome: str = "not finished"
    reason: str = ""
    name: str = ""
    skills: list[SkillRun] = field(default_factory=list)
    entered: Any = None
    """The hole it entered, from ``results.json`` (the simulator's truth), when known."""


@dataclass
class Problem:
    """A warning or error logged, with where the run was."""

    tick: int
    t: float
    level: str
    logger: str
    text: str
    wire: int | None


def label(node: dict[str, Any]) -> str:
    """A node as ``pinsert show`` names it: ``name (kind)``, or the name alone when it says the kind."""
    kind = str(node.get("kind", ""))
    what = kind[6:] if kind.startswith("skill:") else kind
    same = what.replace("_", "").lower() == str(node["name"]).replace("_", "").replace(" ", "").lower()
    return node["name"] if same or not what else f"{node['name']} ({what})"


def _is_skill(node: dict[str, Any]) -> bool:
    kind = str(node.get("kind", ""))
    return kind.startswith("skill:") or kind == "behaviour"


def _skill_id(node: dict[str, Any]) -> str:
    kind = str(node.get("kind", ""))
    if kind.startswith("skill:"):
        return kind[6:]
    return str(node.get("type", ""))


class Analysis:
    """Failures, wires and problems of a tick log, fed one record at a time.

    Args:
        header: The log's header record (its ``nodes`` and ``blackboard``).
    """

    def __init__(self, header: dict[str, Any]) -> None:
        self.header = header
        self.nodes: list[dict[str, Any]] = list(header.get("nodes", []))
        n = len(self.nodes)
        self.parent: list[int | None] = [node.get("parent") for node in self.nodes]
        self.children: list[list[int]] = [[] for _ in range(n)]
        for node in self.nodes:
            if node.get("parent") is not None:
                self.children[node["parent"]].append(node["id"])
        self.status: list[str] = [INVALID] * n
        self.feedback: list[str] = [""] * n
        self.board: dict[str, Any] = dict(header.get("blackboard", {}))
        self.failures: list[Failure] = []
        self.wires: list[Wire] = []
        self.problems: list[Problem] = []
        self.end: dict[str, Any] | None = None
        self.choices: list[Failure] = []
        self.runs: list[SkillRun] = []
        self.part: tuple[int, int] = (0, 0)
        """This log's part of a resumed job and the run's last part (:func:`run_parts`)."""
        """Every run of every skill, in the order they started (a wire's are also in its ``skills``)."""
        """Branches chosen (see :attr:`Failure.choice`): not failures, kept apart and not numbered."""
        self.last_tick = 0
        self.last_t = float(header.get("t0", 0.0) or 0.0)
        self.last_visited: list[int] = []
        self._pending: dict[int, list[Recovery]] = {}  # branch node -> the recoveries it is (not ended yet)
        self._pending_of: dict[int, int] = {}  # branch node -> the failure's number
        self._runs: dict[int, SkillRun] = {}  # skill node -> its open run
        self._entered: dict[int, int] = {}  # node -> the tick its last run started
        self._errors: dict[tuple[str, str], Failure] = {}
        self._begin = {node["id"] for node in self.nodes if _skill_id(node) in ("begin_wire", "BeginWire")}
        self._inserted = {node["id"] for node in self.nodes if _skill_id(node) in ("record_inserted", "RecordInserted")}
        self._skipped = {node["id"] for node in self.nodes if _skill_id(node) in ("skip_hole", "SkipHole")}
        self._skill = [_is_skill(node) for node in self.nodes]

    # -- names --------------------------------------------------------------------------

    def path(self, i: int) -> str:
        """The node's path from the root, ``Root > ... > name`` (as the black box index writes it)."""
        names = []
        cur: int | None = i
        while cur is not None:
            names.append(str(self.nodes[cur]["name"]))
            cur = self.parent[cur]
        return " > ".join(reversed(names))

    def name(self, i: int) -> str:
        """The node's name."""
        return str(self.nodes[i]["name"])

    def inputs_at(self, i: int) -> dict[str, Any]:
        """The node's input ports and the values of their keys now (constants by value)."""
        keys = self.nodes[i].get("inputs")
        if not isinstance(keys, dict):
            return {}
        return {port: self.board.get(key, UNSET) for port, key in keys.items() if isinstance(key, str)}

    def wire_at(self) -> int | None:
        """The wire being worked on now (1-based), or None."""
        return self.wires[-1].index if self.wires else None

    def deepest_running(self) -> int | None:
        """The deepest node running now (the visited ones first)."""
        running = [i for i in self.last_visited if self.status[i] == RUNNING]
        if not running:
            running = [i for i, st in enumerate(self.status) if st == RUNNING]
        if not running:
            return None
        depth = {i: self.path(i).count(" > ") for i in running}
        return max(running, key=lambda i: (depth[i], i))

    # -- feeding ------------------------------------------------------------------------

    def feed(self, rec: dict[str, Any]) -> list[Failure]:
        """Take one tick record; the failures it started (their recoveries may end later)."""
        tick, t = int(rec["tick"]), float(rec.get("t", 0.0))
        self.last_tick, self.last_t = tick, t
        n = len(self.nodes)
        changed = {int(k): v for k, v in rec.get("nodes", {}).items() if int(k) < n}
        visited = [i for i in rec.get("visited", []) if 0 <= i < n]
        for i in visited:  # a node not running before this tick started in it
            if self.status[i] != RUNNING:
                self._entered[i] = tick
        for i, st in changed.items():
            self.status[i] = st
        for k, v in rec.get("feedback", {}).items():
            if int(k) < n:
                self.feedback[int(k)] = v
        if rec.get("bb"):
            self.board.update(rec["bb"])
        self.last_visited = visited
        vset = set(visited)
        every = rec.get("log", [])
        entries = [e for e in every if e and e[0] in _PROBLEMS]
        self._wires(visited, tick, t)
        for level, logger, text in entries:
            self.problems.append(Problem(tick, t, level, logger, text, self.wire_at()))
        self._skills(visited, changed, tick, t)
        failed = {i for i in visited if self.status[i] == FAILURE}
        failed.update(i for i, st in changed.items() if st == FAILURE)
        open_before = dict(self._pending_of)  # a branch that fails in this tick failed in its recovery
        self._resolve(vset, changed, tick, t)
        new: list[Failure] = []
        causes = sorted(i for i in failed if not any(c in failed for c in self.children[i]))
        for c in causes:
            new.append(self._failure(c, failed, changed, vset, tick, t, entries if not new else [], open_before,
                                     every))
        errors = [e for e in entries if e[0] in _ERRORS]
        if not causes and errors:
            for _level, logger, text in errors:
                new.extend(self._error(logger, text, tick, t))
        return new

    def finish(self, end: dict[str, Any], entries: list[list[str]] | None = None) -> list[Failure]:
        """Take the end record (``end``, and its ``log``); a ``stop`` failure when the runner stopped the run."""
        self.end = end
        entries = [e for e in entries or [] if e and e[0] in _PROBLEMS]
        for level, logger, text in entries:
            self.problems.append(Problem(self.last_tick, self.last_t, level, logger, text, self.wire_at()))
        for run in self._runs.values():  # cut short by the end of the run
            run.end_tick, run.end_t, run.result = self.last_tick, self.last_t, "stopped"
            run.message = run.message or self.feedback[run.node]
        self._runs.clear()
        if self.wires:
            self.wires[-1].end_tick, self.wires[-1].end_t = self.last_tick, self.last_t
        status = end.get("status")
        root = self.status[0] if self.status else INVALID
        if status in (SUCCESS, None) or root == FAILURE:
            return []
        node = self.deepest_running()
        ticks, t_end = end.get("ticks"), end.get("t")
        tick = ticks if isinstance(ticks, int) and not isinstance(ticks, bool) else self.last_tick
        t = float(t_end) if isinstance(t_end, int | float) and not isinstance(t_end, bool) else self.last_t
        stop = Failure(len(self.failures) + 1, "stop", tick, t, node, str(end.get("reason", "")),
                       inputs=self.inputs_at(node) if node is not None else {},
                       logged=[e for e in entries if e[0] in _ERRORS], wire=self.wire_at())
        stop.last_tick = stop.tick
        stop.within = self._within(node) if node is not None else None
        self.failures.append(stop)
        return [stop]

    def _wires(self, visited: list[int], tick: int, t: float) -> None:
        for i in visited:
            if i in self._begin and self.status[i] == SUCCESS:
                if self.wires:
                    self.wires[-1].end_tick, self.wires[-1].end_t = tick, t
                hole = self.inputs_at(i).get("hole")
                if hole is None or hole is UNSET:
                    hole = self.feedback[i].rsplit(" ", 1)[-1] if self.feedback[i] else "?"
                self.wires.append(Wire(len(self.wires) + 1, hole, tick, t, tick, t))
            elif self.wires and self.status[i] == SUCCESS and i in self._inserted:
                self.wires[-1].outcome, self.wires[-1].reason = "inserted", ""
            elif self.wires and self.status[i] == SUCCESS and i in self._skipped:
                fb = self.feedback[i]
                self.wires[-1].outcome = "skipped"
                self.wires[-1].reason = fb[len("skipped: "):] if fb.startswith("skipped: ") else fb
        if self.wires:
            self.wires[-1].end_tick, self.wires[-1].end_t = tick, t

    def _skills(self, visited: list[int], changed: dict[int, str], tick: int, t: float) -> None:
        for i in visited:
            if not self._skill[i]:
                continue
            run = self._runs.get(i)
            if run is None:
                run = SkillRun(i, tick, t)
                self._runs[i] = run
                self.runs.append(run)
                if self.wires:
                    self.wires[-1].skills.append(run)
            if self.status[i] in _TERMINAL:
                run.end_tick, run.end_t, run.result, run.message = tick, t, self.status[i], self.feedback[i]
                del self._runs[i]
        for i, st in changed.items():
            if st == INVALID and i in self._runs:
                run = self._runs.pop(i)
                run.end_tick, run.end_t, run.result, run.message = tick, t, "halted", self.feedback[i]

    def _resolve(self, vset: set[int], changed: dict[int, str], tick: int, t: float) -> None:
        for branch in list(self._pending):
            st = self.status[branch]
            ended = (branch in vset and st in _TERMINAL) or changed.get(branch) in (*_TERMINAL, INVALID)
            if not ended:
                continue
            self._pending_of.pop(branch, None)
            for rec in self._pending.pop(branch):  # two failures in one tick can share a branch (a retry)
                rec.outcome = "halted" if st == INVALID else st
                rec.tick, rec.t = tick, t

    def _within(self, i: int, pending: dict[int, int] | None = None) -> int | None:
        """The failure whose recovery branch (still running) holds node ``i``."""
        table = self._pending_of if pending is None else pending
        cur: int | None = i
        while cur is not None:
            if cur in table:
                return table[cur]
            cur = self.parent[cur]
        return None

    def _failure(self, c: int, failed: set[int], changed: dict[int, str], vset: set[int], tick: int, t: float,
                 entries: list[list[str]], pending: dict[int, int], every: list[list[str]]) -> Failure:
        consequences = []
        a = self.parent[c]
        while a is not None and a in failed:
            consequences.append(a)
            a = self.parent[a]
        on_path = consequences[-1] if consequences else c
        halted = [i for i, st in changed.items() if st == INVALID and self._below(i, c)]
        halted = [i for i in halted if self.parent[i] is None or self.parent[i] not in halted]
        f = Failure(len(self.failures) + 1, "failure", tick, t, c, self.feedback[c], inputs=self.inputs_at(c),
                    consequences=consequences, halted=halted, logged=entries, wire=self.wire_at(), last_tick=tick)
        f.within = self._within(c, pending)
        f.instant = self._entered.get(c) == tick == self._entered.get(on_path)
        f.recovery = self._recovery(a, on_path, vset, tick, t)
        own = f"pinsert.skills.{self.nodes[c].get('type', '')}"
        f.choice = (f.instant and not entries and not any(e[1] == own for e in every if len(e) == 3)
                    and f.recovery is not None and f.recovery.how.startswith("fallback")
                    and f.recovery.branch is not None)
        if f.choice:  # not numbered among the failures; what fails in its branch is in no recovery
            f.number, f.within = 0, None
            self.choices.append(f)
        else:
            self.failures.append(f)
        if f.recovery is not None and f.recovery.branch is not None and f.recovery.outcome is None:
            self._pending.setdefault(f.recovery.branch, []).append(f.recovery)
            if not f.choice:
                self._pending_of.setdefault(f.recovery.branch, f.number)
        return f

    def _below(self, i: int, top: int) -> bool:
        cur = self.parent[i]
        while cur is not None:
            if cur == top:
                return True
            cur = self.parent[cur]
        return False

    def _recovery(self, handler: int | None, on_path: int, vset: set[int], tick: int, t: float) -> Recovery | None:
        if handler is None:
            return Recovery(None, "nothing took it: the tree failed")
        node = self.nodes[handler]
        kind, name, st = str(node.get("kind", "")), self.name(handler), self.status[handler]
        kids = self.children[handler]
        if kind in ("fallback", "reactive_fallback") or node.get("type") == "Selector":
            later = kids[kids.index(on_path) + 1:] if on_path in kids else []
            nxt = next((k for k in later if k in vset), None)
            if nxt is not None:
                rec = Recovery(handler, f"fallback '{name}' tried its next child '{self.name(nxt)}'", nxt)
                if self.status[nxt] in _TERMINAL:
                    rec.outcome, rec.tick, rec.t = self.status[nxt], tick, t
                return rec
            return Recovery(handler, f"fallback '{name}' is {st}")
        if kind == "retry" or node.get("type") == "Retry":
            return Recovery(handler, f"retry '{name}' ran '{self.name(on_path)}' again", on_path)
        if kind == "for_each":
            return Recovery(handler, f"for_each '{name}' is {st} after it")
        if st == SUCCESS:
            return Recovery(handler, f"'{name}' ({kind or node.get('type')}) turned it into SUCCESS", None, SUCCESS,
                            tick, t)
        return Recovery(handler, f"'{name}' ({kind or node.get('type')}) is {st} after it")

    def _error(self, logger: str, text: str, tick: int, t: float) -> list[Failure]:
        key = (logger, text)
        if key in self._errors:
            same = self._errors[key]
            same.count += 1
            same.last_tick = tick
            return []
        node = self.deepest_running()
        f = Failure(len(self.failures) + 1, "error", tick, t, node, f"{logger}: {text}",
                    inputs=self.inputs_at(node) if node is not None else {}, wire=self.wire_at(), last_tick=tick)
        f.within = self._within(node) if node is not None else None
        self._errors[key] = f
        self.failures.append(f)
        return [f]


# --------------------------------------------------------------------------------------------
# Files beside the log: the job's results, the run's black box
# --------------------------------------------------------------------------------------------


def _regular(path: Path) -> bool:
    try:
        return path.is_file()  # a FIFO or a device of that name is never read
    except OSError:
        return False


def read_results(log_path: Path) -> dict[str, Any] | None:
    """The job's ``results.json`` beside the log, or None (absent, unreadable or not a job's results)."""
    path = log_path.with_name("results.json")
    if not _regular(path):
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) else None


def read_blackbox(log_path: Path, max_lines: int = 100_000) -> list[dict[str, Any]]:
    """The run's black box index (``blackbox/index.jsonl`` beside the log): its well-formed entries.

    An absent index is no entries; a line that is not a JSON object with an integer ``tick`` and
    a ``dir`` (a corrupt or cut-short index) is left out with a warning, never an error.
    """
    path = log_path.parent / "blackbox" / "index.jsonl"
    if not _regular(path):
        return []
    out: list[dict[str, Any]] = []
    try:
        with path.open("rb") as fh:
            for n, raw in enumerate(fh, start=1):
                if n > max_lines:
                    log.warning("%s: more than %d lines; the rest left out", path, max_lines)
                    break
                try:
                    entry = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, ValueError, RecursionError):
                    log.warning("%s:%d: not a black box index line; left out", path, n)
                    continue
                tick = entry.get("tick") if isinstance(entry, dict) else None
                if (not isinstance(tick, int) or isinstance(tick, bool) or not isinstance(entry.get("dir"), str)):
                    log.warning("%s:%d: a black box entry needs an integer 'tick' and a 'dir'; left out", path, n)
                    continue
                files = entry.get("files")
                entry["files"] = [str(f) for f in files] if isinstance(files, list) else []
                out.append(entry)
    except OSError as exc:
        log.warning("%s: cannot read the black box index: %s", path, exc.strerror or exc)
    return out


_PART = re.compile(r"^ticks(?:\.resume(\d+))?\.jsonl$")


def run_parts(log_path: Path) -> tuple[int, int]:
    """Which part of its run a job's log is, and the run's last part.

    ``ticks.jsonl`` is part 0, ``ticks.resumeK.jsonl`` part K (``pinsert run JOB --resume``); a
    log of another name is (0, 0).
    """
    m = _PART.match(log_path.name)
    if m is None:
        return 0, 0
    this = int(m.group(1) or 0)
    try:
        parts = [int(g.group(1) or 0) for p in log_path.parent.iterdir() if (g := _PART.match(p.name))]
    except OSError:
        parts = []
    return this, max([this, *parts])


def attach_run_files(analysis: Analysis, log_path: Path) -> dict[str, Any] | None:
    """Name each wire from ``results.json`` and each failure's black box entry; the results (or None).

    ``results.json`` covers a whole job, every part of a resumed one: it is only attached to the
    last part's log (:attr:`Analysis.part`), and its wires are matched to the log's by hole.
    """
    analysis.part = run_parts(log_path)
    this, last = analysis.part
    results = read_results(log_path) if this == last else None
    wires = results.get("wires") if results else None
    if isinstance(wires, list):
        logged = {w.hole: w for w in analysis.wires}
        for entry in (e for e in wires if isinstance(e, dict)):
            wire = logged.pop(entry.get("hole"), None) if this > 0 else None
            if this == 0:  # one part: the log's wires are the job's, in order
                k = sum(1 for w in analysis.wires if w.name)
                wire = analysis.wires[k] if k < len(analysis.wires) else None
            if wire is None:  # never begun in this log (the run ended first, or an earlier part did it)
                wire = Wire(len(analysis.wires) + 1, entry.get("hole"), 0, 0.0)
                analysis.wires.append(wire)
                if this > 0:
                    wire.reason = "in an earlier part of the run (before the resume)"
            wire.name = str(entry.get("wire", "")) or f"#{len(analysis.wires)}"
            wire.entered = entry.get("entered_hole")
            if entry.get("outcome"):
                wire.outcome = str(entry["outcome"])
            elif "inserted" in entry:
                wire.outcome = "inserted" if entry["inserted"] else "skipped"
            if entry.get("reason"):
                wire.reason = str(entry["reason"])
    box = read_blackbox(log_path)
    if box:
        for f in analysis.failures:
            if f.node is None:
                continue
            path = analysis.path(f.node)
            match = [e for e in box if e["tick"] == f.tick and (e.get("node_id") == f.node or e.get("node") == path)]
            if not match and f.kind != "failure":  # a stop: the box of the skill failing as the run ended
                match = [e for e in box if abs(e["tick"] - f.tick) <= 2]
            if match:
                f.blackbox = match[0]
    return results
