"""Two branches of a parallel never command the same thing of the cell (issue 16).

The loader refuses, at the parallel's line, a tree in which two of its branches hold skills
that command a common resource (``Skill.COMMANDS``), however deep they sit under each branch:
decorators, subtrees, sequences and fallbacks change nothing.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from py_trees.common import Status

from pinsert.app.cli import main
from pinsert.base.registry import Registry
from pinsert.bt.loader import load_tree, validate
from pinsert.bt.registry import SKILLS
from pinsert.bt.skill import EVERY_RESOURCE, RESOURCES, Skill
from pinsert.skills.base import CellSkill

ROOT = Path(__file__).resolve().parent.parent


def write(tmp_path: Path, text: str, name: str = "tree.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text).lstrip())
    return path


def line_of(path: Path, text: str) -> int:
    lines = [i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line]
    assert len(lines) == 1, lines
    return lines[0]


def test_two_branches_moving_the_robot_are_refused_at_the_parallel(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          sequence:
            - skill: wait
            - parallel:
                - sequence:
                    - {skill: measure_orientation, name: Turn beams}
                    - {skill: release_pin}
                - {skill: retract, name: Travel}
    """)
    errors = validate(path)
    assert [str(e) for e in errors] == [
        f"{path}:5:7: parallel: branches 'Sequence' and 'Travel' both command robot.y: "
        f"skill 'release_pin' ({path}:8:16) and skill 'retract' ('Travel') ({path}:9:12)"
    ]


def test_a_skill_deep_under_a_branch_counts_through_decorators_subtrees_and_fallbacks(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        main: top
        subtrees:
          lift:
            root:
              fallback:
                - {skill: fail}
                - retry: 2
                  child: {skill: release_pin, name: Lift}
          top:
            root:
              parallel:
                - timeout: 5.0
                  child: {subtree: lift, name: Lift it}
                - inverter:
                  child:
                    sequence:
                      - {skill: wait}
                      - {skill: acquire_pin, params: {which: led}}
    """)
    (e,) = validate(path)
    assert e.location is not None and e.location.line == line_of(path, "parallel:")
    assert e.message.startswith(
        "parallel: branches 'Timeout' and 'Inverter' both command gripper, robot.y: "
        f"skill 'release_pin' ('Lift') ({path}:{line_of(path, 'release_pin')}:"
    )
    assert f"and skill 'acquire_pin' ({path}:{line_of(path, 'acquire_pin')}:" in e.message


def test_the_beam_turn_beside_the_travel_loads_and_so_do_a_light_and_the_robot(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          sequence:
            - parallel:
                - {skill: measure_orientation, name: Turn beams}
                - {skill: retract, name: Travel}
                - {skill: set_light, params: {light: back, lit: true}}
                - {skill: wait}
            - parallel:
                - {skill: set_light, params: {light: front, lit: true}}
                - {skill: release_pin}
    """)
    assert validate(path) == []
    assert load_tree(path).node_count == 9


def test_a_plain_skill_commands_nothing_and_runs_beside_anything(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          parallel:
            - {skill: retract}
            - {skill: wait}
            - {skill: log_message, params: {message: moving}}
    """)
    assert validate(path) == []
    for name in ("wait", "fail", "check_value", "log_message", "succeed", "set_value", "count"):
        assert not SKILLS.get(name).COMMANDS, name


def test_each_pair_of_branches_in_conflict_is_reported(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          parallel:
            - {skill: retract, name: A}
            - {skill: release_pin, name: B}
            - {skill: set_light, name: C, params: {light: back, lit: false}}
            - {skill: locate_holes, name: D, ports: {connector: circular13}}
    """)
    messages = sorted(e.message for e in validate(path))
    assert [m.split(":")[1] for m in messages] == [
        " branches 'A' and 'B' both command robot.y",
        " branches 'C' and 'D' both command light.back",
    ]


def test_an_inner_parallel_is_checked_at_its_own_line(tmp_path: Path) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          parallel:
            - {skill: measure_orientation}
            - parallel:
                - {skill: retract}
                - {skill: release_pin}
    """)
    (e,) = validate(path)
    assert e.location is not None and (e.location.line, e.location.col) == (5, 7)
    assert "both command robot.y" in e.message


class Undeclared(CellSkill):
    """A plugin's cell skill that does not say what it commands."""

    INPUT_PORTS = {}
    OUTPUT_PORTS = {}

    def step(self) -> Status:
        return Status.SUCCESS


class Lamp(CellSkill):
    """A plugin's cell skill that switches the front light only."""

    COMMANDS = frozenset({"light.front"})
    INPUT_PORTS = {}
    OUTPUT_PORTS = {}

    def step(self) -> Status:
        return Status.SUCCESS


def plugin_registry() -> Registry[type]:
    registry: Registry[type] = Registry("skill")
    registry.add("undeclared", Undeclared, source="test plugin")
    registry.add("lamp", Lamp, source="test plugin")
    registry.add("wait", SKILLS.get("wait"))
    return registry


def test_an_undeclared_cell_skill_owns_every_resource_and_runs_beside_nothing_that_commands(tmp_path: Path) -> None:
    assert Undeclared.COMMANDS is EVERY_RESOURCE and EVERY_RESOURCE == RESOURCES
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          sequence:
            - parallel:
                - {skill: undeclared, name: Mine}
                - {skill: lamp}
            - parallel:
                - {skill: undeclared}
                - {skill: wait}
    """)
    (e,) = validate(path, registry=plugin_registry())
    assert str(e) == (
        f"{path}:4:7: parallel: branches 'Mine' and 'lamp' both command light.front: skill 'undeclared' ('Mine') "
        f"({path}:5:12; it declares no COMMANDS, so it owns every resource) and skill 'lamp' ({path}:6:12)"
    )


def test_a_declaration_naming_an_unknown_resource_fails_at_class_definition() -> None:
    with pytest.raises(TypeError, match=r"Typo.COMMANDS: unknown resource\(s\) robot.Y; known: camera, forces"):

        class Typo(Skill):
            COMMANDS = frozenset({"robot.Y"})

    with pytest.raises(TypeError, match="must be a frozenset of resource names"):

        class Listed(Skill):
            COMMANDS = ["robot.y"]  # type: ignore[assignment]


def test_pinsert_validate_reports_it_like_any_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, """
        pinsert_tree: 1
        root:
          parallel:
            - {skill: retract}
            - {skill: acquire_pin}
    """)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:3:3: parallel: branches 'retract' and 'acquire_pin' both command robot.x, robot.y, robot.z, " \
           "wrist.x and 1 more: skill 'retract'" in err
    assert "Traceback" not in err


def test_every_shipped_tree_and_job_still_loads(capsys: pytest.CaptureFixture[str]) -> None:
    files = sorted(str(p) for p in [*(ROOT / "trees").glob("*.yaml"), *(ROOT / "configs" / "jobs").glob("*.yaml")])
    assert len(files) >= 8
    assert main(["validate", *files]) == 0, capsys.readouterr()


def test_pinsert_skills_shows_what_each_skill_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["skills"]) == 0
    text = capsys.readouterr().out
    assert "retract - Stop the wrist" in text
    assert "\n    commands: robot.x, robot.y, robot.z, wrist.x, wrist.z\n" in text
    assert "wait - " in text and "\n    commands: nothing\n" in text
    assert main(["skills", "--json"]) == 0
    by_name = {s["name"]: s for s in json.loads(capsys.readouterr().out)}
    assert by_name["measure_orientation"]["commands"] == ["platform"]
    assert by_name["locate_holes"]["commands"] == ["light.back"]
    assert by_name["wait"]["commands"] == []
