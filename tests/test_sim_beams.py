"""Through-beam interruption angles from the true pin pose, against DEVELOPERS.md's geometry."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_util import grasp_pin, idle, open_sim, run_until, set_grasp

from pinsert.hal.sim.oracle import oracle_for
from pinsert.hal.sim.physics import crossings_between

R = 8.0


def expected(theta: float, c: float) -> tuple[float, float]:
    a = math.degrees(math.acos(c / R))
    return 360.0 - a - theta - 180.0, 180.0 + a - theta - 180.0


@pytest.fixture(scope="module")
def gripped():
    cell = open_sim(seed=11)
    grasp_pin(cell)
    yield cell, oracle_for(cell)
    cell.close()


def _turn(cell, target):
    cell.platform.axis.move_to(target)
    run_until(cell, idle(cell.platform.axis), timeout=5.0)


@settings(max_examples=25, deadline=None)
@given(theta=st.floats(-30, 30), c=st.floats(-3, 3))
def test_interruption_angles_are_exact(gripped, theta, c):
    cell, o = gripped
    _turn(cell, 0.0)
    set_grasp(o, theta, c)
    cell.platform.arm_beams()
    _turn(cell, 180.0)
    ev = cell.platform.beam_events()
    e1, e2 = expected(theta, c)
    assert ev.start_angle == 0.0 and ev.end_angle == 180.0
    assert ev.beam1 == pytest.approx(e1, abs=1e-9)
    assert ev.beam2 == pytest.approx(e2, abs=1e-9)
    # DEVELOPERS.md's inverse recovers the pose
    assert 90.0 - (ev.beam1 + ev.beam2) / 2 == pytest.approx(theta, abs=1e-9)
    assert -R * math.sin(math.radians((ev.beam2 - ev.beam1) / 2)) == pytest.approx(c, abs=1e-9)


def test_known_pose_centred_straight_pin(gripped):
    cell, o = gripped
    _turn(cell, 0.0)
    set_grasp(o, 0.0, 0.0)
    cell.platform.arm_beams()
    _turn(cell, 180.0)
    ev = cell.platform.beam_events()
    assert (ev.beam1, ev.beam2) == (pytest.approx(90.0), pytest.approx(90.0))


def test_beams_blocked_follows_the_current_pose(gripped):
    cell, o = gripped
    _turn(cell, 0.0)
    set_grasp(o, 10.0, 1.5)
    e1, e2 = expected(10.0, 1.5)
    _turn(cell, e1)
    assert cell.platform.beams_blocked() == (True, False)
    _turn(cell, e2)
    assert cell.platform.beams_blocked() == (False, True)
    _turn(cell, 170.0)
    assert cell.platform.beams_blocked() == (False, False)


def test_rearming_forgets_and_a_turn_back_records_nothing_new(gripped):
    cell, o = gripped
    _turn(cell, 180.0)
    set_grasp(o, -20.0, -2.0)
    cell.platform.arm_beams()
    _turn(cell, 175.0)
    ev = cell.platform.beam_events()
    assert ev.beam1 is None and ev.beam2 is None
    assert ev.start_angle == 180.0


def test_no_pin_no_interruptions():
    with open_sim(seed=1) as cell:
        cell.platform.arm_beams()
        _turn(cell, 180.0)
        ev = cell.platform.beam_events()
        assert ev.beam1 is None and ev.beam2 is None


def test_crossings_between_both_directions():
    hits = crossings_between(150.0, 390.0, 0.0, R, 1)
    assert hits == pytest.approx([270.0])
    back = crossings_between(390.0, 150.0, 0.0, R, 1)
    assert back == pytest.approx([270.0])
    assert crossings_between(150.0, 200.0, 0.0, R, 1) == []
