"""``pinsert show``'s summary: the outcome, what went wrong in causal order, the wires, every warning and error.

Text from an :class:`pinsert.bt.failures.Analysis` of a tick log, with :class:`Filters`; and
:func:`follow_lines`, the same for a log as it is written (``pinsert show --follow``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from pinsert.bt.failures import SUCCESS, UNSET, Analysis, Failure, Problem, Wire, attach_run_files, label
from pinsert.bt.ticklog import TickLogData


@dataclasses.dataclass
class Filters:
    """What ``pinsert show`` keeps of a summary (every field None or False: everything).

    Attributes:
        wire: A wire: its place in the job's order (``2``: the second wire worked on) or its
            name in the job (``W3``).
        node: A node's name, skill id, or a part of its path (``Reach strip 1 > retract``).
        start: From this tick (an int) or cell time in seconds (a float).
        stop: To this tick (an int) or cell time in seconds (a float), included.
        errors: Errors only (no warnings, no skill listing of the wires).
    """

    wire: str | None = None
    node: str | None = None
    start: int | float | None = None
    stop: int | float | None = None
    errors: bool = False

    def in_window(self, tick: int, t: float) -> bool:
        """Whether a tick (at cell time ``t``) lies within ``start`` .. ``stop``."""
        for bound, lower in ((self.start, True), (self.stop, False)):
            if bound is None:
                continue
            value: float = tick if isinstance(bound, int) else t
            if (lower and value < bound) or (not lower and value > bound):
                return False
        return True


def _short(value: Any, width: int = 160) -> str:
    out = json.dumps(value, ensure_ascii=False, default=str)
    return out if len(out) <= width else out[: width - 3] + "..."


def _where(a: Analysis, i: int) -> str:
    node = a.nodes[i]
    return label(node) + (f", {node['loc']}" if node.get("loc") else "")


def _wire_text(a: Analysis, index: int | None) -> str:
    if index is None or not 0 < index <= len(a.wires):
        return ""
    w = a.wires[index - 1]
    return f", wire {index} ({w.name + ', ' if w.name else ''}hole {w.hole})"


def _matches_node(a: Analysis, i: int | None, text: str) -> bool:
    if i is None:
        return False
    node = a.nodes[i]
    want = text.strip().lower()
    if want in (str(node["name"]).lower(), str(node.get("kind", "")).lower().removeprefix("skill:")):
        return True
    return ">" in want and " > ".join(p.strip() for p in want.split(">")) in a.path(i).lower()


def _wire_index(a: Analysis, wire: str) -> int | None:
    for w in a.wires:
        if w.name and w.name.lower() == wire.strip().lower():
            return w.index
    number = int(wire) if wire.strip().isdigit() else 0
    return number if 0 < number <= len(a.wires) else None


def _choice_line(a: Analysis, f: Failure) -> str:
    r = f.recovery
    assert r is not None and f.node is not None
    end = f": {r.outcome} at tick {r.tick}" if r.outcome else ""
    return (f"tick {f.tick}: {_where(a, f.node)}" + (f": {f.message}" if f.message else "")
            + f"; so {r.how[len('fallback '):]}{end}")


def _failure_lines(a: Analysis, f: Failure, flt: Filters | None = None, live: bool = False) -> list[str]:
    within = f" (in the recovery of #{f.within})" if f.within else ""
    if f.kind == "failure" and f.node is not None:
        head = f"#{f.number}{within} failed at: {_where(a, f.node)}" + (f": {f.message}" if f.message else "")
    elif f.kind == "stop":
        head = f"#{f.number}{within} the run was stopped: {f.message}"
    else:
        head = f"#{f.number}{within} error logged: {f.message}"
    lines = [head]
    more = f"; logged {f.count} times, the last at tick {f.last_tick}" if f.count > 1 else ""
    lines.append(f"   tick {f.tick}, t = {f.t:.3f} s{_wire_text(a, f.wire)}{more}")
    if f.kind != "failure" and f.node is not None:
        lines.append(f"   while running: {_where(a, f.node)}")
    if f.node is not None:
        lines.append(f"   path: {a.path(f.node)}")
    given = {k: v for k, v in f.inputs.items() if v is not UNSET}
    unset = [k for k, v in f.inputs.items() if v is UNSET]
    if f.inputs:
        parts = [f"{k} = {_short(v, 100)}" for k, v in given.items()]
        if unset:
            parts.append(f"unset (the port's default): {', '.join(unset)}")
        one = "   inputs: " + "; ".join(parts)
        lines.extend([one] if len(one) <= 120 else ["   inputs:", *(f"     {part}" for part in parts)])
    if f.consequences:
        lines.append("   failed because of it (not new failures): "
                     + ", ".join(label(a.nodes[i]) for i in f.consequences))
    if f.halted:
        lines.append("   halted (not failures): " + ", ".join(label(a.nodes[i]) for i in f.halted))
    if f.recovery is not None:
        r = f.recovery
        end = ""
        if r.outcome is not None:
            end = f": {r.outcome} at tick {r.tick} (t = {r.t:.3f} s)"
        elif r.branch is not None:
            end = " (running)" if live else ": still running when the log ends"
        lines.append(f"   then: {r.how}{end}")
    for level, name, text in f.logged:
        if not (flt is not None and flt.errors and level not in ("ERROR", "CRITICAL")):
            lines.append(f"   logged: {level} {name}: {text}")
    if f.blackbox is not None:
        files = ", ".join(f.blackbox.get("files", [])) or "(no files listed)"
        lines.append(f"   black box: {f.blackbox['dir']}: {files}")
    return lines


def _keep_failure(a: Analysis, f: Failure, flt: Filters, wire: int | None) -> bool:
    if wire is not None and f.wire != wire:
        return False
    if not flt.in_window(f.tick, f.t):
        return False
    if flt.node:
        related = [f.node, *f.consequences, f.recovery.node if f.recovery else None]
        return any(_matches_node(a, i, flt.node) for i in related)
    return True


def _keep_problem(a: Analysis, p: Problem, flt: Filters, wire: int | None, node_ticks: list[tuple[int, int]]) -> bool:
    if wire is not None and p.wire != wire:
        return False
    if flt.errors and p.level not in ("ERROR", "CRITICAL"):
        return False
    if not flt.in_window(p.tick, p.t):
        return False
    if flt.node:
        return any(lo <= p.tick <= hi for lo, hi in node_ticks)
    return True


def _wire_lines(a: Analysis, w: Wire, flt: Filters) -> list[str]:
    entered = "-" if w.entered is None else str(w.entered)
    head = f"  wire {w.name or w.index}: hole {w.hole}, entered {entered}: {w.outcome}"
    lines = [head]
    if w.reason:
        lines.append(f"    reason: {w.reason}")
    if w.start_tick:
        lines.append(f"    ticks {w.start_tick} to {w.end_tick} (t = {w.start_t:.3f} to {w.end_t:.3f} s, "
                     f"{w.end_t - w.start_t:.3f} s)")
    if flt.errors:
        return lines
    runs = [r for r in w.skills if flt.in_window(r.start_tick, r.start_t)
            and (not flt.node or _matches_node(a, r.node, flt.node))]
    if runs:
        lines.append("    skills (start tick, seconds, result):")
    for r in runs:
        took = f"{(r.end_t if r.end_t is not None else a.last_t) - r.start_t:8.3f} s"
        msg = f": {r.message}" if r.message and r.result != SUCCESS else ""
        lines.append(f"      {r.start_tick:>7}  {took}  {r.result:<8} {label(a.nodes[r.node])}{msg}")
    return lines


def _node_ticks(a: Analysis, node: str) -> list[tuple[int, int]]:
    """The tick spans of the runs of the skills ``node`` names (what was logged while they ran)."""
    return [(r.start_tick, r.end_tick if r.end_tick is not None else a.last_tick)
            for r in a.runs if _matches_node(a, r.node, node)]


def analyse(data: TickLogData) -> tuple[Analysis, dict[str, Any] | None]:
    """The failures, wires and problems of a read tick log, with the files beside it attached."""
    a = Analysis(data.header)
    for rec in data.records:
        a.feed(rec)
    if data.end is not None:
        a.finish(data.end, data.end_log)
    results = attach_run_files(a, Path(data.path))
    return a, results


def outcome_line(a: Analysis, results: dict[str, Any] | None) -> str:
    """``outcome: ...``: the tree's status, and for a job how many wires went in (never SUCCESS alone then)."""
    end = a.end
    if end is None:
        tree = "unknown (the log has no end record: the run was killed?)"
    else:
        tree = f"{end.get('status')} ({end.get('reason')})"
    this, last = a.part
    if this != last:  # results.json is the whole job's: not this part's
        return (f"outcome: tree {tree}; this log is part {this + 1} of a resumed job: the job's outcome is "
                f"in results.json and in the last part's log (ticks.resume{last}.jsonl)")
    job = bool(a.header.get("job")) or bool(a.wires) or results is not None
    if not job:
        return f"outcome: {tree}"
    summary = results.get("summary") if isinstance(results, dict) else None
    if isinstance(summary, dict) and isinstance(summary.get("total"), int):
        done, total = summary.get("inserted"), summary["total"]
    else:
        wires = a.header.get("inputs", {}).get("wires") if isinstance(a.header.get("inputs"), dict) else None
        total = len(wires) if isinstance(wires, list) else len(a.wires)
        done = sum(w.outcome == "inserted" for w in a.wires)
    return f"outcome: tree {tree}, {done}/{total} wires inserted" + (
        f" (the whole job, over {last + 1} parts)" if last > 0 else "")


def summary(data: TickLogData, filters: Filters | None = None) -> str:
    """What went wrong first: the outcome, the failures in causal order, the wires, every warning and error.

    Raises:
        LookupError: ``filters.wire`` names no wire of the log.
    """
    flt = filters or Filters()
    a, results = analyse(data)
    wire = _wire_index(a, flt.wire) if flt.wire is not None else None
    if flt.wire is not None and wire is None:
        raise LookupError(f"--wire {flt.wire}: no such wire (a number from 1, or a wire's name in the job)")
    h = data.header
    lines = [f"tick log: {data.path}"]
    tree = f"tree: {h['tree']} ({len(data.nodes)} nodes)" if h.get("tree") else f"tree: {len(data.nodes)} nodes"
    if h.get("job"):
        tree += f"; job {h['job']}"
    lines.append(tree)
    last = data.records[-1] if data.records else {"tick": 0, "t": h.get("t0", 0.0)}
    hz = f" at {float(h['tick_hz']):g} Hz" if h.get("tick_hz") else ""
    lines.append(f"ticks: {data.ticks}, clock time {float(last['t']) - float(h.get('t0', 0.0)):.4f} s{hz}")
    lines.append(outcome_line(a, results))
    failures = [f for f in a.failures if _keep_failure(a, f, flt, wire)]
    choices = [f for f in a.choices if _keep_failure(a, f, flt, wire)]
    if failures:
        lines.append(f"what went wrong, in causal order ({len(failures)} of {len(a.failures)}):"
                     if len(failures) != len(a.failures) else f"what went wrong, in causal order ({len(failures)}):")
        for f in failures:
            lines.extend("  " + line for line in _failure_lines(a, f, flt))
    elif a.failures:
        lines.append(f"what went wrong: none of the {len(a.failures)} failures passes the filters")
    elif data.end is None:
        running = a.deepest_running()
        if running is not None:
            lines.append(f"was running: {_where(a, running)}")
            lines.append(f"  path: {a.path(running)}")
    if choices and not flt.errors:
        lines.append("branches chosen (a check that failed at once, logging nothing; not failures):")
        lines.extend("  " + _choice_line(a, f) for f in choices)
    wires = [w for w in a.wires if (wire is None or w.index == wire)
             and (flt.start is None or flt.in_window(w.end_tick, w.end_t))
             and (flt.stop is None or flt.in_window(w.start_tick, w.start_t))]
    if wires:
        lines.append("wires (target, hole entered from the simulator's truth, outcome):" if results else "wires:")
        for w in wires:
            lines.extend(_wire_lines(a, w, flt))
    node_ticks: list[tuple[int, int]] = []
    if flt.node:
        node_ticks = _node_ticks(a, flt.node) + [(f.tick, f.tick) for f in failures]
    problems = [p for p in a.problems if _keep_problem(a, p, flt, wire, node_ticks)]
    what = "errors" if flt.errors else "warnings and errors"
    if problems:
        lines.append(f"{what} logged: {len(problems)}")
        lines.extend(f"  tick {p.tick}: {p.level} {p.logger}: {p.text}" for p in problems)
    else:
        lines.append(f"{what} logged: none")
    lines.extend(_run_lines(h))
    return "\n".join(lines)


def _run_lines(h: dict[str, Any]) -> list[str]:
    out = []
    bits = [f"{k} {h[k]}" for k in ("cell", "seed") if h.get(k) not in (None, "")]
    if h.get("pinsert_version"):
        bits.append(f"pinsert {h['pinsert_version']}" + (f" (git {h['commit']})" if h.get("commit") else ""))
    if bits:
        out.append("run: " + ", ".join(bits))
    if h.get("inputs") not in (None, "", {}):
        out.append(f"inputs: {h['inputs']}")
    files = h.get("files")
    if isinstance(files, dict) and files:
        out.append("files: " + ", ".join(f"{k} ({str(v)[:19]})" for k, v in files.items()))
    return out


def follow_lines(events: Iterable[tuple[str, dict[str, Any]]], path: Path,
                 filters: Filters | None = None) -> Iterator[str]:
    """Lines for ``pinsert show --follow``: what goes wrong as the log is written, then the summary.

    Args:
        events: The log's records as :func:`pinsert.bt.ticklog.follow` yields them.
        path: The log (for the summary's files beside it).
        filters: What to keep (a wire is matched by its number until the run's results exist).
    """
    flt = filters or Filters()
    a: Analysis | None = None
    header: dict[str, Any] = {}
    records: list[dict[str, Any]] = []
    shown: list[Failure] = []
    told: set[int] = set()
    problems = wires = 0
    for kind, rec in events:
        if kind == "header":
            header = rec
            a = Analysis(rec)
            yield f"following {path}: {len(a.nodes)} nodes" + (f", tree {rec['tree']}" if rec.get("tree") else "")
            continue
        if a is None:
            continue
        if kind == "gone":  # the writer ended without its end record (kill -9, a crash)
            named = header.get("writer")
            writer: dict[str, Any] = named if isinstance(named, dict) else {}
            yield (f"the run (pid {writer.get('pid', '?')}) has ended without writing its end record: killed or "
                   "crashed; the summary of what it wrote:")
            yield summary(TickLogData(path=path, header=header, records=records, end=None, end_log=[]), flt)
            return
        if kind == "tick":
            records.append(rec)
            new = a.feed(rec)
        else:
            data = TickLogData(path=path, header=header, records=records, end=rec["end"],
                               end_log=list(rec.get("log", [])))
            new = a.finish(rec["end"], data.end_log)
        wire = _wire_index(a, flt.wire) if flt.wire is not None else None
        while wires < len(a.wires):
            w = a.wires[wires]
            wires += 1
            if wire is None or w.index == wire:
                yield f"tick {w.start_tick} (t = {w.start_t:.3f} s): wire {w.index}, hole {w.hole}, begins"
        for f in new:
            if f.choice:
                if not flt.errors and _keep_failure(a, f, flt, wire):
                    yield "branch chosen (not a failure): " + _choice_line(a, f)
            elif _keep_failure(a, f, flt, wire):
                shown.append(f)
                yield from _failure_lines(a, f, flt, live=True)
        for f in shown:
            r = f.recovery
            if r is not None and r.outcome is not None and r.branch is not None and f.number not in told:
                told.add(f.number)
                yield f"tick {r.tick} (t = {r.t:.3f} s): #{f.number}: {r.how}: {r.outcome}"
        node_ticks = (_node_ticks(a, flt.node) + [(f.tick, f.tick) for f in shown]) if flt.node else []
        while problems < len(a.problems):
            p = a.problems[problems]
            problems += 1
            if _keep_problem(a, p, flt, wire, node_ticks):
                yield f"tick {p.tick}: {p.level} {p.logger}: {p.text}"
        if kind == "end":
            yield "the run ended; its summary:"
            yield summary(data, flt)
