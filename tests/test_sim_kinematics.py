"""Simulated axes: latency, trapezoidal profiles, limits, stop, coordinated moves."""

from __future__ import annotations

import math

import pytest
from sim_util import idle, open_sim, run_until

from pinsert.base.errors import DeviceFault, SafetyStop
from pinsert.hal.interfaces import MotionState, Vec3
from pinsert.hal.sim.physics import AxisSim, plan_move


def test_move_starts_after_command_latency_and_reports_moving_at_once():
    with open_sim(seed=1) as cell:
        ax = cell.wrist.x
        ax.move_to(10.0)
        assert ax.state() == MotionState.MOVING  # latency counts as moving
        cell.clock.advance(0.003)  # < 4 ms latency
        assert ax.position() == 0.0
        cell.clock.advance(0.003)
        assert ax.position() > 0.0


def test_trapezoid_respects_speed_and_acceleration_and_arrives_exactly():
    with open_sim(seed=1) as cell:
        ax = cell.wrist.z
        ax.move_to(-20.0)
        t0 = cell.clock.now()
        speeds = []
        last_v = 0.0
        max_acc = 0.0
        while ax.state() != MotionState.IDLE:
            cell.clock.advance(0.001)
            v = ax.velocity()
            speeds.append(abs(v))
            max_acc = max(max_acc, abs(v - last_v) / 0.001)
            last_v = v
        duration = cell.clock.now() - t0
        assert ax.position() == pytest.approx(-20.0, abs=1e-12)
        assert max(speeds) == pytest.approx(20.0, rel=1e-9)
        assert max_acc <= 500.0 * (1 + 1e-6)
        # latency + d/v + v/a for a trapezoid
        assert duration == pytest.approx(0.004 + 20.0 / 20.0 + 20.0 / 500.0, abs=0.0015)


def test_short_move_is_triangular_below_top_speed():
    phases = plan_move(0.0, 0.0, 0.0, 0.2, 20.0, 500.0)
    assert len(phases) == 2
    peak = phases[0].end[1]
    assert peak == pytest.approx(math.sqrt(500.0 * 0.2))
    assert phases[-1].end == pytest.approx((0.2, 0.0))


def test_move_from_a_moving_state_reverses_smoothly():
    ax = AxisSim("a", 20.0, 500.0, (-30.0, 30.0))
    ax.apply_move(0.0, 10.0, 20.0)
    ax.apply_move(0.2, -5.0, 20.0)  # while moving +
    x_prev, _ = ax.at(0.2)
    t = 0.2
    while ax.moving_at(t):
        t += 0.001
        x, v = ax.at(t)
        assert abs(v) <= 20.0 + 1e-9
        assert abs(x - x_prev) <= 20.0 * 0.001 + 1e-9
        x_prev = x
    assert ax.at(t) == (-5.0, 0.0)


def test_soft_limits_refuse_targets_and_jog_brakes_at_the_limit():
    with open_sim(seed=1) as cell:
        with pytest.raises(SafetyStop, match=r"wrist.x"):
            cell.wrist.x.move_to(31.0)
        cell.wrist.x.jog(15.0)
        run_until(cell, idle(cell.wrist.x), timeout=5.0)
        assert cell.wrist.x.position() == pytest.approx(30.0)
        assert cell.wrist.x.velocity() == 0.0


def test_stop_takes_effect_after_stop_latency_then_decelerates_at_the_limit():
    with open_sim(seed=1) as cell:
        ax = cell.robot.y
        ax.jog(-50.0)
        run_until(cell, lambda: abs(ax.velocity()) >= 50.0 - 1e-9, timeout=1.0)
        ax.stop()
        assert ax.state() == MotionState.STOPPING
        p0 = ax.position()
        cell.clock.advance(0.004)  # stop latency: still at full speed
        assert ax.velocity() == pytest.approx(-50.0)
        run_until(cell, idle(ax))
        travelled = p0 - ax.position()
        expected = 50.0 * 0.004 + 50.0**2 / (2 * 2000.0)
        assert travelled == pytest.approx(expected, rel=1e-6)


def test_robot_move_is_coordinated_all_axes_arrive_together():
    with open_sim(seed=1) as cell:
        start = cell.robot.position()
        goal = Vec3(start.x + 40.0, start.y - 10.0, start.z + 5.0)
        cell.robot.move_to(goal)
        arrivals = {}
        while cell.robot.state() != MotionState.IDLE:
            cell.clock.advance(0.0005)
            for name in ("x", "y", "z"):
                ax = getattr(cell.robot, name)
                if name not in arrivals and ax.state() == MotionState.IDLE and cell.clock.now() > 0.01:
                    arrivals[name] = cell.clock.now()
        assert cell.robot.position() == Vec3(goal.x, goal.y, goal.z)
        assert max(arrivals.values()) - min(arrivals.values()) < 1e-3
        # The vertical axis is the slow one (50 mm/s): it sets the pace.
        assert cell.clock.now() >= 10.0 / 50.0


def test_robot_path_is_a_straight_line():
    with open_sim(seed=1) as cell:
        s = cell.robot.position()
        goal = Vec3(s.x + 30.0, s.y, s.z - 60.0)
        cell.robot.move_to(goal)
        while cell.robot.state() != MotionState.IDLE:
            cell.clock.advance(0.01)
            p = cell.robot.position()
            # on the line: dz / dx constant
            if p.x != s.x:
                assert (p.z - s.z) / (p.x - s.x) == pytest.approx(-2.0, rel=1e-9)


def test_stalled_axis_faults_and_refuses_commands_until_reset():
    with open_sim(seed=1, faults=[{"kind": "axis_stall", "axis": "wrist.z", "start": 0.1}]) as cell:
        cell.wrist.z.jog(10.0)
        cell.clock.advance(0.2)
        assert cell.wrist.z.state() == MotionState.FAULT
        assert cell.wrist.state() == MotionState.FAULT
        frozen = cell.wrist.z.position()
        cell.clock.advance(0.1)
        assert cell.wrist.z.position() == frozen
        with pytest.raises(DeviceFault, match=r"wrist.z"):
            cell.wrist.z.move_to(0.0)
        cell.wrist.z.reset()
        cell.wrist.z.move_to(0.0)
        run_until(cell, idle(cell.wrist.z))
        assert cell.wrist.z.position() == 0.0


def test_platform_zero_and_speed():
    with open_sim(seed=1) as cell:
        p = cell.platform.axis
        p.move_to(90.0)
        t = run_until(cell, idle(p))
        assert p.position() == pytest.approx(90.0)
        assert t == pytest.approx(0.004 + 90.0 / 180.0 + 180.0 / 3600.0, abs=0.002)
        cell.platform.zero()
        assert p.position() == 0.0
        p.move_to(10.0)
        with pytest.raises(DeviceFault):
            cell.platform.zero()
