"""``autoremap: true`` on skill and subtree nodes, and subtree ports typed by name."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from pinsert.base.clock import SimClock
from pinsert.base.registry import Registry, RegistryError
from pinsert.bt.loader import PORT_TYPES, load_tree, porttypes, validate
from pinsert.bt.registry import SKILLS
from pinsert.bt.runner import Runner
from pinsert.bt.skill import PortInformation, Skill


def tree(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\n" + text)
    return f


def keys(loaded: Any, name: str) -> dict[str, str]:
    (node,) = [n for n in loaded.root.iterate() if n.name == name]
    return {p: node._get_blackboard_key(p) for p in [*node.input_ports(), *node.output_ports()]}


def run(loaded: Any) -> Status:
    return Runner(loaded.root, SimClock(), 100.0).run().status


def test_autoremap_wires_each_unlisted_port_of_a_skill_to_the_key_of_its_name(tmp_path: Path) -> None:
    f = tree(
        tmp_path,
        "root:\n  sequence:\n"
        "    - {skill: set_value, ports: {value: 2.5, out: '{x}'}}\n"
        "    - {skill: t_read_float, name: Copy, autoremap: true}\n"
        "    - {skill: t_read_float, name: Copy again, autoremap: true, ports: {y: '{z}'}}\n",
    )
    loaded = load_tree(f)
    assert keys(loaded, "Copy") == {"x": "/x", "y": "/y"}
    assert keys(loaded, "Copy again") == {"x": "/x", "y": "/z"}  # what is listed wins
    assert run(loaded) == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.storage["/y"] == 2.5


SUBTREES = """main: top
subtrees:
  top:
    root:
      sequence:
        - {skill: set_value, ports: {value: 2.5, out: "{x}"}}
        - {skill: set_value, ports: {value: 9.0, out: "{gain}"}}
        - {subtree: copy, autoremap: true}
        - {skill: check_value, ports: {value: "{y}", expected: 2.5}}
  copy:
    ports:
      x: {type: float}
      y: {type: float, direction: out}
      gain: {type: float, default: 1.0}
    root: {skill: t_read_float, name: Inner, autoremap: true}
"""


def test_autoremap_wires_a_subtrees_declared_ports_but_leaves_a_default_alone(tmp_path: Path) -> None:
    loaded = load_tree(tree(tmp_path, SUBTREES))
    assert keys(loaded, "Inner") == {"x": "/x", "y": "/y"}
    assert run(loaded) == Status.SUCCESS
    storage = py_trees.blackboard.Blackboard.storage
    assert storage["/copy/gain"] == 1.0 and storage["/gain"] == 9.0


def test_autoremap_to_a_key_nothing_writes_is_reported_at_the_autoremap(tmp_path: Path) -> None:
    f = tree(
        tmp_path,
        "main: top\nsubtrees:\n"
        "  top:\n    root:\n      sequence: [{subtree: reader, autoremap: true}]\n"
        "  reader:\n    ports: {text: {type: str}}\n    root: {skill: t_read_text, autoremap: true}\n",
    )
    assert [str(e) for e in validate(f)] == [
        f"{f}:6:47: port 'text' of subtree 'reader' (autoremap) is wired to '/text', which nothing in the tree "
        f"writes and no tree input supplies; port 'text' of skill 't_read_text' ('reader') (autoremap) at {f}:9:43 "
        "reads it"
    ]


def test_autoremap_takes_true_or_false_on_skills_and_subtrees_only(tmp_path: Path) -> None:
    f = tree(
        tmp_path,
        "root:\n  sequence:\n    - {skill: t_read_float, autoremap: yes please}\n  autoremap: true\n",
    )
    assert [str(e) for e in validate(f)] == [
        f"{f}:4:40: 'autoremap' must be true or false, got a string",
        f"{f}:5:3: unknown key 'autoremap' in a sequence node; expected: sequence, name, memory",
    ]


def test_subtree_ports_name_the_types_skills_pass_each_other(tmp_path: Path) -> None:
    from pinsert.skills.types import Reference

    assert porttypes.lookup_type("Reference", SKILLS) is Reference
    f = tree(
        tmp_path,
        "root: {subtree: top}\nsubtrees:\n  top:\n"
        "    ports: {r: {type: Refrence, direction: out}}\n    root: {skill: succeed}\n",
    )
    (e,) = validate(f)
    assert e.message.startswith("unknown type 'Refrence' of port 'r' (did you mean 'Reference'?); expected one of: ")
    assert "int, float, str, bool, list, dict, any, " in e.message and "Reference" in e.message


@dataclass(frozen=True)
class Probe:
    """A type only the skills below pass."""

    depth: float


class MakesProbe(Skill):
    """Writes a Probe."""

    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS = {"probe": PortInformation(Probe)}


@pytest.fixture
def probe_registry() -> Iterator[Registry[Any]]:
    reg: Registry[Any] = Registry("skill")
    reg.add("makes_probe", MakesProbe)
    yield reg
    PORT_TYPES.remove("Probe")
    porttypes._ambiguous.pop("Probe", None)


def test_a_plugins_port_types_are_learned_from_its_skills(probe_registry: Registry[Any]) -> None:
    assert "Probe" not in PORT_TYPES
    assert porttypes.lookup_type("Probe", probe_registry) is Probe
    assert PORT_TYPES.entry("Probe").source == "port 'probe' of skill 'makes_probe'"


def test_two_types_of_one_name_are_refused(probe_registry: Registry[Any]) -> None:
    other = type("Probe", (), {"__module__": "elsewhere"})
    clash = type("MakesOtherProbe", (MakesProbe,), {"OUTPUT_PORTS": {"other": PortInformation(other)}})
    probe_registry.add("makes_other_probe", clash)
    with pytest.raises(RegistryError, match="type name 'Probe' is ambiguous: ") as info:
        porttypes.lookup_type("Probe", probe_registry)
    assert "elsewhere:Probe (port 'other' of skill 'makes_other_probe')" in str(info.value)
    assert "test_loader_autoremap:Probe (port 'probe' of skill 'makes_probe')" in str(info.value)
