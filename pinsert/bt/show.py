"""``pinsert show``: a tick log as text -- the run's summary, or the tree at one tick.

Pure functions returning strings (as :mod:`py_trees.display`), drawn with py_trees' own
symbols for composites and statuses, from the structure and statuses the tick log recorded.
The summary (:mod:`pinsert.bt.show_summary`, re-exported here) leads with what went wrong,
in causal order (:mod:`pinsert.bt.failures` finds it), then each wire of a job with the skills it
went through, then every warning and error.
"""

from __future__ import annotations

import json
from typing import Any

from py_trees import display
from py_trees.common import Status

from pinsert.bt.failures import label
from pinsert.bt.show_summary import Filters, analyse, follow_lines, outcome_line, summary
from pinsert.bt.ticklog import TickLogData, TickState

__all__ = ["Filters", "analyse", "deepest", "follow_lines", "outcome_line", "render_blackboard", "render_tree",
           "summary"]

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


def render_tree(data: TickLogData, tick: int) -> str:
    """The tree with each node's status (and feedback) after tick ``tick``, then the blackboard."""
    state = data.state_at(tick)
    kids = _children(data)
    lines = [f"tick {state.tick} at t = {state.t:.4f} s"]

    def walk(node: dict[str, Any], indent: int) -> None:
        i = node["id"]
        status = state.status.get(i, Status.INVALID.value)
        line = "    " * indent + f"{_symbol(node)} {label(node)}"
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
