"""The mocked HAL's pytest fixtures and helpers, shown on a skill under test; the mock:// backend."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from pinsert.base.errors import ConfigError, DeviceTimeout
from pinsert.bt.skill import Param, PortInformation, Skill
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.interfaces import Cell, MotionState
from pinsert.hal.mock import MockCell, MockForceSensor, MockRobot, preempt, setup_skill, tick_for, tick_until_done

REPO = Path(__file__).resolve().parents[1]


class JogUntilForce(Skill):
    """Jog the robot's vertical axis until the fingertip force exceeds a threshold."""

    PARAMETERS = {
        "velocity": Param(float, -5.0, "jog velocity, mm/s"),
        "timeout": Param(float, 2.0, "give up after this many seconds", min=0.0),
    }
    INPUT_PORTS = {"threshold": PortInformation(float, description="contact force, N")}
    OUTPUT_PORTS = {"contact_y": PortInformation(float, required=False, description="height at contact, mm")}

    def initialise(self) -> None:
        self._threshold = float(self.get_input("threshold"))
        self._t0 = self.now()
        self._seen = False
        self.cell.robot.y.jog(self.params["velocity"])
        self._jogging = True

    def update(self) -> Status:
        try:
            force = max(sensor.latest().force for sensor in self.cell.forces)
        except DeviceTimeout as exc:
            if not self._seen and self.now() - self._t0 <= self.params["timeout"]:
                return Status.RUNNING  # a sensor opened now has its first sample one period later
            self.log.warning("no force reading: %s", exc)
            return Status.FAILURE
        self._seen = True
        if force >= self._threshold:
            self.set_output("contact_y", self.cell.robot.y.position())
            return Status.SUCCESS
        if self.now() - self._t0 > self.params["timeout"]:
            return Status.FAILURE
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if getattr(self, "_jogging", False):
            self.cell.robot.y.stop()
            self._jogging = False


# -- the skill under test ------------------------------------------------------------------


def test_skill_succeeds_and_stops_when_force_rises(mock_cell: MockCell) -> None:
    mock_cell.forces[1].script(lambda t: 0.0 if t < 0.3 else 2.5)
    skill = setup_skill(JogUntilForce(velocity=-4.0), mock_cell, inputs={"threshold": 1.0})
    result = tick_until_done(skill, mock_cell, max_ticks=1000, dt=0.001)
    assert result.status == Status.SUCCESS
    assert result.time == pytest.approx(0.3)
    assert result.ticks == 301
    mock_cell.robot.y.assert_called("jog", -4.0, since=0.0)
    mock_cell.robot.y.assert_stopped(since=0.3)
    contact = skill.get_last_output("contact_y")
    assert contact == pytest.approx(-4.0 * (0.3 - 0.005))
    mock_cell.advance(0.1)
    assert mock_cell.robot.y.state() is MotionState.IDLE
    assert mock_cell.robot.y.position() == pytest.approx(contact - 4.0 * 0.005)  # stop latency


def test_force_scripted_from_the_axis_trajectory(mock_cell: MockCell) -> None:
    y = mock_cell.robot.y
    surface = -1.5
    mock_cell.forces[0].script(lambda t: max(0.0, (surface - y.position_at(t)) * 20.0))  # 20 N/mm
    skill = setup_skill(JogUntilForce(velocity=-5.0), mock_cell, inputs={"threshold": 1.0})
    assert tick_until_done(skill, mock_cell).status == Status.SUCCESS
    assert skill.get_last_output("contact_y") == pytest.approx(surface - 0.05, abs=0.006)
    history = mock_cell.forces[0].history(0.05)
    assert history[0, 1] == 0.0 and history[-1, 1] >= 1.0  # the rise is in the sensor's history


def test_skill_fails_and_stops_when_no_contact(mock_cell: MockCell) -> None:
    skill = setup_skill(JogUntilForce(timeout=0.5), mock_cell, inputs={"threshold": 1.0})
    result = tick_until_done(skill, mock_cell, max_ticks=2000)
    assert result.status == Status.FAILURE
    assert result.time == pytest.approx(0.501)
    mock_cell.robot.y.assert_stopped()


def test_skill_fails_on_a_silent_force_sensor(mock_cell: MockCell, mock_force: MockForceSensor) -> None:
    mock_force.script_silence(at=0.1)
    skill = setup_skill(JogUntilForce(), mock_cell, inputs={"threshold": 1.0})
    result = tick_until_done(skill, mock_cell)
    assert result.status == Status.FAILURE
    assert result.time == pytest.approx(0.151)  # the sensor's 50 ms age limit
    mock_cell.robot.y.assert_stopped()


def test_preempted_skill_stops_the_motion_it_started(mock_cell: MockCell, mock_robot: MockRobot) -> None:
    skill = setup_skill(JogUntilForce(), mock_cell, inputs={"threshold": 1.0})
    result = tick_for(skill, mock_cell, 0.05)
    assert result.status == Status.RUNNING
    mock_robot.y.assert_not_called("stop")
    skill.stop(Status.INVALID)
    mock_robot.y.assert_stopped()
    mock_cell.advance(0.1)
    assert mock_robot.y.state() is MotionState.IDLE
    y = mock_robot.y.position()
    mock_cell.advance(1.0)
    assert mock_robot.y.position() == y


def test_preempt_stops_a_running_skill_and_says_when(mock_cell: MockCell, mock_robot: MockRobot) -> None:
    skill = setup_skill(JogUntilForce(), mock_cell, inputs={"threshold": 1.0})
    t = preempt(skill, mock_cell, 0.05)
    assert t == pytest.approx(0.05) and skill.status == Status.INVALID
    mock_robot.y.assert_stopped(since=t)


def test_preempt_refuses_a_skill_that_already_ended(mock_cell: MockCell, mock_force: MockForceSensor) -> None:
    mock_force.script([5.0])  # over the threshold at once: the skill succeeds on its first tick
    skill = setup_skill(JogUntilForce(), mock_cell, inputs={"threshold": 1.0})
    with pytest.raises(AssertionError, match="before it was pre-empted"):
        preempt(skill, mock_cell, 0.05)


class _Flag(py_trees.behaviour.Behaviour):
    def __init__(self, raised: list[bool]) -> None:
        super().__init__("Emergency")
        self.raised = raised

    def update(self) -> Status:
        return Status.SUCCESS if self.raised else Status.FAILURE


def test_higher_priority_branch_preempts_the_skill_in_a_tree(mock_cell: MockCell) -> None:
    raised: list[bool] = []
    skill = setup_skill(JogUntilForce(), mock_cell, inputs={"threshold": 1.0})
    root = py_trees.composites.Selector("root", memory=False, children=[_Flag(raised), skill])
    assert tick_for(root, mock_cell, 0.1).status == Status.RUNNING
    raised.append(True)
    assert tick_until_done(root, mock_cell).status == Status.SUCCESS
    assert skill.status == Status.INVALID
    mock_cell.robot.y.assert_stopped(since=mock_cell.clock.now())


def test_tick_until_done_reports_running_when_it_gives_up(mock_cell: MockCell) -> None:
    skill = setup_skill(JogUntilForce(timeout=10.0), mock_cell, inputs={"threshold": 1.0})
    result = tick_until_done(skill, mock_cell, max_ticks=20, dt=0.01)
    assert (result.status, result.ticks, result.done) == (Status.RUNNING, 20, False)
    assert result.time == pytest.approx(0.19)


def test_setup_skill_rejects_an_unknown_input(mock_cell: MockCell) -> None:
    with pytest.raises(KeyError, match="no input port 'treshold' \\(it has: threshold\\)"):
        setup_skill(JogUntilForce(), mock_cell, inputs={"treshold": 1.0})


def test_setup_skill_honours_remappings(mock_cell: MockCell) -> None:
    py_trees.blackboard.Blackboard.set("/job/threshold", 0.5)
    mock_cell.forces[0].script(0.6)
    skill = setup_skill(JogUntilForce(), mock_cell, remappings={"threshold": "/job/threshold", "contact_y": "/job/y"})
    assert tick_until_done(skill, mock_cell).status == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get("/job/y") == pytest.approx(0.0)


# -- fixtures -------------------------------------------------------------------------------


def test_device_fixtures_are_the_cells_devices(
    mock_cell: MockCell, mock_robot: Any, mock_wrist: Any, mock_platform: Any, mock_gripper: Any,
    mock_force: Any, mock_forces: Any, mock_front_light: Any, mock_back_light: Any, mock_camera: Any,
    mock_stations: Any, mock_clock: Any,
) -> None:
    assert isinstance(mock_cell, Cell)
    assert mock_cell.clock is mock_clock and mock_clock.now() == 0.0
    devices = mock_cell.devices()
    assert devices["robot"] is mock_robot and devices["wrist"] is mock_wrist
    assert devices["platform"] is mock_platform and devices["gripper"] is mock_gripper
    assert devices["force1"] is mock_force and tuple(mock_cell.forces) == mock_forces
    assert devices["front_light"] is mock_front_light and devices["back_light"] is mock_back_light
    assert devices["camera"] is mock_camera and devices["stations"] is mock_stations


def test_plugin_imports_only_light_modules() -> None:
    code = (
        "import sys, pinsert.hal.mock.fixtures; "
        "print(sorted(m for m in ('numpy', 'py_trees', 'cv2') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_user_test_file_runs_with_the_plugin(tmp_path: Path) -> None:
    (tmp_path / "test_user.py").write_text(
        textwrap.dedent(
            """
            def test_gripper(mock_gripper, mock_cell):
                mock_gripper.close_fingers()
                mock_cell.advance(1.0)
                assert mock_gripper.state().name == "CLOSED"
                mock_gripper.assert_called("close_fingers")
            """
        )
    )
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path)],
        capture_output=True, text=True, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout


# -- the mock:// backend ----------------------------------------------------------------------


def test_mock_cell_config_opens_fakes_on_a_sim_clock() -> None:
    with open_cell(REPO / "configs" / "cells" / "mock.yaml") as cell:
        assert isinstance(cell.robot, MockRobot)
        assert cell.front_light.is_on()
        assert cell.camera.resolution == (320, 244)
        assert cell.stations.poses().feeder.x == 60.0
        cell.robot.y.move_to(10.0)
        cell.clock.advance(0.1)
        assert cell.robot.y.position() == pytest.approx(50.0 * 0.095)
    assert cell.robot.closed  # type: ignore[attr-defined]


def _config(tmp_path: Path, **devices: str) -> Path:
    text = (REPO / "configs" / "cells" / "mock.yaml").read_text()
    for role, url in devices.items():
        lines = [f"  {role}: {url}" if line.startswith(f"  {role}:") else line for line in text.splitlines()]
        text = "\n".join(lines) + "\n"
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def test_unknown_mock_option_is_a_located_config_error(tmp_path: Path) -> None:
    path = _config(tmp_path, camera="mock://camera?frame_rte=60")
    with pytest.raises(ConfigError) as err:
        open_cell(path)
    line = path.read_text().splitlines().index("  camera: mock://camera?frame_rte=60") + 1
    assert f"{path}:{line}:" in str(err.value)
    assert "unknown option 'frame_rte' of mock://camera (did you mean 'frame_rate'?)" in str(err.value)


def test_mock_device_kind_must_fit_the_role(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"the 'camera' role needs mock://camera, not mock://force"):
        open_cell(_config(tmp_path, camera="mock://force"))
    with pytest.raises(ConfigError, match=r"unknown mock device 'robto' \(did you mean 'robot'\?\)"):
        open_cell(_config(tmp_path, robot="mock://robto"))


def test_bad_mock_option_value_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"option 'sample_rate' must be float, got 'fast'"):
        open_cell(_config(tmp_path, force2="mock://force?sample_rate=fast"))
    with pytest.raises(ConfigError, match=r"frame_rate and resolution must be > 0"):
        open_cell(_config(tmp_path, camera="mock://camera?frame_rate=0"))
