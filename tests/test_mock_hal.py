"""The fakes of the mocked HAL behave like devices: timed motion, latencies, limits, faults, scripts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinsert.base.clock import SimClock
from pinsert.base.errors import DeviceFault, DeviceTimeout, HalError, SafetyStop
from pinsert.hal.interfaces import FixtureState, GripperState, MotionState, Vec3
from pinsert.hal.mock import (
    MockAxis,
    MockCamera,
    MockForceSensor,
    MockGripper,
    MockLight,
    MockPlatform,
    MockStations,
    make_mock_cell,
)


def axis(clock: SimClock, **kw: float) -> MockAxis:
    opts = {"max_speed": 20.0, "limits": (-10.0, 10.0), "command_latency": 0.005, "stop_latency": 0.010}
    opts.update(kw)
    return MockAxis("test.x", clock, **opts)  # type: ignore[arg-type]


# -- motion ---------------------------------------------------------------------------------


def test_move_takes_latency_plus_distance_over_speed() -> None:
    clock = SimClock()
    a = axis(clock)
    a.move_to(8.0)
    assert a.state() is MotionState.MOVING  # moving already while the command is in flight
    assert a.position() == 0.0
    clock.advance(0.005)
    assert a.position() == pytest.approx(0.0)
    clock.advance(0.2)
    assert a.position() == pytest.approx(4.0)
    assert a.velocity() == pytest.approx(20.0)
    assert a.state() is MotionState.MOVING
    clock.advance(0.2 - 1e-6)
    assert a.state() is MotionState.MOVING
    clock.advance(2e-6)
    assert a.state() is MotionState.IDLE
    assert a.position() == 8.0
    assert a.velocity() == 0.0


@settings(max_examples=40, deadline=None)
@given(
    target=st.floats(-10, 10),
    speed=st.floats(0.5, 20),
    latency=st.floats(0, 0.05),
)
def test_move_arrives_exactly_when_expected(target: float, speed: float, latency: float) -> None:
    clock = SimClock()
    a = axis(clock, command_latency=latency)
    clock.advance(0.123)
    a.move_to(target, speed)
    arrival = 0.123 + latency + abs(target) / speed
    clock.wait_until(arrival - 1e-4)
    if abs(target) / speed > 2e-4:
        assert a.state() is MotionState.MOVING
    clock.wait_until(arrival + 1e-6)
    assert a.state() is MotionState.IDLE
    assert a.position() == pytest.approx(target, abs=1e-9)


def test_faster_than_top_speed_is_clamped() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.0)
    a.move_to(10.0, speed=1000.0)
    clock.advance(0.25)
    assert a.position() == pytest.approx(5.0)


def test_stop_takes_effect_after_its_latency() -> None:
    clock = SimClock()
    a = axis(clock)
    a.jog(10.0)
    clock.advance(0.105)
    assert a.position() == pytest.approx(1.0)
    a.stop()
    assert a.state() is MotionState.STOPPING
    clock.advance(0.009)
    assert a.state() is MotionState.STOPPING
    assert a.position() == pytest.approx(1.09)  # still travelling during the stop latency
    clock.advance(0.002)
    assert a.state() is MotionState.IDLE
    assert a.position() == pytest.approx(1.10)
    clock.advance(1.0)
    assert a.position() == pytest.approx(1.10)


def test_position_at_replays_the_trajectory() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.0, stop_latency=0.0)
    a.jog(10.0)
    clock.advance(0.5)
    a.move_to(-2.0, speed=5.0)  # back from 5 mm at 5 mm/s: arrives at t = 1.9
    clock.advance(3.0)
    expected = {0.0: 0.0, 0.25: 2.5, 0.5: 5.0, 1.0: 2.5, 1.9: -2.0, 3.0: -2.0}
    assert {t: a.position_at(t) for t in expected} == pytest.approx(expected)


def test_stop_when_idle_is_harmless() -> None:
    clock = SimClock()
    a = axis(clock, stop_latency=0.005)
    a.stop()
    assert a.state() is MotionState.STOPPING  # until the stop takes effect, as the simulated axis
    clock.advance(0.006)
    assert a.state() is MotionState.IDLE
    assert a.position() == 0.0


def test_commands_take_effect_in_the_order_sent() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.005, stop_latency=0.0)
    a.jog(10.0)
    a.stop()  # sent after the jog: cannot overtake it
    clock.advance(0.1)
    assert a.state() is MotionState.IDLE
    assert a.position() == pytest.approx(0.0)


def test_target_outside_limits_is_refused_and_nothing_moves() -> None:
    clock = SimClock()
    a = axis(clock)
    with pytest.raises(SafetyStop, match=r"test.x: target 12 mm is outside the travel limits \[-10, 10\]"):
        a.move_to(12.0)
    clock.advance(1.0)
    assert a.position() == 0.0
    assert a.state() is MotionState.IDLE
    a.assert_called("move_to", 12.0)  # the refused request is recorded too


def test_jog_stops_at_the_soft_limit() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.0)
    a.jog(-20.0)
    clock.advance(0.4)
    assert a.position() == pytest.approx(-8.0)
    clock.advance(1.0)
    assert a.position() == -10.0
    assert a.state() is MotionState.IDLE
    a.jog(-5.0)  # further into the limit: no motion
    clock.advance(0.1)
    assert a.position() == -10.0


def test_bad_speed_is_a_device_error() -> None:
    a = axis(SimClock())
    with pytest.raises(DeviceFault, match=r"speed must be a number > 0"):
        a.move_to(1.0, speed=0.0)


def test_scripted_fault_halts_the_axis_until_reset() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.0)
    a.script_fault("stall detected", at=0.1)
    a.jog(10.0)
    clock.advance(0.05)
    assert a.state() is MotionState.MOVING
    clock.advance(0.1)
    assert a.state() is MotionState.FAULT
    assert a.position() == pytest.approx(1.0)
    with pytest.raises(DeviceFault, match=r"FAULT \(stall detected\)"):
        a.move_to(0.0)
    a.reset()
    assert a.state() is MotionState.IDLE
    a.move_to(0.0)
    clock.advance(1.0)
    assert a.position() == pytest.approx(0.0)


def test_stalled_axis_reports_moving_but_never_arrives() -> None:
    clock = SimClock()
    a = axis(clock, command_latency=0.0, stop_latency=0.0)
    a.script_stall(at=0.1)
    a.move_to(5.0)
    clock.advance(5.0)
    assert a.state() is MotionState.MOVING
    assert a.position() == pytest.approx(2.0)
    assert a.velocity() == 0.0
    a.stop()
    assert a.state() is MotionState.IDLE


def test_scripted_timeout_is_a_timeout_error_naming_the_device() -> None:
    clock = SimClock()
    a = axis(clock)
    a.script_timeout("move_to", times=1)
    with pytest.raises(TimeoutError, match=r"test.x"):
        a.move_to(1.0)
    a.move_to(1.0)  # only once
    a.script_error(DeviceFault("test.x", "encoder lost"), method="position", at=0.5)
    assert a.position() == 0.0
    clock.advance(0.5)
    with pytest.raises(DeviceFault, match=r"encoder lost"):
        a.position()
    a.clear_errors()
    assert a.position() > 0.0


def test_script_error_names_an_existing_method() -> None:
    with pytest.raises(ValueError, match=r"has no method 'mvoe_to'"):
        axis(SimClock()).script_error(DeviceTimeout("x", "t"), method="mvoe_to")


# -- robot and wrist --------------------------------------------------------------------------


def test_robot_gross_move_is_coordinated() -> None:
    cell = make_mock_cell()
    r = cell.robot
    r.move_to(Vec3(30.0, 10.0, -40.0), speed=100.0)  # 50.99 mm at 100 mm/s
    cell.advance(0.005 + 0.25)
    p = r.position()
    assert (p.x / 30.0, p.y / 10.0, p.z / -40.0) == pytest.approx((0.49, 0.49, 0.49), abs=0.01)
    assert r.state() is MotionState.MOVING
    cell.advance(0.3)
    assert r.position() == Vec3(30.0, 10.0, -40.0)
    assert r.state() is MotionState.IDLE


def test_robot_gross_move_supersedes_a_jog() -> None:
    cell = make_mock_cell()
    cell.robot.y.jog(-10.0)
    cell.advance(0.105)
    cell.robot.move_to(Vec3(5.0, 0.0, 0.0))
    cell.advance(1.0)
    assert cell.robot.position() == Vec3(5.0, 0.0, 0.0)
    assert cell.robot.state() is MotionState.IDLE


def test_robot_move_is_limited_by_its_slowest_axis() -> None:
    cell = make_mock_cell()
    cell.robot.move_to(Vec3(0.0, 100.0, 0.0))  # y tops out at 50 mm/s
    cell.advance(1.0)
    assert cell.robot.y.position() == pytest.approx(50.0 * 0.995)


def test_robot_refuses_a_target_outside_any_axis_limit_before_moving() -> None:
    cell = make_mock_cell()
    with pytest.raises(SafetyStop, match=r"robot.z"):
        cell.robot.move_to(Vec3(10.0, 10.0, 500.0))
    cell.advance(1.0)
    assert cell.robot.position() == Vec3(0.0, 0.0, 0.0)
    cell.robot.x.assert_not_called("move_to")


def test_robot_refuses_to_move_with_a_faulted_axis() -> None:
    cell = make_mock_cell()
    cell.robot.z.script_fault("overcurrent", at=0.2)
    cell.advance(0.3)
    with pytest.raises(DeviceFault, match=r"robot: axis robot.z is in FAULT \(overcurrent\)"):
        cell.robot.move_to(Vec3(1.0, 1.0, 1.0))
    assert cell.robot.state() is MotionState.FAULT
    cell.robot.reset()
    cell.robot.move_to(Vec3(1.0, 1.0, 1.0))
    cell.advance(1.0)
    assert cell.robot.position() == Vec3(1.0, 1.0, 1.0)


def test_robot_and_wrist_stop_stop_every_axis() -> None:
    cell = make_mock_cell()
    cell.robot.y.jog(-10.0)
    cell.wrist.x.jog(5.0)
    cell.advance(0.1)
    cell.robot.stop()
    cell.wrist.stop()
    cell.advance(0.01)
    cell.assert_all_stopped()
    cell.robot.assert_stopped()
    cell.wrist.x.assert_stopped()
    assert cell.robot.y.position() == pytest.approx(-1.0)


# -- recording ------------------------------------------------------------------------------


def test_calls_are_recorded_with_time_and_matched_by_parameter_name() -> None:
    clock = SimClock()
    a = axis(clock)
    a.move_to(3.0)
    clock.advance(0.5)
    a.move_to(target=-2.0, speed=5.0)
    assert [(c.method, c.t) for c in a.commands()] == [("move_to", 0.0), ("move_to", 0.5)]
    assert a.calls[0].params == {"target": 3.0, "speed": None}
    a.assert_called("move_to", -2.0, 5.0)
    a.assert_called("move_to", speed=pytest.approx(5.0))
    a.assert_called("move_to", times=2)
    assert [c.params["target"] for c in a.calls_since(0.25, "move_to")] == [-2.0]
    with pytest.raises(AssertionError) as err:
        a.assert_called("move_to", 7.0)
    assert "t=0.0000 test.x.move_to(3.0)" in str(err.value)
    with pytest.raises(AssertionError):
        a.assert_not_called("move_to", target=3.0)
    a.assert_not_called("jog")


def test_assert_stopped_fails_without_a_stop_or_with_motion_after_it() -> None:
    clock = SimClock()
    a = axis(clock)
    a.jog(1.0)
    with pytest.raises(AssertionError, match=r"expected test.x.stop"):
        a.assert_stopped()
    a.stop()
    a.assert_stopped()
    a.jog(2.0)
    with pytest.raises(AssertionError, match=r"asked to move again"):
        a.assert_stopped()


# -- force sensors --------------------------------------------------------------------------


def test_force_fixed_sequence_and_callable_scripts() -> None:
    clock = SimClock()
    f = MockForceSensor("force1", clock)
    with pytest.raises(DeviceTimeout, match="no force sample yet"):
        f.latest()  # the first sample is one period after the sensor opened
    f.script(1.5)
    clock.advance(0.01)
    assert f.latest() == f.latest()
    assert f.latest().force == 1.5
    assert f.latest().t == pytest.approx(0.01)
    f.script([0.1, 0.2, 0.3])  # one value per sample from the next sample on, last held
    assert f.latest().force == 0.1  # sample 10 (at t = 0.010) is the first of the sequence
    clock.advance(0.001)
    assert f.latest().force == 0.2
    clock.advance(0.005)
    assert f.latest().force == 0.3
    f.script(lambda t: 100.0 * t)
    clock.advance(0.004)
    assert f.latest().force == pytest.approx(2.0)


def test_force_history_holds_samples_at_the_sample_rate() -> None:
    clock = SimClock()
    f = MockForceSensor("force1", clock, sample_rate=1000.0)
    f.script(lambda t: t)
    clock.advance(0.5)
    h = f.history(0.01)
    assert h.shape == (10, 2)  # taken after t = 0.49
    assert np.allclose(np.diff(h[:, 0]), 0.001)
    assert np.allclose(h[:, 1], h[:, 0])
    assert h[-1, 0] == pytest.approx(0.5)
    assert f.history(10.0).shape[0] == 500  # no samples before t = 0.001
    clock.advance(5.0)
    assert f.history(10.0).shape[0] == 2000  # the buffer keeps 2 s


def test_force_tare_zeroes_the_mean_of_the_last_10_ms() -> None:
    clock = SimClock()
    f = MockForceSensor("force1", clock)
    f.tare()  # no samples yet: nothing to take as zero, as on the simulated cell
    f.script(lambda t: 0.7 + t)
    clock.advance(0.1)
    f.tare()
    assert f.latest().force == pytest.approx(0.0045)  # samples 0.091 .. 0.100: mean 0.7955
    clock.advance(0.1)
    assert f.latest().force == pytest.approx(0.1045)
    f.script_silence()
    clock.advance(0.2)
    f.tare()  # no samples in the last 10 ms: nothing happens
    with pytest.raises(DeviceTimeout):
        f.latest()


def test_silent_force_sensor_times_out() -> None:
    clock = SimClock()
    f = MockForceSensor("force2", clock, max_age=0.05)
    clock.advance(0.1)
    f.script_silence()
    clock.advance(0.04)
    assert f.latest().t == pytest.approx(0.1)  # stale but within the allowed age
    clock.advance(0.02)
    with pytest.raises(DeviceTimeout, match=r"force2: newest force sample is 60 ms old"):
        f.latest()
    f.resume()
    assert f.latest().t == pytest.approx(0.16)


def test_force_sequence_must_hold_numbers() -> None:
    with pytest.raises(ValueError, match=r"must hold numbers"):
        MockForceSensor("force1", SimClock()).script(["a"])  # type: ignore[list-item]


# -- camera ---------------------------------------------------------------------------------


def test_camera_frames_arrive_one_period_after_exposure() -> None:
    clock = SimClock()
    cam = MockCamera("camera", clock, frame_rate=10.0)
    with pytest.raises(DeviceTimeout, match=r"no frame available yet"):
        cam.latest()
    clock.advance(0.1)
    frame = cam.latest()
    assert (frame.number, frame.timestamp) == (0, 0.0)
    assert frame.image.shape == (244, 320)
    assert frame.image.dtype == np.uint8
    clock.advance(0.05)
    assert cam.latest() is frame  # no new frame until the next read-out
    clock.advance(0.05)
    assert cam.latest().number == 1


def test_camera_sequence_gives_one_image_per_frame_and_holds_the_last() -> None:
    clock = SimClock()
    cam = MockCamera("camera", clock, resolution=(8, 6), frame_rate=10.0)
    cam.script([cam.blank(10), cam.blank(20)])
    seen = []
    for _ in range(4):
        clock.advance(0.1)
        f = cam.latest()
        seen.append((f.number, int(f.image[0, 0])))
    assert seen == [(0, 10), (1, 20), (2, 20), (3, 20)]


def test_camera_callable_is_called_with_the_exposure_time() -> None:
    clock = SimClock()
    cam = MockCamera("camera", clock, resolution=(8, 6), frame_rate=10.0)
    cam.script(lambda t: cam.blank(round(t * 100)))
    clock.advance(0.35)
    f = cam.latest()
    assert (f.number, int(f.image[0, 0])) == (2, 20)
    with pytest.raises(ValueError):
        f.image[0, 0] = 1  # a frame is read-only: a skill cannot corrupt the next test's input


def test_camera_rejects_images_of_the_wrong_shape_or_type() -> None:
    cam = MockCamera("camera", SimClock(), resolution=(8, 6))
    with pytest.raises(ValueError, match=r"uint8 array of shape \(6, 8\).*got float64 array of shape \(6, 8\)"):
        cam.script(np.zeros((6, 8)))
    cam.script(lambda t: np.zeros((5, 5), np.uint8))
    cam.clock.advance(0.1)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"frame 2 \(t=0.0667\).*got uint8 array of shape \(5, 5\)"):
        cam.latest()


def test_camera_dropped_and_stopped_frames() -> None:
    clock = SimClock()
    cam = MockCamera("camera", clock, frame_rate=10.0, max_age=0.25)
    cam.script_drop([2])
    clock.advance(0.3)
    assert cam.latest().number == 1  # frame 2 never came
    cam.script_silence()
    clock.advance(0.3)
    assert cam.latest().number == 3
    clock.advance(0.2)
    with pytest.raises(DeviceTimeout, match=r"camera: newest frame \(3\)"):
        cam.latest()


def test_camera_exposure_is_clamped_and_validated() -> None:
    cam = MockCamera("camera", SimClock())
    cam.set_exposure(100.0)
    assert cam.exposure() == 10.0
    with pytest.raises(DeviceFault):
        cam.set_exposure(-1.0)


# -- platform, gripper, lights, stations ----------------------------------------------------


def test_platform_reports_the_beams_it_passed() -> None:
    clock = SimClock()
    p = MockPlatform("platform", clock, latency=0.0)
    p.script_beams(40.0, 120.0)
    p.arm_beams()
    p.axis.move_to(90.0)  # 90 deg/s: 1 s
    clock.advance(0.5)
    ev = p.beam_events()
    assert (ev.beam1, ev.beam2, ev.end_angle) == (40.0, None, pytest.approx(45.0))
    assert p.beams_blocked() == (False, False)
    clock.advance(0.5)
    p.axis.move_to(180.0)
    clock.wait_until(1.0 + 30.0 / 90.0)  # at 120 deg
    assert p.beams_blocked() == (False, True)
    clock.advance(1.0)
    ev = p.beam_events()
    assert (ev.start_angle, ev.beam1, ev.beam2, ev.end_angle) == (0.0, 40.0, 120.0, 180.0)
    p.arm_beams()
    assert p.beam_events().beam1 is None


def test_platform_zero_needs_rest() -> None:
    clock = SimClock()
    p = MockPlatform("platform", clock)
    p.axis.move_to(30.0)
    with pytest.raises(DeviceFault, match=r"at rest"):
        p.zero()
    clock.advance(1.0)
    p.zero()
    assert p.axis.position() == 0.0
    assert p.radius == 5.0


def test_gripper_takes_its_actuation_time() -> None:
    clock = SimClock()
    g = MockGripper("gripper", clock, actuation_time=0.2)
    assert g.state() is GripperState.OPEN
    g.close_fingers()
    clock.advance(0.1)
    assert g.state() is GripperState.MOVING
    clock.advance(0.1)
    assert g.state() is GripperState.CLOSED
    g.script_stuck()
    g.open()
    clock.advance(5.0)
    assert g.state() is GripperState.MOVING


def test_light_level_outside_range_is_refused() -> None:
    light = MockLight("back_light", SimClock())
    light.set(True, 0.4)
    assert (light.is_on(), light.level()) == (True, 0.4)
    with pytest.raises(DeviceFault, match=r"back_light: level must be within 0..1"):
        light.set(True, 1.5)
    assert light.level() == 0.4


def test_stations_load_and_feed_take_time_and_can_fail() -> None:
    clock = SimClock()
    s = MockStations("stations", clock, load_time=0.5, feed_time=0.2)
    assert s.fixture_state() is FixtureState.EMPTY
    s.load_connector("circular13")
    clock.advance(0.4)
    assert s.fixture_state() is FixtureState.LOADING
    clock.advance(0.1)
    assert s.fixture_state() is FixtureState.LOADED
    s.present_pin("silver")
    assert not s.pin_ready()
    clock.advance(0.2)
    assert s.pin_ready()
    s.take_pin()
    assert not s.pin_ready()
    s.script_connector_missing()
    s.script_feeder_empty()
    s.load_connector("circular13")
    s.present_pin("silver")
    clock.advance(1.0)
    assert s.fixture_state() is FixtureState.EMPTY
    assert not s.pin_ready()


# -- the cell -------------------------------------------------------------------------------


def test_cell_close_stops_motion_closes_every_fake_and_is_safe_twice() -> None:
    cell = make_mock_cell()
    cell.robot.y.jog(-5.0)
    cell.advance(0.1)
    cell.close()
    cell.close()
    cell.robot.y.assert_stopped()
    assert all(d.closed for d in cell.fakes())
    with pytest.raises(DeviceFault, match=r"robot.y: move_to\(\) called after close\(\)"):
        cell.robot.y.move_to(0.0)


def test_cell_collects_the_commands_of_every_fake_in_time_order() -> None:
    cell = make_mock_cell()
    cell.back_light.set(True)
    cell.advance(0.1)
    cell.wrist.z.move_to(-2.0)
    cell.camera.set_exposure(0.5)
    assert [f"{c.device}.{c.method}" for c in cell.all_calls()] == [
        "back_light.set",
        "wrist.z.move_to",
        "camera.set_exposure",
    ]
    with pytest.raises(AssertionError, match=r"wrist.z.move_to"):
        cell.assert_no_motion()
    cell.assert_no_motion(since=0.2)


def test_every_fake_fails_through_the_hal_error_hierarchy() -> None:
    cell = make_mock_cell()
    for dev in cell.fakes():
        dev.script_timeout()
    for call in (
        lambda: cell.robot.y.jog(1.0),
        cell.camera.latest,
        cell.forces[1].latest,
        cell.gripper.close_fingers,
        lambda: cell.front_light.set(True),
        cell.stations.poses,
        cell.platform.arm_beams,
    ):
        with pytest.raises(HalError) as err:
            call()
        assert isinstance(err.value, TimeoutError)
