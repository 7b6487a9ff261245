"""Bent pins (issue 17): the simulated bend, its image, the beams, the reject bin, the check's tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_util import grasp_pin, idle, open_sim, run_until

from pinsert.hal.interfaces import GripperState, Vec3
from pinsert.hal.sim._render_pin import FINISHES, render_bent_pin
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.oracle import oracle_for
from pinsert.hal.sim.render import Lights, PinState, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import find_connector
from pinsert.skills.bend import bend_tolerance

CAM = CameraModel()
FROM_BELOW = Lights(front_elevation_deg=-60.0)
"""Lit from below, a rounded tip is as bright as the body (as tests/test_render.py)."""


def _alpha_centre(patch, row: int) -> float:
    """The silhouette's centre column in an image row of a patch (from its coverage)."""
    x0, y0, _x1, _y1 = patch.box
    a = patch.alpha[row - y0].astype(float)
    return float((a * np.arange(x0, x0 + a.size)).sum() / a.sum())


def test_the_bent_tip_section_is_drawn_on_the_exact_projection_of_its_axis() -> None:
    """The tip section's silhouette follows the projected segment from the kink to the bent tip, row by row;
    the body's follows its straight line (the kink 1.5 mm up from the straight end)."""
    tip, bend, section = np.array([0.4, 10.0, -2.0]), np.array([0.5, 0.0, 0.0]), 1.5
    axis = np.array([0.0, 1.0, 0.0])
    tip_part, body = render_bent_pin(CAM, tip, axis, bend, section, 0.32, 15.0, FINISHES["silver"],
                                     np.array([0.0, 0.17, -0.98]), 0.1)
    kink = tip - bend + section * axis
    for frac in (0.25, 0.5, 0.75):  # along the tip section, away from its rounded end and the joint
        p = tip + frac * (kink - tip)
        col, row = CAM.project(p)[0]
        # the row's centre is where the segment crosses that row: interpolate along the projected segment
        (c0, r0), (c1, r1) = CAM.project(np.stack([tip, kink]))
        cross = c0 + (round(row) - r0) * (c1 - c0) / (r1 - r0)
        assert _alpha_centre(tip_part, round(row)) == pytest.approx(cross, abs=0.05)
    for h in (3.0, 8.0):
        col, row = CAM.project(tip - bend + h * axis)[0]
        assert _alpha_centre(body, round(row)) == pytest.approx(col, abs=0.05)


@pytest.mark.parametrize("bz", [0.0, 0.3, -0.3])
def test_a_bend_toward_or_away_from_the_camera_moves_the_lower_end_to_the_projected_bent_tip(bz: float) -> None:
    """A bend along zw is not seen across the image: the pin's lower end is the exact projection of the bent
    tip (not of the straight end, 1.7 px away for 0.3 mm), and the pin finder's tip follows it (within 0.3 px)."""
    ren = Renderer(CAM, {"noise": False})
    straight = np.array([0.3, 10.0, -2.0])
    bend = np.array([0.0, 0.0, bz])
    tip = straight + bend
    img = ren.render(Scene(pin=PinState(tip=tip, axis=(0, 1, 0), length=15.0, bend=tuple(bend), bend_section=1.5),
                           lights=FROM_BELOW)).astype(float)
    col, row = CAM.project(tip)[0]
    profile = img[:, round(col)]
    background = img[5, 5]
    half = background + 0.5 * (profile.max() - background)
    i = int(np.nonzero(profile > half)[0].max())
    end = i + (profile[i] - half) / (profile[i] - profile[i + 1])
    assert end == pytest.approx(row, abs=1.0)  # the straight pin's bias bound of tests/test_render.py
    obs = vision.find_pin(img.astype(np.uint8), roi=vision.Window(col - 14, 0, col + 14, row + 20))
    assert obs is not None
    straight_img = ren.render(Scene(pin=PinState(tip=straight, axis=(0, 1, 0), length=15.0), lights=FROM_BELOW))
    straight_obs = vision.find_pin(straight_img, roi=vision.Window(col - 14, 0, col + 14, row + 20))
    assert straight_obs is not None
    moved = CAM.project(tip)[0][1] - CAM.project(straight)[0][1]
    assert obs.tip[1] - straight_obs.tip[1] == pytest.approx(moved, abs=0.3)  # 84-89 % of it, with this light
    if bz:
        assert abs(moved) > 1.4


def test_the_beams_see_the_body_and_the_tip_is_bent_off_it() -> None:
    """The same grasp bent and straight: the same beam angles; the tip off the body's line by the bend."""
    angles, tips = [], []
    for bend in (0.0, 0.5):
        cell = open_sim(seed=3, bent_pins={"first": bend, "first_direction": 90.0, "section": 2.0})
        try:
            grasp_pin(cell)
            o = oracle_for(cell)
            g = o.world.grasp
            assert g is not None and g.bend_x == pytest.approx(bend) and abs(g.bend_n) < 1e-12
            tips.append(np.array(o.tip_position()))
            cell.platform.arm_beams()
            cell.platform.axis.move_to(180.0)
            run_until(cell, idle(cell.platform.axis), timeout=5.0)
            ev = cell.platform.beam_events()
            angles.append((ev.beam1, ev.beam2))
        finally:
            cell.close()
    assert angles[0] == angles[1]
    assert tips[1] - tips[0] == pytest.approx([0.5, 0.0, 0.0], abs=1e-9)


def _drop_at(cell, where: Vec3) -> None:
    cell.robot.move_to(where)
    run_until(cell, idle(cell.robot))
    cell.gripper.open()
    run_until(cell, lambda: cell.gripper.state() == GripperState.OPEN)


def test_a_pin_let_go_over_the_reject_bin_leaves_the_fingers_and_the_next_is_another_pin() -> None:
    """A bent pin rejected is in the bin, not back in the feeder; the replacement is drawn anew (here straight)."""
    cell = open_sim(seed=5, bent_pins={"first": -0.4})
    try:
        o = oracle_for(cell)
        grasp_pin(cell)
        st = cell.stations.poses()
        _drop_at(cell, Vec3(st.feeder.x + 40.0, st.feeder.y + 5.0, st.feeder.z))
        w = o.world
        assert w.grasp is None and len(w.rejected) == 1 and w.rejected[0].bend_n == pytest.approx(-0.4)
        assert not w.dropped and w.returned == 0
        grasp_pin(cell)
        assert w.grasp is not None and (w.grasp.bend_n, w.grasp.bend_x) == (0.0, 0.0)
    finally:
        cell.close()


def test_a_pin_put_back_into_the_feeder_keeps_its_bend() -> None:
    cell = open_sim(seed=5, bent_pins={"first": 0.3, "first_direction": 180.0})
    try:
        o = oracle_for(cell)
        grasp_pin(cell)
        _drop_at(cell, cell.stations.poses().feeder)
        assert o.world.returned == 1
        grasp_pin(cell)
        g = o.world.grasp
        assert g is not None and g.bend_n == pytest.approx(-0.3) and abs(g.bend_x) < 1e-12
    finally:
        cell.close()


def test_the_feeders_bent_pins_are_drawn_per_pin_at_its_rate() -> None:
    """A fault bends every pin gripped while it lasts; without it, pins after the first are bent at the rate."""
    cell = open_sim(seed=8, bent_pins={"rate": 0.5, "max": 0.4},
                    faults=[{"kind": "bent_pin", "bend": 0.5, "direction": 180.0, "duration": 4.0}])
    try:
        o = oracle_for(cell)
        bends = []
        st = cell.stations.poses()
        for _ in range(12):
            grasp_pin(cell)
            g = o.world.grasp
            assert g is not None
            bends.append((cell.clock.now(), math.hypot(g.bend_n, g.bend_x), g.bend_n))
            _drop_at(cell, Vec3(st.feeder.x + 40.0, st.feeder.y + 5.0, st.feeder.z))
        during = [b for t, b, _n in bends if t < 4.0]
        after = [b for t, b, _n in bends if t >= 4.0]
        assert during and all(b == pytest.approx(0.5) for b in during)
        assert all(n == pytest.approx(-0.5) for t, _b, n in bends if t < 4.0)
        assert after and all(0.0 <= b <= 0.4 for b in after)
        assert 0 < sum(1 for b in after if b > 0) < len(after) or len(after) < 3
    finally:
        cell.close()


def test_the_tolerance_is_what_the_hole_still_captures() -> None:
    """circular13: 0.8 mm hole, 0.2 mm chamfer, 0.64 mm pin, 0.05 mm compliance -> 0.33 mm capture, less the
    servo's 0.08 mm: 0.25 mm. Without a chamfer a bend of more than 0.05 mm is refused."""
    layout = find_connector("circular13")
    assert bend_tolerance(layout, 0.64, 0.05, 0.08) == pytest.approx(0.25)
    import dataclasses

    assert bend_tolerance(dataclasses.replace(layout, chamfer=0.0), 0.64, 0.05, 0.08) == pytest.approx(0.05)


def _trial(tmp_path, index: int, bend: float) -> dict:
    """Trial ``index`` of seed 2026 with its first pin bent ``bend`` mm along zw (the others at the feeder's rate)."""
    import dataclasses

    from pinsert.app.trials import variations
    from pinsert.app.trials.trial import _run_once, prepare_trial

    spec = variations.make_specs(0, 2026, ["bent_pin"], tmp_path, only=[index], keep="none")[0]
    spec = dataclasses.replace(spec, values={"bent_pin": bend})
    job, sim = prepare_trial(spec)
    return _run_once(spec, job, sim, ticklog=False)


@pytest.mark.slow
def test_a_pin_bent_within_the_tolerance_goes_in_aimed_by_its_tip(tmp_path) -> None:
    """0.2 mm away from the camera: unaimed, the tip would miss the hole's centre by about 0.2 mm (and the 28 bent-pin
    failures of the 60-trial campaign were such pins); aimed by its measured tip it goes in within 0.1 mm."""
    row = _trial(tmp_path, 12, 0.2)
    assert row["outcome"] == "inserted", row
    assert row["rejected_pins"] == 0 and row["peak_force_n"] <= 10.0
    assert abs(float(row["lateral_error_mm"])) < 0.1, row


@pytest.mark.slow
def test_a_pin_bent_beyond_the_tolerance_is_rejected_before_it_goes_near_a_hole(tmp_path) -> None:
    """0.45 mm toward the camera: into the reject bin, another pin acquired and inserted (truth: the right hole)."""
    row = _trial(tmp_path, 12, -0.45)
    assert row["rejected_pins"] >= 1, row
    assert row["peak_force_n"] <= 10.0 and row["outcome"] != "wrong_hole", row
    assert row["outcome"] == "inserted" or "bent pin" in row["cause"], row
    if row["outcome"] == "inserted":
        assert int(row["entered_hole"]) == int(row["hole"])
