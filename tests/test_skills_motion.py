"""Procedure skills that need no images, against the mocked HAL: success, failure, pre-emption."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from pinsert.hal.interfaces import FixtureState, GripperState
from pinsert.hal.mock import preempt, setup_skill, tick_until_done
from pinsert.perception.geometry import beams_from_grasp
from pinsert.skills.connector import PlaceConnector
from pinsert.skills.insert import InsertToDetent
from pinsert.skills.pin import AcquirePin, MeasureOrientation, ReleasePin, ReturnPin
from pinsert.skills.recovery import Retract, SkipHole
from pinsert.skills.reference import MoveAboveReference
from pinsert.skills.types import GraspInfo, ImageGains, Reference

REFERENCE = Reference(
    image=(160.0, 60.0),
    axis_x=0.0,
    axis_z=11.2,
    contact_y=32.0,
    strip_offset_px=30.0,
    gains=ImageGains(down_px_per_mm=9.6, forward_px_per_mm=5.5, right_px_per_mm=11.1),
    taught_at=0.0,
)


# ---------------------------------------------------------------- place connector
def test_place_connector_waits_until_seated(mock_cell):
    skill = setup_skill(PlaceConnector(), mock_cell, inputs={"connector": "circular13"})
    result = tick_until_done(skill, mock_cell, max_ticks=5000)
    assert result.status == Status.SUCCESS
    assert mock_cell.stations.fixture_state() is FixtureState.LOADED
    assert result.time >= 0.4  # the fixture takes its time; the skill did not declare success early


def test_place_connector_fails_when_no_connector_arrives(mock_cell):
    mock_cell.stations.script_connector_missing()
    skill = setup_skill(PlaceConnector(timeout_s=1.0), mock_cell, inputs={"connector": "circular13"})
    result = tick_until_done(skill, mock_cell, max_ticks=5000)
    assert result.status == Status.FAILURE
    assert "empty" in skill.feedback_message


# ---------------------------------------------------------------- acquire / return
def test_acquire_pin_goes_to_the_feeder_closes_and_lifts(mock_cell):
    skill = setup_skill(AcquirePin(which="production"), mock_cell, inputs={"pin_type": "silver_064"})
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS, skill.feedback_message
    poses = mock_cell.stations.poses()
    assert mock_cell.gripper.state() is GripperState.CLOSED
    pos = mock_cell.robot.position()
    assert pos.x == pytest.approx(poses.feeder.x) and pos.z == pytest.approx(poses.feeder.z)
    assert pos.y == pytest.approx(max(poses.safe_height, poses.feeder.y))
    mock_cell.gripper.assert_called("close_fingers")
    # it went down to the feeder's height before closing
    ys = [c.args[0].y for c in mock_cell.robot.calls if c.method == "move_to"]
    ys += [c.args[0] for c in mock_cell.robot.y.calls if c.method == "move_to"]  # its last zone, slowly
    assert pytest.approx(poses.feeder.y) in ys


def test_acquire_pin_fails_when_the_fingers_stick(mock_cell):
    mock_cell.gripper.script_stuck()
    skill = setup_skill(AcquirePin(which="led"), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=30000)
    assert result.status == Status.FAILURE


def test_acquire_pin_preempted_stops_the_robot(mock_cell):
    skill = setup_skill(AcquirePin(which="led"), mock_cell)
    skill.tick_once()
    t = preempt(skill, mock_cell, 0.3)
    mock_cell.robot.y.assert_stopped(since=t)  # the axis that was moving
    mock_cell.advance(0.2)
    y = mock_cell.robot.y.position()
    mock_cell.advance(0.5)
    assert mock_cell.robot.y.position() == y  # and nothing moves any more


def test_return_pin_opens_at_the_rest(mock_cell):
    skill = setup_skill(ReturnPin(which="led"), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=30000)
    assert result.status == Status.SUCCESS
    assert mock_cell.gripper.state() is GripperState.OPEN


# ---------------------------------------------------------------- orientation from the beams
@pytest.mark.parametrize(("theta", "offset"), [(0.0, 0.0), (12.5, -1.7), (-28.0, 2.9)])
def test_measure_orientation_recovers_the_grasp_and_turns_vertical(mock_cell, theta, offset):
    radius = mock_cell.platform.radius
    phi1, phi2 = beams_from_grasp(theta, offset, radius)
    mock_cell.platform.script_beams(phi1, phi2)
    skill = setup_skill(MeasureOrientation(), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS, skill.feedback_message
    grasp = skill.get_last_output("grasp")
    assert grasp.theta_deg == pytest.approx(theta, abs=1e-9)
    assert grasp.offset_mm == pytest.approx(offset, abs=1e-9)
    assert mock_cell.platform.axis.position() == pytest.approx(90.0 - theta)


def test_measure_orientation_fails_without_a_pin(mock_cell):
    mock_cell.platform.script_beams(None, None)
    skill = setup_skill(MeasureOrientation(), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.FAILURE
    assert "never interrupted" in skill.feedback_message


# ---------------------------------------------------------------- above the reference
def test_move_above_reference_puts_the_pin_axis_over_the_reference(mock_cell):
    grasp = GraspInfo(theta_deg=3.0, offset_mm=1.25, vertical_deg=87.0, pin="production")
    skill = setup_skill(MoveAboveReference(), mock_cell,
                        inputs={"reference": REFERENCE, "grasp": grasp, "pin_length_max": 40.0})
    result = tick_until_done(skill, mock_cell, max_ticks=30000)
    assert result.status == Status.SUCCESS
    pos = mock_cell.robot.position()
    # the pin's line is at the platform centre's z plus its offset
    assert pos.z + grasp.offset_mm == pytest.approx(REFERENCE.axis_z)
    assert pos.x == pytest.approx(REFERENCE.axis_x)
    strip_h = 30.0 / 9.6
    assert pos.y - 40.0 >= REFERENCE.contact_y - 20.0 + strip_h  # the longest pin's tip is above strip 1


# ---------------------------------------------------------------- insertion
def _detent(face_t: float, speed: float):
    """Force vs time of a pin entering at face_t and meeting a 4 N detent 8 mm deeper."""

    def force(t: float) -> float:
        depth = (t - face_t) * speed
        if depth <= 0:
            return 0.0
        if depth < 7.5:
            return 0.1 * depth
        if depth < 8.0:
            return 0.75 + (4.0 - 0.75) * (depth - 7.5) / 0.5
        if depth < 8.15:
            return 4.0 - 2.4 * (depth - 8.0) / 0.15
        return 1.6

    return force


def _insert_skill(mock_cell, **params):
    mock_cell.robot.y.move_to(40.0)
    mock_cell.advance(1.0)
    return setup_skill(InsertToDetent(**params), mock_cell, inputs={"reference": REFERENCE})


def test_insert_to_detent_stops_after_the_drop(mock_cell):
    skill = _insert_skill(mock_cell, approach_speed=15.0, insert_speed=4.0)
    # the tip is 30/9.6 = 3.125 mm above the face: approach to 0.8 mm above at 15 mm/s, then 4 mm/s
    face_t = 1.0 + (3.125 - 0.8) / 15.0 + 0.8 / 4.0 + 0.02
    profile = _detent(face_t, 4.0)
    for f in mock_cell.forces:
        f.script(lambda t: 0.5 * profile(t))
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS, skill.feedback_message
    assert skill.get_last_output("peak_force") == pytest.approx(4.0, abs=0.3)
    mock_cell.robot.y.assert_called("stop")


def test_insert_to_detent_stops_below_the_force_limit_on_a_miss(mock_cell):
    skill = _insert_skill(mock_cell, stop_force_n=7.0)
    face_t = 1.2
    for f in mock_cell.forces:
        f.script(lambda t: 0.0 if t < face_t else 0.5 * 20.0 * 4.0 * (t - face_t))  # 20 N/mm at 4 mm/s
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.FAILURE
    assert "without a detent" in skill.feedback_message
    peak = skill.get_last_output("peak_force")
    assert 7.0 <= peak < 7.5
    mock_cell.robot.y.assert_stopped()


def test_insert_to_detent_refuses_a_stop_force_at_the_limit(mock_cell):
    skill = _insert_skill(mock_cell, stop_force_n=10.0)
    result = tick_until_done(skill, mock_cell, max_ticks=10)
    assert result.status == Status.FAILURE
    assert "below the cell's force limit" in skill.feedback_message


def test_insert_to_detent_fails_on_stale_force_data_and_stops(mock_cell):
    skill = _insert_skill(mock_cell)
    mock_cell.forces[0].script_silence(at=1.1)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.FAILURE
    mock_cell.robot.y.assert_stopped()


def test_insert_preempted_stops_the_descent(mock_cell):
    t = preempt(_insert_skill(mock_cell), mock_cell, 0.1)
    mock_cell.robot.y.assert_stopped(since=t)


# ---------------------------------------------------------------- release, retract, skip
def test_release_opens_then_lifts(mock_cell):
    mock_cell.gripper.close_fingers()
    mock_cell.advance(0.5)
    skill = setup_skill(ReleasePin(), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS
    assert mock_cell.gripper.state() is GripperState.OPEN
    assert mock_cell.robot.y.position() == pytest.approx(mock_cell.stations.poses().safe_height)


def test_retract_stops_the_wrist_and_lifts(mock_cell):
    mock_cell.wrist.x.jog(5.0)
    mock_cell.advance(0.2)
    skill = setup_skill(Retract(), mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS
    mock_cell.wrist.x.assert_called("stop")
    assert mock_cell.robot.y.position() == pytest.approx(mock_cell.stations.poses().safe_height)


def test_skip_hole_records_the_last_failure(mock_cell):
    from pinsert.app.journal import Journal

    journal = Journal(mock_cell.clock)
    journal.begin_wire(7)
    journal.note_failure("insert_to_detent", "no detent within 12 mm")
    skill = SkipHole()
    skill.setup(cell=mock_cell, journal=journal)
    skill.setup_ports()
    skill.tick_once()
    assert skill.status == Status.SUCCESS
    entry = journal.wires[-1]
    assert entry.inserted is False and "no detent" in (entry.reason or "")
    assert entry.finished_at is not None  # the record is closed

