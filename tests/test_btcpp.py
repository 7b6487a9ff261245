"""BehaviorTree.CPP v4 XML: export every shipped tree, import it back, and get the same tree.

The XML is checked against BT.CPP 4's parser rules (``src/xml_parsing.cpp``): the root element
and its attributes, one child per ``<BehaviorTree>``, IDs that are no node's name, one
``<TreeNodesModel>``, every attribute a declared port or a reserved name. Where the
``behaviortreepy`` binding of BT.CPP 4 is installed, its ``BehaviorTreeFactory`` registers the
XML too: that runs BT.CPP's own ``VerifyXML`` (element names, children counts, subtree IDs,
the model section). Its simple actions declare no ports, so instantiating the tree (which
checks each attribute against the node's ports) is left to the rule check here.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import py_trees
import pytest

from pinsert.app.cli import main
from pinsert.base.errors import ConfigError
from pinsert.bt import btcpp
from pinsert.bt.graph import preorder
from pinsert.bt.loader import load_tree
from pinsert.bt.registry import SKILLS

REPO = Path(__file__).resolve().parent.parent
SHIPPED = sorted((REPO / "trees").glob("*.yaml"))
CPP_TYPES = {"int", "double", "bool", "std::string", "BT::AnyTypeAllowed"}


def _signature(node: py_trees.behaviour.Behaviour) -> tuple[Any, ...]:
    """What makes two built nodes the same: family, name, settings, parameters, wiring (constants by value)."""
    family = next(c.__name__ for c in type(node).__mro__ if c.__module__.startswith("py_trees") or c is object)
    wiring = {}
    for port in getattr(type(node), "input_ports", dict)() | getattr(type(node), "output_ports", dict)():
        key = node._get_blackboard_key(port)
        if key == node._default_port_storage_key(port):
            continue  # not wired: keeps its default
        wiring[port] = py_trees.blackboard.Blackboard.get(key) if "/_const/" in key else key
    settings = {a: getattr(node, a) for a in ("memory", "num_failures", "duration", "num_success", "source_key",
                                              "target_key") if hasattr(node, a)}
    if isinstance(node, py_trees.composites.Parallel):
        settings["policy"] = type(node.policy).__name__
    return (family, node.name, settings, dict(getattr(node, "params", {})), wiring)


def _round_trip(path: Path, tmp_path: Path) -> tuple[str, Path]:
    xml = btcpp.export_xml(path)
    back = tmp_path / f"{path.stem}_back.yaml"
    back.write_text(btcpp.import_xml(xml, source=f"{path.stem}.xml"))
    return xml, back


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_round_trip_gives_the_same_tree(path: Path, tmp_path: Path) -> None:
    _, back = _round_trip(path, tmp_path)
    first, second = load_tree(path), load_tree(back)
    a = [_signature(n) for n in preorder(first.root)]
    b = [_signature(n) for n in preorder(second.root)]
    assert a == b
    assert first.keys == second.keys
    assert first.inputs == second.inputs
    # and once more: the imported tree exports to the same trees
    again = ET.fromstring(btcpp.export_xml(back))
    assert len(again.findall("BehaviorTree")) == len(ET.fromstring(btcpp.export_xml(path)).findall("BehaviorTree"))


def _check_rules(xml: str) -> None:
    """BT.CPP 4's rules for what it reads (the ones the issue lists from xml_parsing.cpp)."""
    root = ET.fromstring(xml)
    assert root.tag == "root" and root.get("BTCPP_format") == "4"
    trees = root.findall("BehaviorTree")
    ids = {t.get("ID") for t in trees}
    if len(trees) > 1:
        assert root.get("main_tree_to_execute") in ids
    models = root.findall("TreeNodesModel")
    assert len(models) == 1
    declared: dict[str, set[str]] = {}
    for entry in models[0]:
        assert entry.tag in ("Action", "Condition", "Decorator", "Control", "SubTree"), entry.tag
        ports = set()
        for port in entry:
            assert port.tag in ("input_port", "output_port", "inout_port"), port.tag
            allowed = {"name", "type", "default"} | ({"description"} if entry.tag == "SubTree" else set())
            assert set(port.attrib) <= allowed
            t = port.get("type", "")
            assert t in CPP_TYPES or t.startswith("std::") or t[:1].isupper(), t
            ports.add(str(port.get("name")))
        declared[str(entry.get("ID"))] = ports
    names = set()
    for tree in trees:
        assert len(tree) == 1, tree.get("ID")
        for el in tree.iter():
            if el is tree:
                continue
            names.add(el.get("name"))
            if el.tag == "SubTree":
                assert el.get("ID") in ids
                allowed = declared[str(el.get("ID"))] | {"ID"}
            elif el.tag in btcpp.BUILTIN:
                allowed = set(btcpp.BUILTIN[el.tag])
            else:
                allowed = declared[el.tag]
            extra = set(el.attrib) - allowed - set(btcpp.RESERVED)
            assert not extra, (el.tag, extra)
    assert not ids & names, ids & names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_xml_keeps_btcpp_rules(path: Path) -> None:
    _check_rules(btcpp.export_xml(path))


def test_insert_pin_xml_models_every_skill_and_subtree() -> None:
    root = ET.fromstring(btcpp.export_xml(REPO / "trees" / "insert_pin.yaml"))
    model = root.find("TreeNodesModel")
    assert model is not None
    actions = {e.get("ID") for e in model.findall("Action")}
    used = {el.tag for t in root.findall("BehaviorTree") for el in t.iter() if el.tag in SKILLS}
    assert used and used == actions
    subtrees = {e.get("ID") for e in model.findall("SubTree")}
    assert subtrees == {t.get("ID") for t in root.findall("BehaviorTree")}
    locate = model.find("Action[@ID='locate_holes']")
    assert locate is not None and locate.find("output_port[@name='holes']") is not None
    assert root.find(".//SubTree[@ID='insert_pin']").get("_autoremap") == "true"  # type: ignore[union-attr]


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_btcpp_itself_reads_the_xml(path: Path) -> None:
    bt = pytest.importorskip("behaviortreepy", reason="behaviortreepy (BT.CPP 4's Python binding) not installed")
    xml = btcpp.export_xml(path)
    root = ET.fromstring(xml)
    factory = bt.BehaviorTreeFactory()
    model = root.find("TreeNodesModel")
    assert model is not None
    for entry in model:
        if entry.tag == "Action":
            factory.register_simple_action(entry.get("ID"), lambda node: bt.NodeStatus.SUCCESS)
        elif entry.tag == "Decorator":
            factory.register_simple_decorator(entry.get("ID"), lambda status, node: status)
    factory.register_behavior_tree_from_text(xml)
    assert set(factory.registered_behavior_trees()) == {t.get("ID") for t in root.findall("BehaviorTree")}


def test_import_refuses_what_pinsert_cannot_run() -> None:
    with pytest.raises(ConfigError, match="not well-formed"):
        btcpp.import_xml("<root", "x.xml")
    with pytest.raises(ConfigError, match="BTCPP_format"):
        btcpp.import_xml("<root><BehaviorTree ID='a'><wait/></BehaviorTree></root>", "x.xml")
    four = '<root BTCPP_format="4"><BehaviorTree ID="a">{}</BehaviorTree></root>'
    with pytest.raises(ConfigError, match="no skill"):
        btcpp.import_xml(four.format("<NoSuchNode/>"), "x.xml")
    with pytest.raises(ConfigError, match="no parameter or port"):
        btcpp.import_xml(four.format('<wait secs="1"/>'), "x.xml")
    with pytest.raises(ConfigError, match="scripting"):
        btcpp.import_xml(four.format('<wait _skipIf="x &gt; 1"/>'), "x.xml")
    body = '<Sequence><wait seconds="2"/><Timeout msec="500"><wait/></Timeout></Sequence>'
    tree = btcpp.import_xml(four.format(body))
    assert "seconds: 2.0" in tree and "timeout: 0.5" in tree


def test_cli_export_and_import(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    xml = tmp_path / "demo.xml"
    assert main(["export", "--format", "btcpp", str(REPO / "trees" / "demo.yaml"), "--out", str(xml)]) == 0
    out = tmp_path / "demo.yaml"
    assert main(["import", str(xml), "--out", str(out)]) == 0
    assert f"wrote {out}: ok" in capsys.readouterr().out
    assert main(["import", str(xml), "--out", str(out)]) == 2  # exists


def test_import_refuses_a_bad_number_with_a_message() -> None:
    xml = '<root BTCPP_format="4"><BehaviorTree ID="a"><Timeout msec="{t}"><wait/></Timeout></BehaviorTree></root>'
    with pytest.raises(ConfigError, match="<Timeout>: invalid literal"):
        btcpp.import_xml(xml, "x.xml")
