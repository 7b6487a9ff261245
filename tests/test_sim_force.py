"""Contact force: a centred pin's detent and hard stop, a missed pin and the LED pin on the face."""

from __future__ import annotations

import numpy as np
import pytest
from sim_util import grasp_led, grasp_pin, hover_over, load, open_sim, run_until

from pinsert.hal.interfaces import GripperState, Vec3
from pinsert.hal.sim.oracle import oracle_for
from pinsert.hal.sim.physics import InsertionProfile, capture_threshold


def _descend(cell, oracle, speed=2.0, until_force=9.0, max_time=12.0):
    """Jog down; return (depth, true force, measured total force) per sample."""
    for f in cell.forces:
        f.tare()
    cell.robot.y.jog(-speed)
    rows = []

    def cond():
        t = oracle.true_force()
        rows.append((oracle.insertion_depth(), t, cell.forces[0].latest().force + cell.forces[1].latest().force))
        return t >= until_force

    run_until(cell, cond, timeout=max_time)
    cell.robot.y.stop()
    return np.array(rows)


def test_profile_function_has_peak_drop_and_hard_stop():
    prof = InsertionProfile(8.0, 4.0, 0.5, 1.0, 0.6, 0.15, 1.0, 200.0)
    depths = np.linspace(0, 9.5, 9501)
    f = np.array([prof.force(d) for d in depths])
    i_peak = int(np.argmax(f[depths < 9.0]))
    assert f[i_peak] == pytest.approx(4.0)
    assert depths[i_peak] == pytest.approx(8.0, abs=1e-3)
    after = f[(depths > 8.0) & (depths <= 8.3)]
    assert after.min() <= 0.6 * 4.0
    assert prof.force(9.1) - prof.force(9.0) == pytest.approx(20.0, rel=1e-6)  # 200 N/mm


@pytest.mark.parametrize("seed", [2, 5])
def test_centred_pin_feels_detent_then_hard_stop(seed):
    with open_sim(seed=seed) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        hover_over(cell, o, hole=1, height=1.0)
        rows = _descend(cell, o)
        depth, true_f, meas = rows[:, 0], rows[:, 1], rows[:, 2]
        g = o.grasp()
        assert o.captured_hole() == 1
        assert o.lateral_error_at_entry() == pytest.approx(0.0, abs=1e-9)
        # detent peak 3..6 N near 8 mm
        before_stop = depth < 8.5
        i_peak = int(np.argmax(np.where(before_stop, true_f, 0)))
        assert 3.0 <= true_f[i_peak] <= 6.0
        assert true_f[i_peak] == pytest.approx(g.detent_peak, rel=0.02)
        assert depth[i_peak] == pytest.approx(8.0, abs=0.05)
        # drop of at least 40 % within 0.3 mm
        window = (depth > depth[i_peak]) & (depth <= depth[i_peak] + 0.3)
        assert true_f[window].min() <= 0.6 * true_f[i_peak]
        # hard stop about 1 mm below the detent: force climbs > 9 N within 0.1 mm of it
        assert depth[-1] == pytest.approx(9.0, abs=0.1)
        # the gauges see it too, with noise
        meas_peak = meas[i_peak - 5 : i_peak + 5].max()
        assert meas_peak == pytest.approx(true_f[i_peak], abs=0.4)
        assert o.max_force() >= 9.0


def test_missed_pin_meets_the_face_with_no_detent():
    with open_sim(seed=2) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        hover_over(cell, o, hole=1, height=0.5, lateral=(0.6, 0.0))  # > 0.4 + 0.2 - 0.32 + 0.05
        rows = _descend(cell, o, speed=1.0, until_force=9.0)
        assert o.captured_hole() is None
        assert o.lateral_error_at_entry() == pytest.approx(0.6, abs=1e-9)
        f = rows[:, 1]
        assert np.all(np.diff(f) >= -1e-12)  # monotonic: no detent drop
        # stiff: 9 N reached within about 0.45 mm of contact (20 N/mm) — 0.45 s at 1 mm/s
        n_contact = int(np.count_nonzero(f > 0))
        assert n_contact <= 0.5 / 0.001


def test_capture_threshold_edge():
    thr = capture_threshold(0.8, 0.2, 0.64, 0.05)
    assert thr == pytest.approx(0.33)
    for lateral, captured in ((thr - 0.01, True), (thr + 0.01, False)):
        with open_sim(seed=4) as cell:
            o = oracle_for(cell)
            load(cell)
            grasp_pin(cell)
            hover_over(cell, o, hole=3, height=0.3, lateral=(lateral, 0.0))
            _descend(cell, o, speed=1.0, until_force=2.0)
            assert (o.captured_hole() == 3) is captured


def test_led_pin_is_wider_than_the_holes_and_always_meets_the_face():
    with open_sim(seed=3) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_led(cell)
        hover_over(cell, o, hole=1, height=0.5)
        rows = _descend(cell, o, speed=1.0, until_force=3.0)
        assert o.captured_hole() is None
        assert rows[-1, 1] >= 3.0
        assert o.grasp().kind == "led"


def test_pushing_past_the_grasp_limit_slips_the_pin_and_caps_the_force():
    with open_sim(seed=2) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        l0 = o.grasp().length
        hover_over(cell, o, hole=1, height=0.5, lateral=(2.0, 0.0))
        cell.robot.y.jog(-5.0)
        cell.clock.advance(0.6)
        cell.robot.y.stop()
        cell.clock.advance(0.05)
        assert o.max_force() == pytest.approx(12.0)
        assert o.grasp().slipped > 1.0
        assert o.grasp().length < l0 - 1.0


def test_opening_in_the_hole_leaves_the_pin_and_its_wire():
    with open_sim(seed=5) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        hover_over(cell, o, hole=2, height=1.0)
        _descend(cell, o)
        cell.gripper.open()
        run_until(cell, lambda: cell.gripper.state() == GripperState.OPEN)
        assert [p.hole for p in o.inserted()] == [2]
        assert o.inserted()[0].seated
        assert o.grasp() is None
        # The next frame's truth carries the wire
        cell.clock.advance(0.1)
        assert o.snapshot().wires == (2,)
        # The robot rising feels nothing now
        cell.robot.move_to(Vec3(*o.platform_centre()[:1], 60.0, o.platform_centre()[2]))
        cell.clock.advance(0.5)
        assert abs(o.true_force()) == 0.0
