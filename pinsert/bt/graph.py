"""Pictures of trees: a loaded tree as graphviz dot (through py_trees' own exporter) or Mermaid.

The dot graph is :func:`py_trees.display.dot_tree` of the built tree, with each node's label
extended by what the tree file says about it (its kind, a skill's parameters and port
wiring) and, given the statuses of a tick, filled in the colour of its status. Subtree uses
become py_trees *black boxes* (``blackbox_level = COMPONENT``), so ``collapse=True`` draws
each as one node, as py_trees' visibility levels do. Mermaid (which py_trees does not write)
is drawn from the same labels and pastes into a GitHub README or issue.
"""

from __future__ import annotations

import logging
import shutil
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import py_trees
import pydot
from py_trees.common import BlackBoxLevel, VisibilityLevel

from pinsert.base.errors import PinsertError
from pinsert.bt.nodes import LoadedTree

__all__ = ["STATUS_COLOURS", "GraphError", "Picture", "dot_graph", "mermaid", "render", "statuses_from_log"]

logger = logging.getLogger(__name__)

STATUS_COLOURS = {"SUCCESS": "palegreen", "FAILURE": "lightcoral", "RUNNING": "lightskyblue", "INVALID": "white"}
"""Fill colour of a node by its status at the tick drawn."""

_MAX_VALUE = 40
"""Longest parameter or constant shown in a label (longer ones are cut)."""


class GraphError(PinsertError):
    """A picture cannot be made (an unknown format, graphviz missing, a log that does not match its tree)."""


@dataclass(frozen=True)
class Picture:
    """One node as drawn: its label lines and its status (None: no tick given)."""

    lines: tuple[str, ...]
    status: str | None


def _short(value: Any) -> str:
    text = repr(value) if not isinstance(value, str) else value
    return text if len(text) <= _MAX_VALUE else text[: _MAX_VALUE - 3] + "..."


def _details(node: py_trees.behaviour.Behaviour, tree: LoadedTree) -> list[str]:
    """The lines below a node's name: its kind, a skill's parameters and its ports' keys."""
    info = tree.nodes.get(node.id)
    lines = [info.kind if info is not None else type(node).__name__]
    params = getattr(node, "params", None)
    if isinstance(params, Mapping):
        lines += [f"{k} = {_short(v)}" for k, v in params.items() if v is not None]
    if isinstance(node, py_trees.ports.PortsMixin):
        for port in (*type(node).input_ports(), *type(node).output_ports()):
            arrow = "<-" if port in type(node).input_ports() else "->"
            try:
                key = node._get_blackboard_key(port)
                default = node._default_port_storage_key(port)
            except Exception:  # a port left unwired: nothing to show
                continue
            if key == default:
                continue  # not wired: the port keeps its default
            storage = py_trees.blackboard.Blackboard.storage
            shown = key if "/_const/" not in key else _short(storage[key]) if key in storage else "(constant)"
            lines.append(f"{port} {arrow} {shown}")
    if isinstance(node, py_trees.composites.Parallel):
        sync = " (synchronised)" if getattr(node.policy, "synchronise", False) else ""
        lines.append(f"{type(node.policy).__name__}{sync}")
    if isinstance(node, py_trees.decorators.ForEach):
        lines.append(f"{node.source_key} -> {node.target_key}")
    return lines


def subtree_roots(tree: LoadedTree) -> list[py_trees.behaviour.Behaviour]:
    """The behaviours each use of a subtree was built into (the root of its namespace)."""
    roots = []
    for node in tree.root.iterate():
        info = tree.nodes.get(node.id)
        parent = tree.nodes.get(node.parent.id) if node.parent is not None else None
        if info is not None and info.subtree != (parent.subtree if parent is not None else "/"):
            roots.append(node)
    return roots


def pictures(tree: LoadedTree, status: Mapping[uuid.UUID, str] | None = None) -> dict[uuid.UUID, Picture]:
    """Every node's label lines (its name first) and status."""
    out = {}
    for node in tree.root.iterate():
        st = None if status is None else status.get(node.id, "INVALID")
        out[node.id] = Picture((node.name, *_details(node, tree)), st)
    return out


def preorder(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """Every behaviour, parents first (the order of py_trees' dot exporter and of the tick log)."""
    out = [root]
    for child in root.children:
        out += preorder(child)
    return out


def _dot_names(root: py_trees.behaviour.Behaviour) -> dict[uuid.UUID, str]:
    """The node names :func:`py_trees.display.dot_tree` gives (a name taken gets ``*`` appended)."""
    names = {root.id: root.name}
    for node in preorder(root)[1:]:
        name = node.name
        while name in names.values():
            name += "*"
        names[node.id] = name
    return names


def dot_graph(
    tree: LoadedTree, status: Mapping[uuid.UUID, str] | None = None, collapse: bool = False
) -> pydot.Dot:
    """The tree as a pydot graph: py_trees' ``dot_tree`` with pinsert's labels and status colours.

    Args:
        tree: The loaded tree.
        status: Per behaviour id, its status (``SUCCESS``, ...) at the tick drawn; None: not coloured.
        collapse: Draw each use of a subtree as one node.

    Returns:
        The graph (``.to_string()`` is dot text).
    """
    roots = subtree_roots(tree)
    for node in roots if collapse else ():
        node.blackbox_level = BlackBoxLevel.COMPONENT
    try:
        level = VisibilityLevel.COMPONENT if collapse else VisibilityLevel.ALL
        graph = py_trees.display.dot_tree(tree.root, visibility_level=level)
    finally:
        for node in roots if collapse else ():
            node.blackbox_level = BlackBoxLevel.NOT_A_BLACKBOX
    graph.set_name("pinsert")
    names = _dot_names(tree.root)
    pics = pictures(tree, status)
    for node_id, name in names.items():
        found = graph.get_node(pydot.quote_id_if_necessary(name)) or graph.get_node(name)
        if not found:
            continue  # inside a collapsed subtree
        dn = found[0]
        pic = pics[node_id]
        dn.set("label", pydot.quote_id_if_necessary("\n".join(pic.lines)))  # py_trees' memory mark: in the kind
        if node_id in {n.id for n in roots}:
            dn.set("peripheries", 2)
        if pic.status is not None:
            dn.set("fillcolor", STATUS_COLOURS.get(pic.status, "white"))
            dn.set("fontcolor", "black")
    return graph


def _mermaid_text(text: str) -> str:
    return text.replace("#", "#35;").replace('"', "#34;").replace("<", "#60;").replace(">", "#62;")


def mermaid(tree: LoadedTree, status: Mapping[uuid.UUID, str] | None = None, collapse: bool = False) -> str:
    """The tree as a Mermaid flowchart (top-down), one box per node, coloured by status when given."""
    pics = pictures(tree, status)
    collapsed = {n.id for n in subtree_roots(tree)} if collapse else set()
    ids: dict[uuid.UUID, str] = {}
    lines = ["flowchart TD"]
    lines += [f"    classDef {s} fill:{c.replace('lightcoral', '#f08080')}" for s, c in STATUS_COLOURS.items()]

    def walk(node: py_trees.behaviour.Behaviour) -> None:
        me = ids.setdefault(node.id, f"n{len(ids)}")
        pic = pics[node.id]
        label = "<br/>".join(_mermaid_text(line) for line in pic.lines)
        shape = ("[[", "]]") if node.id in collapsed else ("[", "]") if node.children else ("(", ")")
        cls = f":::{pic.status}" if pic.status is not None else ""
        lines.append(f'    {me}{shape[0]}"{label}"{shape[1]}{cls}')
        if node.id in collapsed:
            return
        for child in node.children:
            walk(child)
            lines.append(f"    {me} --> {ids[child.id]}")

    walk(tree.root)
    return "\n".join(lines) + "\n"


def statuses_from_log(
    tree: LoadedTree, log_nodes: list[dict[str, Any]], status: Mapping[int, str]
) -> dict[uuid.UUID, str]:
    """Map a tick log's statuses (by node index) onto ``tree``, the same tree loaded again.

    Raises:
        GraphError: when the tree no longer has the log's nodes (the file changed since the run).
    """
    order = preorder(tree.root)
    if len(order) != len(log_nodes):
        raise GraphError(f"the tree file no longer matches the log ({len(order)} nodes now, {len(log_nodes)} in "
                         "the log): it was edited after the run")
    for i, (b, e) in enumerate(zip(order, log_nodes, strict=True)):
        if b.name != e.get("name"):
            raise GraphError(f"the tree file no longer matches the log: node {i} is '{b.name}' now, "
                             f"'{e.get('name')}' in the log: it was edited after the run")
    return {b.id: status.get(i, "INVALID") for i, b in enumerate(order)}


FORMATS = ("svg", "png", "dot", "mermaid")


def render(
    tree: LoadedTree, fmt: str, status: Mapping[uuid.UUID, str] | None = None, collapse: bool = False
) -> bytes:
    """The picture in ``fmt`` (``svg`` and ``png`` need graphviz's ``dot`` program).

    Raises:
        GraphError: an unknown format, or graphviz is not installed.
    """
    if fmt == "mermaid":
        return mermaid(tree, status, collapse).encode()
    graph = dot_graph(tree, status, collapse)
    if fmt == "dot":
        return str(graph.to_string()).encode()
    if fmt not in FORMATS:
        raise GraphError(f"unknown format '{fmt}'; expected one of: {', '.join(FORMATS)}")
    if shutil.which("dot") is None:
        raise GraphError(
            f"--format {fmt} needs graphviz's 'dot' program, which is not installed "
            "(apt-get install graphviz); --format dot or mermaid need nothing"
        )
    data: Any = graph.create(format=fmt)
    logger.debug("rendered %d bytes of %s", len(data), fmt)
    return data.encode() if isinstance(data, str) else bytes(data)
