"""``pinsert graph``: the dot and Mermaid pictures name every node; a log's statuses colour them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pydot
import pytest

from pinsert.app.cli import main
from pinsert.bt import graph
from pinsert.bt.loader import load_tree

REPO = Path(__file__).resolve().parent.parent
SHIPPED = sorted((REPO / "trees").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_dot_and_mermaid_name_every_node(path: Path) -> None:
    tree = load_tree(path)
    dot = graph.render(tree, "dot").decode()
    text = graph.mermaid(tree)
    names = [b.name for b in graph.preorder(tree.root)]
    for name in names:
        assert name in dot, name
        assert graph._mermaid_text(name) in text, name
    assert len(graph.dot_graph(tree).get_edges()) == len(names) - 1  # one edge per parent-child pair
    assert text.count(" --> ") == len(names) - 1


def test_labels_show_params_and_wiring() -> None:
    tree = load_tree(REPO / "trees" / "harness.yaml")
    dot = graph.render(tree, "dot").decode()
    assert "skill:locate_holes" in dot
    assert "holes -> /holes" in dot  # an output port and the key it writes
    assert "timeout_s = 5.0" in dot  # a parameter
    assert "/wires -> /hole" in dot  # the for_each's list and item


def test_collapse_draws_a_subtree_as_one_node() -> None:
    tree = load_tree(REPO / "trees" / "harness.yaml")
    full = graph.mermaid(tree)
    small = graph.mermaid(tree, collapse=True)
    assert small.count(" --> ") < full.count(" --> ")
    assert '[["Place and teach' in small
    dot = graph.render(tree, "dot", collapse=True).decode()
    assert "locate_holes" not in dot and "Place and teach" in dot


def test_a_log_colours_nodes_by_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["run", str(REPO / "trees" / "demo.yaml"), "--no-cell", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["graph", str(out / "ticks.jsonl"), "--tick", "1", "--format", "mermaid"]) == 0
    first = capsys.readouterr().out
    assert ":::RUNNING" in first and ":::SUCCESS" in first
    assert main(["graph", str(out / "ticks.jsonl"), "--format", "dot"]) == 0  # the last tick
    last = capsys.readouterr().out
    assert graph.STATUS_COLOURS["SUCCESS"] in last
    assert graph.STATUS_COLOURS["RUNNING"] not in last
    assert main(["graph", str(out / "ticks.jsonl"), "--tick", "999999999"]) == 2  # as pinsert show --tick
    assert "--tick 999999999 is outside the log (ticks 1 to " in capsys.readouterr().err
    edited = tmp_path / "edited.yaml"  # the log's tree file edited after the run: the first node that differs
    text = (REPO / "trees" / "demo.yaml").read_text()
    edited.write_text(text.replace("name: Work, params", "name: Work loop, params", 1))
    header, *rest = (out / "ticks.jsonl").read_text().splitlines(keepends=True)
    head = json.loads(header)
    head["tree"] = str(edited)
    (out / "ticks.jsonl").write_text(json.dumps(head) + "\n" + "".join(rest))
    assert main(["graph", str(out / "ticks.jsonl")]) == 2
    assert "is 'Work loop' now, 'Work' in the log: it was edited after the run" in capsys.readouterr().err


def test_tick_needs_a_log(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["graph", str(REPO / "trees" / "demo.yaml"), "--tick", "3"]) == 2
    assert "needs a tick log" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz's dot is not installed (apt-get install graphviz)")
def test_svg(tmp_path: Path) -> None:
    out = tmp_path / "harness.svg"
    assert main(["graph", str(REPO / "trees" / "harness.yaml"), "--out", str(out)]) == 0
    svg = out.read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg and "locate_holes" in svg


def test_svg_without_graphviz_says_how(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["graph", str(REPO / "trees" / "demo.yaml"), "--format", "svg", "--out", "/dev/null"]) == 2
    assert "apt-get install graphviz" in capsys.readouterr().err


def test_quotes_and_brackets_in_labels(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    node = '{skill: log_message, name: "say \\"hi\\" <b> #1", params: {message: "a\\"b"}}'
    f.write_text(f"pinsert_tree: 1\nroot: {node}\n")
    tree = load_tree(f)
    dot = graph.dot_graph(tree)
    (parsed,) = pydot.graph_from_dot_data(dot.to_string())
    labels = [n.get("label") for n in parsed.get_nodes() if n.get("label")]
    assert any("hi" in str(label) for label in labels)
    text = graph.mermaid(tree)
    node_line = text.splitlines()[-1]
    assert '"' not in node_line[node_line.index('"') + 1 : node_line.rindex('"')]
    assert "#34;hi#34; #60;b#62; #35;1" in node_line
