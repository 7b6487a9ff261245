"""Every shipped tree builds to the wiring recorded in ``tests/fixtures/wiring/``.

Automatic remaps and typed ports must change no key. The snapshot of a tree lists, depth
first, each node's class and name, the blackboard key
each of its ports resolves to, and the constants the loader writes. Node ids (which appear in
py_trees' default storage keys and in the keys of port constants) are replaced by ``<id>``.

Record the snapshots again, only when a change of wiring is meant::

    .venv/bin/python tests/test_loader_wiring.py --record
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.ports import PortsMixin
from py_trees.ports_utils import sanitize_name_for_blackboard_use

from pinsert.bt.loader import load_tree

REPO = Path(__file__).resolve().parent.parent
SNAPSHOTS = Path(__file__).parent / "fixtures" / "wiring"
TREES = sorted(p for p in (REPO / "trees").glob("*.yaml"))


def _anonymise(text: str, ids: list[tuple[str, str]]) -> str:
    for long, short in ids:
        text = text.replace(long, "<id>").replace(short, "<id>")
    return text


def wiring(path: Path) -> dict[str, Any]:
    """The wiring of the tree in ``path``, built with its default inputs (see the module docstring)."""
    py_trees.blackboard.Blackboard.clear()
    tree = load_tree(path)
    ids = [(sanitize_name_for_blackboard_use(str(n.id)), n.id.hex[:8]) for n in tree.root.iterate()]
    ids += [(str(n.id), n.id.hex[:8]) for n in tree.root.iterate()]
    nodes = []
    for n in tree.root.iterate():
        entry: dict[str, Any] = {"class": type(n).__name__, "name": n.name}
        if isinstance(n, PortsMixin):
            ports = [*n.input_ports(), *n.output_ports()]
            entry["ports"] = {p: _anonymise(n._get_blackboard_key(p), ids) for p in ports}
        if isinstance(n, py_trees.decorators.ForEach):
            entry["for_each"] = [n.source_key, n.target_key]
        nodes.append(entry)
    storage = py_trees.blackboard.Blackboard.storage
    # a list, sorted once anonymised: two unnamed nodes of one skill give the same key (their ids hidden)
    constants = sorted([_anonymise(k, ids), repr(v)] for k, v in storage.items())
    py_trees.blackboard.Blackboard.clear()
    return {"nodes": nodes, "constants": constants}


@pytest.mark.parametrize("path", TREES, ids=lambda p: p.stem)
def test_shipped_tree_keeps_its_recorded_wiring(path: Path) -> None:
    want = json.loads((SNAPSHOTS / f"{path.stem}.json").read_text())
    got = wiring(path)
    assert len(got["nodes"]) == len(want["nodes"])
    for i, (g, w) in enumerate(zip(got["nodes"], want["nodes"], strict=True)):
        assert g == w, f"node {i} ({w['name']})"
    assert got["constants"] == want["constants"]


def test_every_shipped_tree_has_a_snapshot() -> None:
    assert {p.stem for p in TREES} == {p.stem for p in SNAPSHOTS.glob("*.json")}


if __name__ == "__main__" and "--record" in sys.argv:
    SNAPSHOTS.mkdir(parents=True, exist_ok=True)
    for tree_path in TREES:
        (SNAPSHOTS / f"{tree_path.stem}.json").write_text(json.dumps(wiring(tree_path), indent=1) + "\n")
        print(f"recorded {tree_path.stem}")
