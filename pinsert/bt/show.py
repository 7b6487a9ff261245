"""``pinsert show``: a tick log as text -- the run's summary, or the tree at one tick.

Pure functions returning strings (as :mod:`py_trees.display`), drawn with py_trees' own
symbols for composites and statuses, from the structure and statuses the tick log recorded.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from py_trees import display
from py_trees.common import Status

from pinsert.bt.ticklog import TickLogData, TickState

_SYMBOLS = {
    "sequence": "{-}",
    "reactive_sequence": "[-]",
    "guard": "[-]",
    "fallback": "{o}",
    "reactive_fallback": "[o]",
    "parallel": "/_/",
}
_MARKS = {
    Status.SUCCESS.value: display.unicode_symbols[Status.SUCCESS],
    Status.FAILURE.value: display.unicode_symbols[Status.FAILURE],
    Status.RUNNING.value: display.unicode_symbols[Status.RUNNING],
    Status.INVALID.value: display.unicode_symbols[Status.INVALID],
}


def _symbol(node: dict[str, Any]) -> str:
    kind = str(node.get("kind", ""))
    if kind in _SYMBOLS:
        return _SYMBOLS[kind]
    if kind.startswith("skill:") or kind in ("behaviour", "subtree"):
        return "-->"
    return "-^-"


def _children(data: TickLogData) -> dict[int | None, list[dict[str, Any]]]:
    out: dict[int | None, list[dict[str, Any]]] = {}
    for n in data.nodes:
        out.setdefault(n.get("parent"), []).append(n)
    return out


def _depths(data: TickLogData) -> dict[int, int]:
    depth: dict[int, int] = {}
    for n in data.nodes:  # parents come first
        parent = n.get("parent")
        depth[n["id"]] = 0 if parent is None else depth.get(parent, 0) + 1
    return depth


def _label(node: dict[str, Any]) -> str:
    kind = str(node.get("kind", ""))
    what = kind[6:] if kind.startswith("skill:") else kind
    same = what.replace("_", "").lower() == str(node["name"]).replace("_", "").replace(" ", "").lower()
    return node["name"] if same or not what else f"{node['name']} ({what})"


def render_tree(data: TickLogData, tick: int) -> str:
    """The tree with each node's status (and feedback) after tick ``tick``, then the blackboard."""
    state = data.state_at(tick)
    kids = _children(data)
    lines = [f"tick {state.tick} at t = {state.t:.4f} s"]

    def walk(node: dict[str, Any], indent: int) -> None:
        i = node["id"]
        status = state.status.get(i, Status.INVALID.value)
        line = "    " * indent + f"{_symbol(node)} {_label(node)}"
        if status != Status.INVALID.value or i in state.visited:
            line += f" [{_MARKS.get(status, '?')}]"
        fb = state.feedback.get(i, "")
        if fb and (i in state.visited or status == Status.FAILURE.value):
            line += f" -- {fb}"
        lines.append(line)
        for child in kids.get(i, []):
            walk(child, indent + 1)

    for root in kids.get(None, []):
        walk(root, 0)
    lines.append("")
    lines.append(render_blackboard(state))
    if state.log:
        lines.append("")
        lines.append("log:")
        lines.extend(f"  {level:<7} {name}: {text}" for level, name, text in state.log)
    return "\n".join(lines)


def render_blackboard(state: TickState) -> str:
    """The blackboard as it stood (every key written up to that tick; port constants left out)."""
    board = {k: v for k, v in state.blackboard.items() if "/_const/" not in k}
    if not board:
        return "blackboard: (empty)"
    width = max(len(k) for k in board)
    lines = ["blackboard:"]
    for key in sorted(board):
        lines.append(f"  {key:<{width}} : {json.dumps(board[key], ensure_ascii=False)}")
    return "\n".join(lines)


def _path(data: TickLogData, i: int) -> str:
    by_id = {n["id"]: n for n in data.nodes}
    names = []
    cur: int | None = i
    while cur is not None:
        names.append(by_id[cur]["name"])
        cur = by_id[cur].get("parent")
    return " > ".join(reversed(names))


def deepest(data: TickLogData, state: TickState, status: str) -> dict[str, Any] | None:
    """The deepest node with ``status`` (preferring those visited in that tick)."""
    depth = _depths(data)
    candidates = [n for n in data.nodes if state.status.get(n["id"]) == status]
    visited = [n for n in candidates if n["id"] in state.visited]
    pool = visited or candidates
    if not pool:
        return None
    return max(pool, key=lambda n: (depth[n["id"]], n["id"]))


def _wires_entered(results: Path) -> list[str]:
    """One line a wire from the job's ``results.json`` beside the tick log: target, hole entered, outcome."""
    try:
        if not results.is_file():  # a FIFO or a device named results.json is never read
            return []
        wires = json.loads(results.read_text())["wires"]
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return []
    out = []
    for w in wires if isinstance(wires, list) else []:
        if not isinstance(w, dict):
            continue
        entered = w.get("entered_hole")
        seen = "-" if entered is None else str(entered)
        out.append(f"  wire {w.get('wire')}: hole {w.get('hole')}, entered {seen}: "
                   f"{w.get('outcome', 'inserted' if w.get('inserted') else 'skipped')}")
    return ["wires (target, hole entered from the simulator's truth, outcome):", *out] if out else []


def summary(data: TickLogData) -> str:
    """Ticks, outcome, and where the run failed (the deepest failing node and its feedback)."""
    h = data.header
    lines = [f"tick log: {data.path}"]
    if h.get("tree"):
        lines.append(f"tree: {h['tree']} ({len(data.nodes)} nodes)")
    else:
        lines.append(f"tree: {len(data.nodes)} nodes")
    for key in ("cell", "seed", "inputs"):
        if h.get(key) not in (None, "", {}):
            lines.append(f"{key}: {h[key]}")
    last = data.records[-1] if data.records else {"tick": 0, "t": h.get("t0", 0.0)}
    hz = f" at {float(h['tick_hz']):g} Hz" if h.get("tick_hz") else ""
    lines.append(f"ticks: {data.ticks}, clock time {float(last['t']) - float(h.get('t0', 0.0)):.4f} s{hz}")
    end = data.end
    if end is None:
        lines.append("outcome: unknown (the log has no end record: the run was killed?)")
    else:
        lines.append(f"outcome: {end.get('status')} ({end.get('reason')})")
    lines.extend(_wires_entered(Path(data.path).with_name("results.json")))
    state = data.state_at(int(last["tick"]))
    status = end.get("status") if end else None
    where = None
    if status == Status.FAILURE.value:
        where = deepest(data, state, Status.FAILURE.value)
        title = "failed at"
    elif status in (Status.RUNNING.value, Status.INVALID.value):
        where = deepest(data, state, Status.RUNNING.value)
        title = "was running"
    if where is not None:
        fb = state.feedback.get(where["id"], "")
        loc = f", {where['loc']}" if where.get("loc") else ""
        lines.append(f"{title}: {_label(where)}{loc}" + (f": {fb}" if fb else ""))
        lines.append(f"  path: {_path(data, where['id'])}")
    problems = [
        (rec["tick"], entry)
        for rec in data.records
        for entry in rec.get("log", [])
        if entry[0] in ("WARNING", "ERROR", "CRITICAL")
    ]
    if problems:
        lines.append(f"warnings and errors logged: {len(problems)}")
        for tick, (level, name, text) in problems[-5:]:
            lines.append(f"  tick {tick}: {level} {name}: {text}")
    return "\n".join(lines)
