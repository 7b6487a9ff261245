"""The simulated world: seeds, fixture uncertainty, grasps, stations, lazy camera frames."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from sim_util import grasp_pin, hover_over, load, open_sim, run_until

from pinsert.base.errors import ConfigError, DeviceTimeout
from pinsert.hal.interfaces import FixtureState, GripperState, Vec3
from pinsert.hal.sim.oracle import oracle_for


def _scenario(seed: int) -> tuple[list[bytes], dict, tuple, np.ndarray]:
    with open_sim(seed=seed) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        cell.back_light.set(True)
        hover_over(cell, o, hole=4, height=3.0)
        frames = []
        for _ in range(5):
            cell.clock.advance(1 / 30)
            frames.append(cell.camera.latest().image.tobytes())
        g = o.grasp()
        return frames, o.holes_world(), (g.theta, g.c, g.length), cell.forces[0].history(1.0)


def test_same_seed_same_world_and_same_frames():
    a, b = _scenario(7), _scenario(7)
    assert a[0] == b[0]
    assert a[1] == b[1]
    assert a[2] == b[2]
    assert np.array_equal(a[3], b[3])


def test_other_seed_other_world():
    a, c = _scenario(7), _scenario(8)
    assert a[1] != c[1]
    assert a[2] != c[2]


def test_noise_does_not_depend_on_how_the_clock_is_advanced():
    def readings(step: float) -> np.ndarray:
        with open_sim(seed=3) as cell:
            while cell.clock.now() < 0.5 - 1e-9:
                cell.clock.advance(step)
            return cell.forces[0].history(0.4)[-300:]

    assert np.array_equal(readings(0.001), readings(0.1))


def test_fixture_pose_is_within_its_uncertainty():
    poses = []
    for seed in range(12):
        with open_sim(seed=seed) as cell:
            o = oracle_for(cell)
            assert cell.stations.fixture_state() == FixtureState.EMPTY
            cell.stations.load_connector("circular13")
            assert cell.stations.fixture_state() == FixtureState.LOADING
            cell.clock.advance(0.99)
            assert cell.stations.fixture_state() == FixtureState.LOADING
            cell.clock.advance(0.02)
            assert cell.stations.fixture_state() == FixtureState.LOADED
            c = o.connector()
            nominal = cell.stations.poses().fixture
            assert abs(c.centre[0] - nominal.x) <= 1.0 and abs(c.centre[2] - nominal.z) <= 1.0
            assert abs(c.centre[1] - nominal.y) <= 2.0
            assert abs(c.rotation_deg) <= 15.0
            poses.append(c.rotation_deg)
    assert np.ptp(poses) > 10.0  # really drawn, not fixed


def test_grasps_are_drawn_within_the_brief_ranges():
    for seed in range(6):
        with open_sim(seed=seed) as cell:
            grasp_pin(cell, "gold_064")
            g = oracle_for(cell).grasp()
            assert -30 <= g.theta <= 30 and -3 <= g.c <= 3 and 10 <= g.length <= 40
            assert g.finish == "gold" and g.diameter == 0.64


def test_closing_away_from_any_station_grasps_nothing_and_opening_elsewhere_drops():
    with open_sim(seed=2) as cell:
        o = oracle_for(cell)
        cell.gripper.close_fingers()
        assert cell.gripper.state() == GripperState.MOVING
        run_until(cell, lambda: cell.gripper.state() == GripperState.CLOSED)
        assert o.grasp() is None
        cell.gripper.open()
        run_until(cell, lambda: cell.gripper.state() == GripperState.OPEN)
        grasp_pin(cell)
        cell.robot.move_to(Vec3(0, 60, 0))
        run_until(cell, lambda: cell.robot.state().value == "idle")
        cell.gripper.open()
        run_until(cell, lambda: cell.gripper.state() == GripperState.OPEN)
        assert o.grasp() is None and o.dropped() == 1


def test_returning_the_pin_to_the_feeder_presents_it_again():
    with open_sim(seed=2) as cell:
        grasp_pin(cell)
        assert not cell.stations.pin_ready()
        cell.gripper.open()
        run_until(cell, lambda: cell.gripper.state() == GripperState.OPEN)
        assert cell.stations.pin_ready()
        assert oracle_for(cell).dropped() == 0


def test_unknown_pin_and_connector_types_are_config_errors():
    with open_sim(seed=2) as cell:
        with pytest.raises(ConfigError, match=r"unknown pin type 'silver_99'.*silver_064"):
            cell.stations.present_pin("silver_99")
        with pytest.raises(ConfigError, match=r"unknown connector type 'round9'.*circular13"):
            cell.stations.load_connector("round9")


def test_camera_renders_lazily_once_per_frame():
    with open_sim(seed=2) as cell:
        with pytest.raises(DeviceTimeout):
            cell.camera.latest()  # nothing read out yet at t = 0
        numbers = set()
        for _ in range(200):  # 200 ticks of 1 ms: 6 frame periods
            cell.clock.advance(0.001)
            with contextlib.suppress(DeviceTimeout):
                numbers.add(cell.camera.latest().number)
        assert cell.camera.renders == len(numbers) <= 7
        f = cell.camera.latest()
        assert f.image.shape == (244, 320) and f.image.dtype == np.uint8
        # exposed one frame period before it is available
        assert cell.clock.now() - f.timestamp >= 1 / 30 - 1e-9


def test_frame_truth_projects_the_tip_and_holes():
    with open_sim(seed=9) as cell:
        o = oracle_for(cell)
        load(cell)
        grasp_pin(cell)
        hover_over(cell, o, hole=1, height=3.0)
        cell.clock.advance(0.1)
        ft = o.frame_truth()
        assert ft.tip is not None and ft.tip_image is not None
        # the tip 3 mm above the hole appears about 3 * 9.6 px higher (smaller row)
        col_h, row_h = ft.holes_image[1]
        assert ft.tip_image[0] == pytest.approx(col_h, abs=0.5)
        assert 20 < row_h - ft.tip_image[1] < 40


def test_headless_world_for_emulators_steps_and_reads_gauges():
    from sim_util import SIM_YAML

    from pinsert.hal.sim.world import World

    w = World.from_cell_config(SIM_YAML, seed=3)
    w.command_move("wrist.x", 5.0)
    assert w.gauge_reading(1, 0.5) == pytest.approx(0.0, abs=0.3)
    assert w.t == 0.5
    x, v, state = w.axis_reading("wrist.x")
    assert (x, v, state.value) == (5.0, 0.0, "idle")
    w.command_robot_move((10.0, 50.0, -5.0))
    w.advance_to(2.0)
    assert w.platform_centre_at(w.t) == (15.0, 50.0, -5.0)


def test_exposure_and_gain_apply_from_the_next_exposed_frame():
    with open_sim(seed=3) as cell:
        load(cell)
        cell.clock.advance(0.1)
        base = cell.camera.latest().image.mean()
        cell.camera.set_exposure(2.0)
        assert cell.camera.exposure() == 2.0
        cell.clock.advance(0.1)
        brighter = cell.camera.latest().image.mean()
        cell.camera.set_exposure(1.0)
        cell.camera.set_gain(0.5)
        cell.clock.advance(0.1)
        darker = cell.camera.latest().image.mean()
        assert darker < base < brighter
        cell.camera.set_exposure(1e6)
        assert cell.camera.exposure() == 20.0  # clamped to what the camera offers
