"""Every simulated fault, from config or injected at run time, observed through the HAL."""

from __future__ import annotations

import numpy as np
import pytest
from sim_util import grasp_pin, hover_over, idle, load, open_sim, run_until

from pinsert.base.errors import ConfigError, DeviceFault, DeviceTimeout
from pinsert.hal.interfaces import FixtureState, MotionState
from pinsert.hal.sim.oracle import oracle_for


def test_dropped_frames_repeat_the_old_frame_then_time_out():
    with open_sim(seed=1, faults=[{"kind": "dropped_frames", "start": 0.5, "duration": 0.5}]) as cell:
        cell.clock.advance(0.49)
        before = cell.camera.latest()
        cell.clock.advance(0.05)
        assert cell.camera.latest().number == before.number + 1  # exposed just before the window
        last = cell.camera.latest().number
        cell.clock.advance(0.06)
        assert cell.camera.latest().number == last  # nothing new arrives
        cell.clock.advance(0.1)
        with pytest.raises(DeviceTimeout, match=r"camera"):
            cell.camera.latest()
        cell.clock.advance(0.4)
        assert cell.camera.latest().number > last + 10


def test_black_frames():
    with open_sim(seed=1) as cell:
        cell.back_light.set(True)
        cell.clock.advance(0.2)
        assert cell.camera.latest().image.max() > 0
        oracle_for(cell).inject({"kind": "black_frames", "duration": 0.2})
        cell.clock.advance(0.1)
        assert cell.camera.latest().image.max() == 0
        cell.clock.advance(0.25)
        assert cell.camera.latest().image.max() > 0


def test_back_light_failure_darkens_the_holes_but_the_controller_still_reads_on():
    with open_sim(seed=1) as cell:
        o = oracle_for(cell)
        load(cell)
        cell.back_light.set(True, 1.0)
        cell.clock.advance(0.1)
        lit = cell.camera.latest().image.astype(float)
        o.inject({"kind": "light_failure", "light": "back"})
        cell.clock.advance(0.1)
        dark = cell.camera.latest().image.astype(float)
        holes = o.holes_image()
        cols = [round(c) for c, _ in holes.values()]
        rows = [round(r) for _, r in holes.values()]
        assert dark[rows, cols].mean() < lit[rows, cols].mean() - 50
        assert cell.back_light.is_on() and cell.back_light.level() == 1.0


def test_front_light_failure_is_seen_by_the_oracle_frame_truth():
    with open_sim(seed=1, faults=[{"kind": "light_failure", "light": "front", "start": 0.2}]) as cell:
        o = oracle_for(cell)
        cell.clock.advance(0.1)
        assert o.snapshot().lights.front == 1.0
        cell.clock.advance(0.2)
        assert o.snapshot().lights.front == 0.0


def test_force_sensor_stuck_reads_a_constant_with_fresh_timestamps():
    with open_sim(seed=1, faults=[{"kind": "force_stuck", "sensor": 2, "start": 0.1}]) as cell:
        cell.clock.advance(0.3)
        h2 = cell.forces[1].history(0.1)
        h1 = cell.forces[0].history(0.1)
        assert np.ptp(h2[:, 1]) == 0.0
        assert np.ptp(h1[:, 1]) > 0.0
        assert cell.forces[1].latest().t == pytest.approx(0.3)


def test_force_sensor_noisy_and_silent():
    faults = [
        {"kind": "force_noisy", "sensor": 1, "start": 0.1, "noise": 1.0},
        {"kind": "force_silent", "sensor": 2, "start": 0.1},
    ]
    with open_sim(seed=1, faults=faults) as cell:
        cell.clock.advance(0.09)
        quiet = cell.forces[0].history(0.08)[:, 1].std()
        cell.clock.advance(0.5)
        noisy = cell.forces[0].history(0.4)[:, 1].std()
        assert quiet < 0.1 < 0.5 < noisy
        with pytest.raises(DeviceTimeout, match=r"force2"):
            cell.forces[1].latest()


def test_robot_axis_stall_faults_the_robot():
    with open_sim(seed=1) as cell:
        oracle_for(cell).inject({"kind": "axis_stall", "axis": "robot.y"})
        assert cell.robot.state() == MotionState.FAULT
        with pytest.raises(DeviceFault, match=r"robot.y"):
            cell.robot.y.jog(-1.0)
        with pytest.raises(DeviceFault):
            cell.robot.move_to(cell.stations.poses().feeder)


def _beams(cell):
    cell.platform.axis.move_to(0.0)
    run_until(cell, idle(cell.platform.axis))
    cell.platform.arm_beams()
    cell.platform.axis.move_to(180.0)
    run_until(cell, idle(cell.platform.axis))
    return cell.platform.beam_events()


def test_pin_slip_changes_what_the_beams_measure():
    with open_sim(seed=6) as cell:
        o = oracle_for(cell)
        grasp_pin(cell)
        first = _beams(cell)
        o.inject({"kind": "pin_slip", "offset": 1.0, "angle": 5.0})
        second = _beams(cell)
        assert second.beam1 != pytest.approx(first.beam1, abs=0.5)
        # theta = 90 - (phi1 + phi2) / 2 moved by the slip's 5 degrees
        t1 = 90 - (first.beam1 + first.beam2) / 2
        t2 = 90 - (second.beam1 + second.beam2) / 2
        assert t2 - t1 == pytest.approx(5.0, abs=1e-9)


def test_pin_slip_on_force():
    with open_sim(seed=6, faults=[{"kind": "pin_slip", "on_force": 2.0, "protrusion": -0.5}]) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        l0 = o.grasp().length
        hover_over(cell, o, hole=1, height=0.5, lateral=(1.5, 0.0))
        cell.robot.y.jog(-1.0)
        run_until(cell, lambda: o.true_force() >= 2.0 or o.grasp().length < l0 - 0.4, timeout=3.0)
        cell.robot.y.stop()
        cell.clock.advance(0.05)
        assert o.grasp().length == pytest.approx(l0 - 0.5, abs=0.2)


def test_pin_drop_leaves_the_fingers_empty():
    with open_sim(seed=6, faults=[{"kind": "pin_drop", "start": 1.5}]) as cell:
        o = oracle_for(cell)
        grasp_pin(cell)
        assert cell.clock.now() < 1.5
        cell.clock.advance(1.6 - cell.clock.now())
        ev = _beams(cell)
        assert ev.beam1 is None and ev.beam2 is None
        assert o.dropped() == 1


def test_connector_missing():
    with open_sim(seed=1, faults=[{"kind": "connector_missing"}]) as cell:
        cell.stations.load_connector("circular13")
        cell.clock.advance(2.0)
        assert cell.stations.fixture_state() == FixtureState.EMPTY
        assert oracle_for(cell).connector() is None


def test_bad_fault_entries_are_config_errors():
    with pytest.raises(ConfigError, match=r"unknown fault kind 'pin_dorp'.*did you mean 'pin_drop'"):
        open_sim(seed=1, faults=[{"kind": "pin_dorp"}])
    with pytest.raises(ConfigError, match=r"sensor"):
        open_sim(seed=1, faults=[{"kind": "force_stuck", "sensor": 3}])
    with pytest.raises(ConfigError, match=r"unknown key 'speed'"):
        open_sim(seed=1, faults=[{"kind": "axis_stall", "axis": "robot.x", "speed": 1}])
