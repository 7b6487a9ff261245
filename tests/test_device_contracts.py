"""One contract per device interface, held by the mocked and the simulated backend alike.

A skill tested against the mocked HAL must meet the same devices on the simulated cell: a
force sensor with no sample before its first sample period, frames available one period
after their exposure, stops that take their latency even from rest, and so on. Each test
here runs once per backend (``mock``: :func:`pinsert.hal.mock.make_mock_cell`; ``sim``:
``configs/cells/sim.yaml``), and :class:`Backend` hides only how a fault is brought about
(the mock scripts it, the simulator injects it).

What the contracts leave to each backend: numbers of the cell config (limits, top speeds,
station poses, the light's initial state), the sensors' age limits (the interface says
"older than the device allows"), the camera's exposure range, and the kinematics between
the command and the arrival (the fakes have no acceleration ramps).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from sim_util import grasp_pin, open_sim, run_until

from pinsert.base.errors import ConfigError, DeviceFault, DeviceTimeout, HalError, SafetyStop
from pinsert.hal.interfaces import Axis, Cell, FixtureState, GripperState, MotionState, StationPoses, Vec3
from pinsert.hal.mock import make_mock_cell
from pinsert.hal.sim.oracle import oracle_for


@dataclass
class Backend:
    """A cell of one backend and how to bring about what the contracts need."""

    name: str
    cell: Cell
    silence_force: Callable[[int], None]
    silence_camera: Callable[[], None]
    stall: Callable[[str], None]
    hold_pin: Callable[[], None]

    def advance(self, seconds: float) -> None:
        self.cell.clock.advance(seconds)  # type: ignore[attr-defined]


def _mock() -> Backend:
    cell = make_mock_cell()

    def stall(axis: str) -> None:
        cell.axes()[axis].script_fault("stalled")

    return Backend(
        "mock",
        cell,
        silence_force=lambda i: cell.forces[i].script_silence(),
        silence_camera=cell.camera.script_silence,
        stall=stall,
        hold_pin=lambda: cell.platform.script_beams(62.0, 118.0),
    )


def _sim() -> Backend:
    cell = open_sim(seed=1)
    oracle = oracle_for(cell)

    def silence_force(i: int) -> None:
        oracle.inject({"kind": "force_silent", "sensor": i + 1, "start": cell.clock.now()})

    def silence_camera() -> None:
        oracle.inject({"kind": "dropped_frames", "start": cell.clock.now()})

    def stall(axis: str) -> None:
        oracle.inject({"kind": "axis_stall", "axis": "platform" if axis == "platform.axis" else axis,
                       "start": cell.clock.now()})
        cell.clock.advance(0.001)  # type: ignore[attr-defined]

    return Backend("sim", cell, silence_force, silence_camera, stall, hold_pin=lambda: grasp_pin(cell))


@pytest.fixture(params=["mock", "sim"])
def backend(request: pytest.FixtureRequest) -> Iterator[Backend]:
    b = _mock() if request.param == "mock" else _sim()
    try:
        yield b
    finally:
        b.cell.close()


def _until(b: Backend, cond: Callable[[], bool], timeout: float = 5.0, dt: float = 0.001) -> float:
    return run_until(b.cell, cond, timeout=timeout, dt=dt)


# -- force sensors ---------------------------------------------------------------------------


def test_force_sensor_has_no_sample_before_its_first_sample_period(backend: Backend) -> None:
    for f in backend.cell.forces:
        with pytest.raises(DeviceTimeout):
            f.latest()
        assert f.history(0.01).shape == (0, 2)
        f.tare()  # nothing to take as zero yet: no error
    backend.advance(0.5 / backend.cell.forces[0].sample_rate)
    with pytest.raises(DeviceTimeout):
        backend.cell.forces[0].latest()


def test_force_sensor_samples_at_its_rate_once_time_advances(backend: Backend) -> None:
    f = backend.cell.forces[0]
    period = 1.0 / f.sample_rate
    t0 = backend.cell.clock.now()
    backend.advance(period)
    assert f.latest().t == pytest.approx(t0 + period)
    backend.advance(5 * period)
    now = backend.cell.clock.now()
    sample = f.latest()
    assert sample.t == pytest.approx(now) and math.isfinite(sample.force)
    h = f.history(5 * period)
    assert h.shape == (5, 2)  # the samples taken after now - 5 periods
    assert np.all(h[:, 0] > now - 5 * period - 1e-9) and h[-1, 0] == pytest.approx(sample.t)
    assert np.allclose(np.diff(h[:, 0]), period)
    assert f.history(0.0).shape == (0, 2)
    assert f.history(10.0).shape == (6, 2)  # nothing before the first sample


def test_force_sensor_goes_stale_when_its_samples_stop(backend: Backend) -> None:
    f = backend.cell.forces[0]
    backend.advance(0.1)
    backend.silence_force(0)
    last = f.latest().t
    backend.advance(0.002)
    assert f.latest().t == pytest.approx(last)  # the newest sample, a little old: still fresh
    backend.advance(0.2)
    with pytest.raises(DeviceTimeout, match="force1"):
        f.latest()
    assert f.history(0.01).shape == (0, 2)
    f.tare()  # no samples in the last 10 ms: nothing happens, no error
    assert backend.cell.forces[1].latest().t == pytest.approx(backend.cell.clock.now())


def test_force_tare_takes_the_current_reading_as_zero(backend: Backend) -> None:
    f = backend.cell.forces[0]
    backend.advance(0.05)
    f.tare()
    backend.advance(0.005)
    assert abs(f.latest().force) < 0.05
    assert abs(float(np.mean(f.history(0.02)[:, 1]))) < 0.05


# -- camera ----------------------------------------------------------------------------------


def test_camera_has_no_frame_before_the_first_is_read_out(backend: Backend) -> None:
    cam = backend.cell.camera
    period = 1.0 / cam.frame_rate
    with pytest.raises(DeviceTimeout):
        cam.latest()
    backend.advance(period - 1e-4)
    with pytest.raises(DeviceTimeout):
        cam.latest()
    backend.advance(2e-4)
    frame = cam.latest()
    assert frame.number == 0 and frame.timestamp == pytest.approx(0.0)
    w, h = cam.resolution
    assert frame.image.shape == (h, w) and frame.image.dtype == np.uint8


def test_camera_frames_are_exposed_at_n_over_fps_and_available_a_period_later(backend: Backend) -> None:
    cam = backend.cell.camera
    fps = cam.frame_rate
    backend.advance(1.0 + 0.3 / fps)
    frame = cam.latest()
    n = math.floor((1.0 + 0.3 / fps) * fps) - 1  # exposed at n / fps, read out at (n + 1) / fps
    assert frame.number == n
    assert frame.timestamp == pytest.approx(n / fps)
    assert cam.latest().number == n  # latest() does not block or move on by itself
    backend.advance(1.0 / fps)
    assert cam.latest().number == n + 1


def test_camera_goes_stale_when_frames_stop(backend: Backend) -> None:
    cam = backend.cell.camera
    backend.advance(0.2)
    backend.silence_camera()
    assert cam.latest().timestamp <= backend.cell.clock.now()
    backend.advance(0.5)
    with pytest.raises(DeviceTimeout, match="camera"):
        cam.latest()


def test_camera_exposure_is_kept_and_clamped(backend: Backend) -> None:
    cam = backend.cell.camera
    cam.set_exposure(1.5)
    assert cam.exposure() == pytest.approx(1.5)
    cam.set_exposure(1e6)
    assert 1.5 < cam.exposure() < 1e6
    cam.set_gain(1.2)


# -- axes ------------------------------------------------------------------------------------


def _axis(b: Backend) -> Axis:
    return b.cell.wrist.x


def test_axis_moves_to_its_target_and_comes_to_rest(backend: Backend) -> None:
    ax = _axis(backend)
    start = ax.position()
    ax.move_to(start + 2.0, 10.0)
    assert ax.state() is MotionState.MOVING  # from the call on, latency included
    assert ax.position() == pytest.approx(start)
    assert backend.cell.wrist.state() is MotionState.MOVING
    _until(backend, lambda: ax.state() is MotionState.IDLE, timeout=2.0)
    assert ax.position() == pytest.approx(start + 2.0, abs=1e-6)
    assert ax.velocity() == 0.0
    assert backend.cell.wrist.state() is MotionState.IDLE


def test_axis_stop_takes_its_latency_and_holds_the_position(backend: Backend) -> None:
    ax = _axis(backend)
    ax.jog(5.0)
    backend.advance(0.1)
    assert ax.state() is MotionState.MOVING and ax.velocity() == pytest.approx(5.0)
    ax.stop()
    assert ax.state() is MotionState.STOPPING
    _until(backend, lambda: ax.state() is MotionState.IDLE, timeout=1.0)
    here = ax.position()
    backend.advance(0.2)
    assert ax.position() == pytest.approx(here)


def test_axis_stop_from_rest_is_harmless_and_takes_its_latency(backend: Backend) -> None:
    ax = _axis(backend)
    here = ax.position()
    ax.stop()
    assert ax.state() is MotionState.STOPPING
    _until(backend, lambda: ax.state() is MotionState.IDLE, timeout=0.5)
    assert ax.position() == pytest.approx(here)
    backend.cell.robot.stop()
    assert backend.cell.robot.state() is MotionState.STOPPING
    _until(backend, lambda: backend.cell.robot.state() is MotionState.IDLE, timeout=0.5)


def test_axis_refuses_targets_outside_its_limits_and_bad_speeds(backend: Backend) -> None:
    ax = _axis(backend)
    hi = ax.limits[1]
    here = ax.position()
    with pytest.raises(SafetyStop, match=r"wrist\.x"):
        ax.move_to(hi + 1.0)
    assert ax.state() is MotionState.IDLE
    for bad in (0.0, -1.0):
        with pytest.raises(HalError, match=r"wrist\.x"):
            ax.move_to(here + 1.0, bad)
    backend.advance(0.1)
    assert ax.position() == pytest.approx(here)


def test_axis_jog_stops_at_the_soft_limit(backend: Backend) -> None:
    ax = _axis(backend)
    ax.jog(ax.max_speed)
    _until(backend, lambda: ax.state() is MotionState.IDLE, timeout=10.0, dt=0.01)
    assert ax.position() == pytest.approx(ax.limits[1], abs=1e-6)


def test_axis_fault_refuses_motion_until_reset(backend: Backend) -> None:
    ax = _axis(backend)
    backend.stall("wrist.x")
    assert ax.state() is MotionState.FAULT
    assert backend.cell.wrist.state() is MotionState.FAULT
    with pytest.raises(DeviceFault, match=r"wrist\.x"):
        ax.move_to(ax.position() + 1.0)
    ax.stop()  # stopping a faulted axis is always allowed
    ax.reset()
    assert ax.state() is MotionState.IDLE
    ax.move_to(ax.position() + 1.0)
    _until(backend, lambda: ax.state() is MotionState.IDLE, timeout=2.0)


def test_robot_moves_its_three_axes_together(backend: Backend) -> None:
    robot = backend.cell.robot
    start = robot.position()
    target = Vec3(start.x + 10.0, start.y - 5.0, start.z + 4.0)
    robot.move_to(target)
    assert robot.state() is MotionState.MOVING
    _until(backend, lambda: robot.state() is MotionState.IDLE, timeout=5.0)
    end = robot.position()
    assert (end.x, end.y, end.z) == pytest.approx((target.x, target.y, target.z), abs=1e-6)
    with pytest.raises(SafetyStop):
        robot.move_to(Vec3(1e5, start.y, start.z))
    assert robot.state() is MotionState.IDLE


# -- gripper, lights -------------------------------------------------------------------------


def test_gripper_takes_time_to_close_and_open(backend: Backend) -> None:
    g = backend.cell.gripper
    assert g.state() is GripperState.OPEN
    g.close_fingers()
    assert g.state() is GripperState.MOVING
    _until(backend, lambda: g.state() is GripperState.CLOSED, timeout=1.0)
    g.close_fingers()
    assert g.state() is GripperState.CLOSED  # already closed: nothing to do
    g.open()
    assert g.state() is GripperState.MOVING
    _until(backend, lambda: g.state() is GripperState.OPEN, timeout=1.0)


@pytest.mark.parametrize("which", ["front_light", "back_light"])
def test_light_keeps_its_state_and_level(backend: Backend, which: str) -> None:
    light = getattr(backend.cell, which)
    light.set(True, 0.3)
    assert light.is_on() and light.level() == pytest.approx(0.3)
    light.set(False)
    assert not light.is_on() and light.level() == pytest.approx(0.3)
    light.set(True)
    assert light.is_on() and light.level() == pytest.approx(0.3)
    for bad in (1.5, -0.1):
        with pytest.raises(HalError, match=which):
            light.set(True, bad)
    assert light.level() == pytest.approx(0.3)


# -- platform and beams ----------------------------------------------------------------------


def test_platform_records_no_beam_without_a_pin_and_zeroes_only_at_rest(backend: Backend) -> None:
    pl = backend.cell.platform
    assert pl.radius > 0
    pl.arm_beams()
    ev = pl.beam_events()
    assert ev.beam1 is None and ev.beam2 is None
    assert pl.beams_blocked() == (False, False)
    pl.axis.move_to(pl.axis.position() + 30.0)
    with pytest.raises(DeviceFault, match="platform"):
        pl.zero()
    _until(backend, lambda: pl.axis.state() is MotionState.IDLE, timeout=2.0)
    ev = pl.beam_events()
    assert ev.beam1 is None and ev.beam2 is None
    assert ev.end_angle == pytest.approx(pl.axis.position())
    pl.zero()
    assert pl.axis.position() == pytest.approx(0.0)


def test_platform_records_where_a_held_pin_cuts_each_beam(backend: Backend) -> None:
    backend.hold_pin()
    pl = backend.cell.platform
    start = pl.axis.position()
    pl.arm_beams()
    pl.axis.move_to(start + 180.0)
    _until(backend, lambda: pl.axis.state() is MotionState.IDLE, timeout=5.0)
    ev = pl.beam_events()
    assert ev.start_angle == pytest.approx(start)
    assert ev.end_angle == pytest.approx(start + 180.0)
    assert ev.beam1 is not None and ev.beam2 is not None
    assert start < ev.beam1 < start + 180.0 and start < ev.beam2 < start + 180.0
    pl.arm_beams()
    assert pl.beam_events().beam1 is None  # armed anew


# -- stations --------------------------------------------------------------------------------


def test_stations_seat_a_connector_and_present_a_pin(backend: Backend) -> None:
    st = backend.cell.stations
    assert isinstance(st.poses(), StationPoses)
    assert st.fixture_state() is FixtureState.EMPTY and not st.pin_ready()
    st.load_connector("circular13")
    assert st.fixture_state() is FixtureState.LOADING
    _until(backend, lambda: st.fixture_state() is FixtureState.LOADED, timeout=5.0, dt=0.01)
    st.present_pin("silver_064")
    assert not st.pin_ready()
    _until(backend, st.pin_ready, timeout=5.0, dt=0.01)


def test_stations_refuse_an_unknown_connector(backend: Backend) -> None:
    with pytest.raises(ConfigError, match="unknown connector type 'nope'"):
        backend.cell.stations.load_connector("nope")
    assert backend.cell.stations.fixture_state() is FixtureState.EMPTY


# -- every device ----------------------------------------------------------------------------


def test_a_closed_device_refuses_work_but_stops_and_closes_safely(backend: Backend) -> None:
    cell = backend.cell
    cell.close()
    devices: list[Any] = [cell.forces[0], cell.camera, cell.gripper, cell.front_light]
    calls: list[Callable[[], Any]] = [
        devices[0].latest, devices[1].latest, devices[2].state, devices[3].is_on, cell.wrist.x.position
    ]
    for call in calls:
        with pytest.raises(DeviceFault):
            call()
    cell.robot.stop()
    cell.wrist.x.stop()
    cell.stop_all()
    cell.close()
