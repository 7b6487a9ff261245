"""The GRBL and CAN drivers on emulators bound to the simulated world (sim-over-drivers.yaml)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pinsert.base.errors import ConfigError, DeviceFault
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.interfaces import Cell, GripperState, MotionState, Vec3

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "configs" / "cells" / "sim-over-drivers.yaml"



def run_until(cell: Cell, cond: Callable[[], bool], limit: float = 5.0) -> float:
    t_end = cell.clock.now() + limit
    while not cond():
        if cell.clock.now() > t_end:
            raise AssertionError("condition not met in cell time")
        cell.clock.advance(0.001)
    return float(cell.clock.now())


def world(cell: Cell) -> Any:
    return cell.camera._world  # type: ignore[attr-defined]  # the test looks behind the HAL


def move_and_sense(seed: int) -> tuple[float, tuple[float, float, float], np.ndarray]:
    with open_cell(CELL, seed=seed) as cell:
        cell.robot.move_to(Vec3(10.0, 50.0, -5.0), speed=100.0)
        assert cell.robot.state() == MotionState.MOVING
        t = run_until(cell, lambda: cell.robot.state() == MotionState.IDLE)
        return t, cell.robot.position().as_tuple(), cell.forces[0].history(0.05)


def test_motion_over_grbl_is_the_worlds_and_runs_are_repeatable() -> None:
    t1, p1, f1 = move_and_sense(seed=5)
    t2, p2, f2 = move_and_sense(seed=5)
    assert p1 == pytest.approx((10.0, 50.0, -5.0), abs=1e-3)
    assert (t1, p1) == (t2, p2)
    np.testing.assert_array_equal(f1, f2)
    assert f1.shape == (51, 2)  # the world's 1 kHz samples, over CAN


def test_servo_jog_and_stop_through_the_world() -> None:
    with open_cell(CELL, seed=1) as cell:
        z = cell.wrist.z
        z.jog(-10.0)
        run_until(cell, lambda: z.position() < -1.0)
        w = world(cell)
        assert w.axis_reading("wrist.z")[0] == pytest.approx(z.position(), abs=0.1)  # one poll old at most
        z.stop()
        run_until(cell, lambda: z.state() == MotionState.IDLE)
        stopped = z.position()
        assert w.axis_reading("wrist.z")[0] == pytest.approx(stopped, abs=1e-6)
        assert -3.0 < stopped < -1.0  # stopped within a few ms of the command


def test_gripper_and_lights_are_the_controllers_outputs() -> None:
    with open_cell(CELL, seed=1) as cell:
        w = world(cell)
        cell.back_light.set(True)
        cell.front_light.set(True, 0.5)
        cell.gripper.close_fingers()
        run_until(cell, lambda: cell.gripper.state() == GripperState.CLOSED)
        run_until(cell, lambda: w.lights.back_on and w.lights.front_on, limit=0.2)
        assert w.lights.front_level == pytest.approx(0.5)
        cell.back_light.set(False)  # the gantry's flood: the effector's (the gripper's) stays on
        run_until(cell, lambda: not w.lights.back_on, limit=0.2)
        cell.clock.advance(0.1)
        assert w.gripper.value == "closed"


def test_a_stalled_axis_is_an_alarm_of_its_controller() -> None:
    faults = [{"kind": "axis_stall", "axis": "wrist.x", "start": 0.05}]
    with open_cell(CELL, seed=1, overrides={"sim": {"faults": faults}}) as cell:
        x = cell.wrist.x
        x.jog(5.0)
        run_until(cell, lambda: x.state() == MotionState.FAULT)
        with pytest.raises(DeviceFault, match="ALARM:1"):
            x.jog(5.0)
        assert cell.wrist.z.state() == MotionState.FAULT  # the whole controller is in alarm
        assert cell.robot.state() == MotionState.IDLE  # the other controller is not


@pytest.mark.slow
def test_full_three_wire_job_through_the_drivers(tmp_path: Path) -> None:
    """The demo job (3 wires) on the simulated cell behind GRBL on ptys and CAN: all inserted."""
    from pinsert.app.jobs import run_job

    results = run_job(ROOT / "configs" / "jobs" / "demo.yaml", CELL, seed=1, out_dir=tmp_path,
                      progress=False, ticklog=False)
    wires = results["wires"]
    assert [w["inserted"] for w in wires] == [True, True, True], [w["reason"] for w in wires]
    assert all(w["peak_force_n"] < 10.0 for w in wires)  # the force the cell must never exceed
    assert all(w["lateral_error_mm"] is not None and w["lateral_error_mm"] < 0.4 for w in wires)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("pins: {P: beam1, Z: beam2}", "pins: {P: beam1, Z: beam3}",
         "'backends.grbl.emulators.effector.pins.Z' must be 'beam1' or 'beam2', got 'beam3'"),
        ("Y: platform}", "Y: platfrom}", "'backends.grbl.emulators.effector.axes.Y' must be one of robot.x"),
        ("emulator: {world: true}", "emulator: {world: true, nose: 0.1}",
         "unknown key 'nose' in backends.canforce.emulator (did you mean 'noise'?)"),
        ("radius=8", "radius=inf", "option 'radius' must be a finite number, got 'inf'"),
        ("settle=0.06", "settle=20", "option 'settle' must be in [0, 10], got 20"),
    ],
)
def test_emulator_sections_and_device_options_are_declared(tmp_path: Path, old: str, new: str, message: str) -> None:
    text = CELL.read_text()
    assert old in text
    p = tmp_path / "cell.yaml"
    p.write_text(text.replace(old, new).replace("../connectors", str(ROOT / "configs" / "connectors")))
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        open_cell(p, seed=0)
    assert re.match(rf"{re.escape(str(p))}:\d+:\d+: ", str(err.value))
