"""Every built-in skill's ``COMMANDS`` declaration is true: it commands nothing it does not declare.

The loader lets two branches of a parallel run side by side when their skills' declarations
are disjoint (tests/test_loader_parallel.py), so a declaration that forgets something is a
collision on the cell. The declarations are checked against what the skills do, not against
what they say:

* on the mocked HAL, each skill alone, run to its end and pre-empted half-way: every command
  its fakes recorded (``mock_cell.all_calls()``; queries are free) must be in its declaration;
* on the simulated cell, the shipped ``trees/insert_pin.yaml`` (teach, then one pin): each
  device command is attributed to the skill whose ``initialise``/``update``/``terminate`` is
  on the stack when it is made.

Together the two must exercise every built-in skill that declares what it commands.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import pytest
from py_trees.common import Status

from pinsert.bt.registry import SKILLS
from pinsert.bt.skill import EVERY_RESOURCE, RESOURCES, Skill
from pinsert.hal.interfaces import Axis, Camera, ForceSensor, Gripper, Light, Platform, Robot, Stations, Wrist
from pinsert.hal.mock import setup_skill, tick_for
from pinsert.perception.geometry import beams_from_grasp

ROBOT = frozenset({"robot.x", "robot.y", "robot.z"})
WRIST = frozenset({"wrist.x", "wrist.z"})
AXES = {"robot.x": "robot.x", "robot.y": "robot.y", "robot.z": "robot.z", "wrist.x": "wrist.x", "wrist.z": "wrist.z",
        "platform": "platform", "platform.axis": "platform"}
"""Axis name (sim, mock) -> the resource it is."""

AXIS_COMMANDS = ("move_to", "jog", "stop", "reset")
DEVICE_COMMANDS: dict[str, dict[str, frozenset[str]]] = {
    "robot": {"move_to": ROBOT, "stop": ROBOT, "reset": ROBOT},
    "wrist": {"stop": WRIST, "reset": WRIST},
    "platform": {"zero": frozenset({"platform"}), "arm_beams": frozenset({"platform"})},
    "gripper": {"open": frozenset({"gripper"}), "close_fingers": frozenset({"gripper"})},
    "front_light": {"set": frozenset({"light.front"})},
    "back_light": {"set": frozenset({"light.back"})},
    "camera": {"set_exposure": frozenset({"camera"}), "set_gain": frozenset({"camera"})},
    "force1": {"tare": frozenset({"forces"})},
    "force2": {"tare": frozenset({"forces"})},
    "stations": {"present_pin": frozenset({"stations.feeder"}), "load_connector": frozenset({"stations.fixture"})},
}
"""Device name -> its commands (every method that changes something) -> the resources each commands."""


def commanded(device: str, method: str, is_axis: bool) -> frozenset[str]:
    """The resources a call of ``device.method`` commands; AssertionError for a command this test does not know."""
    if is_axis:
        if method not in AXIS_COMMANDS:
            raise AssertionError(f"unknown axis command {device}.{method}: add it to this test")
        return frozenset({AXES[device]})
    table = DEVICE_COMMANDS.get(device)
    if table is None or method not in table:
        raise AssertionError(f"unknown device command {device}.{method}: add it to this test")
    return table[method]


def test_the_resource_table_covers_every_resource_and_every_command_of_the_hal() -> None:
    used = frozenset(AXES.values()).union(*(r for t in DEVICE_COMMANDS.values() for r in t.values()))
    assert used == RESOURCES
    # every abstract method of the HAL's devices is either a query or one of the commands above
    queries = {"position", "velocity", "state", "max_speed", "limits", "radius", "beam_events", "beams_blocked",
               "sample_rate", "latest", "history", "is_on", "level", "frame_rate", "resolution", "exposure",
               "poses", "fixture_state", "pin_ready", "describe", "close"}
    commands = set(AXIS_COMMANDS) | {m for t in DEVICE_COMMANDS.values() for m in t}
    for cls in (Axis, Robot, Wrist, Platform, Gripper, Light, Camera, ForceSensor, Stations):
        public = {n for n in dir(cls) if (not n.startswith("_") and callable(getattr(cls, n, None)))
                  or isinstance(getattr(cls, n, None), property)}
        assert public - queries - commands == set(), cls.__name__


@dataclass
class Record:
    """What each skill commanded: skill class -> resource -> the first call that commanded it."""

    by_skill: dict[type, dict[str, str]] = field(default_factory=lambda: defaultdict(dict))
    exercised: set[type] = field(default_factory=set)

    def add(self, cls: type, device: str, method: str, is_axis: bool) -> None:
        for r in commanded(device, method, is_axis):
            self.by_skill[cls].setdefault(r, f"{device}.{method}()")

    def violations(self) -> list[str]:
        out = []
        for cls, used in sorted(self.by_skill.items(), key=lambda kv: kv[0].__name__):
            extra = sorted(set(used) - cls.COMMANDS)
            if extra:
                calls = ", ".join(f"{r} ({used[r]})" for r in extra)
                out.append(f"{cls.__name__} commands {calls} but declares COMMANDS = {sorted(cls.COMMANDS)}")
        return out


def builtin_skills() -> dict[str, type]:
    return {n: SKILLS.get(n) for n in SKILLS.names() if SKILLS.get(n).__module__.startswith("pinsert.skills.")}


def check_mock_run(record: Record, cls: type, cell: Any) -> None:
    record.exercised.add(cls)
    axes = set(cell.axes())
    for call in cell.all_calls():
        if call.method != "close":
            record.add(cls, call.device, call.method, call.device in axes)


# ------------------------------------------------------------------------------ mocked HAL
def _grasp() -> Any:
    from pinsert.skills.types import GraspInfo

    return GraspInfo(theta_deg=3.0, offset_mm=1.25, vertical_deg=87.0, pin="production")


def _reference() -> Any:
    from pinsert.skills.types import ImageGains, Reference

    gains = ImageGains(down_px_per_mm=9.6, forward_px_per_mm=5.5, right_px_per_mm=11.1)
    return Reference(image=(160.0, 60.0), axis_x=0.0, axis_z=11.2, contact_y=32.0, strip_offset_px=30.0,
                     gains=gains, taught_at=0.0)


ON_THE_SIM = ("led_touch", "acquire_pin", "measure_orientation", "return_pin", "move_above_reference",
              "descend_to_strip", "advance_to_strip", "sidestep_to_hole", "insert_to_detent", "release_pin",
              "locate_holes", "place_connector", "check_bend")
"""Skills the simulated run of trees/insert_pin.yaml makes command something (its test checks it)."""

SCENARIOS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    # skill name -> (parameters, inputs); each is run to its end, then again pre-empted half-way
    "acquire_pin": ({"which": "production"}, {"pin_type": "silver_064"}),
    "return_pin": ({"which": "led"}, {}),
    "reject_pin": ({}, {}),
    "measure_orientation": ({}, {}),
    "release_pin": ({}, {}),
    "retract": ({}, {}),
    "set_light": ({"light": "back", "lit": True, "level": 0.5}, {}),
    "adjust_lighting": ({}, {}),
    "place_connector": ({}, {"connector": "circular13"}),
    "insert_to_detent": ({}, {}),
    "check_lighting": ({}, {}),
    "begin_wire": ({}, {"hole": 3}),
    "skip_hole": ({}, {}),
    "move_above_reference": ({}, {"pin_length_max": 40.0}),
    "wait": ({"seconds": 0.1}, {}),
    "log_message": ({"message": "hello"}, {}),
    "succeed": ({}, {}),
    "fail": ({}, {}),
}


def _run_on_mock(mock_cell: Any, name: str, preempt_after: float | None) -> type:
    cls = SKILLS.get(name)
    params, inputs = SCENARIOS[name]
    inputs = dict(inputs)
    declared = cls.input_ports()
    if "reference" in declared:
        inputs.setdefault("reference", _reference())
    if "grasp" in declared:
        inputs.setdefault("grasp", _grasp())
    mock_cell.platform.script_beams(*beams_from_grasp(3.0, 1.25, mock_cell.platform.radius))
    mock_cell.camera.script(mock_cell.camera.blank(3 if name == "adjust_lighting" else 40))  # too dark: adjust
    mock_cell.forces[0].script(lambda t: 0.0 if t < 0.5 else 6.0)
    mock_cell.advance(0.1)  # the first frames exist
    skill = setup_skill(cls(**params), mock_cell, inputs={k: v for k, v in inputs.items() if k in declared})
    result = tick_for(skill, mock_cell, preempt_after if preempt_after is not None else 20.0)
    if preempt_after is not None and result.status is Status.RUNNING:
        skill.stop(Status.INVALID)
    tick_for(skill, mock_cell, 0.05) if skill.status is Status.RUNNING else None
    return cls


def test_every_built_in_skill_that_commands_something_is_exercised() -> None:
    missing = sorted(n for n, c in builtin_skills().items()
                     if c.COMMANDS and c.COMMANDS is not EVERY_RESOURCE and n not in {*SCENARIOS, *ON_THE_SIM})
    assert missing == [], f"no run checks what {missing} command: add a scenario"


@pytest.mark.parametrize("preempt_after", [None, 0.15], ids=["to-the-end", "pre-empted"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_on_the_mocked_hal_a_skill_commands_only_what_it_declares(
    mock_cell: Any, name: str, preempt_after: float | None
) -> None:
    record = Record()
    cls = _run_on_mock(mock_cell, name, preempt_after)
    check_mock_run(record, cls, mock_cell)
    assert record.violations() == []
    if preempt_after is None:  # the scenario reaches what the skill is for: it is no empty check
        assert bool(record.by_skill.get(cls)) == bool(cls.COMMANDS), dict(record.by_skill)


def test_a_declaration_missing_an_entry_is_caught(mock_cell: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check itself can fail: retract without wrist.x in its declaration is reported."""
    cls = SKILLS.get("retract")
    monkeypatch.setattr(cls, "COMMANDS", cls.COMMANDS - {"wrist.x"})
    record = Record()
    check_mock_run(record, _run_on_mock(mock_cell, "retract", None), mock_cell)
    (message,) = record.violations()
    assert message.startswith("Retract commands wrist.x (wrist.stop()) but declares COMMANDS = ")


# ------------------------------------------------------------------------------ simulated cell
class _Attributor:
    """Records each device command against the skill whose tick (or terminate) is running."""

    def __init__(self, record: Record) -> None:
        self.record = record
        self.stack: list[type] = []
        self.unattributed: list[str] = []

    def skill_method(self, orig: Any) -> Any:
        def wrapper(skill: Skill, *args: Any, **kwargs: Any) -> Any:
            self.stack.append(type(skill))
            self.record.exercised.add(type(skill))
            try:
                return orig(skill, *args, **kwargs)
            finally:
                self.stack.pop()

        return wrapper

    def device_method(self, orig: Any, method: str) -> Any:
        def wrapper(device: Any, *args: Any, **kwargs: Any) -> Any:
            is_axis = isinstance(device, Axis)
            if self.stack:
                self.record.add(self.stack[-1], device.name, method, is_axis)
            else:
                self.unattributed.append(f"{device.name}.{method}")
            return orig(device, *args, **kwargs)

        return wrapper


def _patch(monkeypatch: pytest.MonkeyPatch, attributor: _Attributor, cell: Any) -> None:
    devices = [*cell.devices().values(), cell.robot.x, cell.robot.y, cell.robot.z, cell.wrist.x, cell.wrist.z,
               cell.platform.axis]
    patched = set()
    for dev in devices:
        methods = AXIS_COMMANDS if isinstance(dev, Axis) else tuple(DEVICE_COMMANDS[dev.name])
        for m in methods:
            if (type(dev), m) not in patched and hasattr(type(dev), m):
                patched.add((type(dev), m))
                monkeypatch.setattr(type(dev), m, attributor.device_method(getattr(type(dev), m), m))
    for cls in builtin_skills().values():
        for m in ("initialise", "update", "terminate"):
            monkeypatch.setattr(cls, m, attributor.skill_method(getattr(cls, m)))


@pytest.mark.slow  # one pin on the simulated cell: some 30 s of cell time
def test_on_the_simulated_cell_insert_pin_commands_only_what_each_skill_declares(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from pathlib import Path

    from sim_util import open_sim

    from pinsert.bt.loader import load_tree
    from pinsert.bt.runner import Runner

    root = Path(__file__).resolve().parent.parent
    record = Record()
    attributor = _Attributor(record)
    cell = open_sim(seed=1)
    _patch(monkeypatch, attributor, cell)
    tree = load_tree(root / "trees" / "insert_pin.yaml")
    result = Runner(tree.root, cell.clock, 1000.0, cell=cell, max_time=120.0).run()
    assert result.status is Status.SUCCESS, result.reason
    assert record.violations() == []
    commanding = {n for n, c in builtin_skills().items() if record.by_skill.get(c)}
    assert set(ON_THE_SIM) <= commanding, sorted(set(ON_THE_SIM) - commanding)
