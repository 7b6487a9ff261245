"""pinsert.perception.geometry: grasp from the beams, face homography, perspective-corrected strip rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pinsert.base.errors import PinsertError
from pinsert.perception import geometry as g
from pinsert.perception.connector import load_connector

R = 8.0


# ------------------------------------------------------------------------------------------ grasp


@settings(max_examples=400, deadline=None)
@given(theta=st.floats(-89.0, 89.0), frac=st.floats(-0.999, 0.999), radius=st.floats(0.5, 50.0))
def test_round_trip_over_the_whole_valid_range(theta, frac, radius):
    # measurable iff both angles fall in the 0..180 sweep: |c| <= R cos(theta)
    c = frac * radius * math.cos(math.radians(theta))
    phi1, phi2 = g.beams_from_grasp(theta, c, radius)
    assert 0.0 <= phi1 <= 180.0 and 0.0 <= phi2 <= 180.0
    grasp = g.grasp_from_beams(phi1, phi2, radius)
    assert grasp.theta_deg == pytest.approx(theta, abs=1e-9)
    assert grasp.offset_mm == pytest.approx(c, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(phi1=st.floats(0.0, 180.0), phi2=st.floats(0.0, 180.0))
def test_any_valid_reading_maps_back_to_itself(phi1, phi2):
    assume(abs(phi2 - phi1) < 179.9)
    grasp = g.grasp_from_beams(phi1, phi2, R)
    back = g.beams_from_grasp(grasp.theta_deg, grasp.offset_mm, R)
    assert back == pytest.approx((phi1, phi2), abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(theta=st.floats(-30.0, 30.0), c=st.floats(-3.0, 3.0))
def test_agrees_with_the_reports_angle_formula(theta, c):
    phi1, phi2 = g.beams_from_grasp(theta, c, R)
    s = math.sin(math.radians(phi1)) + math.sin(math.radians(phi2))
    co = math.cos(math.radians(phi1)) + math.cos(math.radians(phi2))
    assert math.degrees(math.atan2(co, s)) == pytest.approx(theta, abs=1e-9)


def test_vertical_angle_turns_the_pin_tip_down():
    grasp = g.grasp_from_beams(*g.beams_from_grasp(12.5, -1.0, R), R)
    phi_v = g.vertical_angle(grasp)
    assert phi_v == pytest.approx(77.5)
    # DEVELOPERS.md: the tip direction is 180 + theta + phi; vertical down is 270 degrees
    assert (180.0 + grasp.theta_deg + phi_v) % 360.0 == pytest.approx(270.0)


@pytest.mark.parametrize(
    ("phi1", "phi2", "radius", "words"),
    [
        (None, 90.0, R, "missing"),
        (90.0, None, R, "missing"),
        (float("nan"), 90.0, R, "finite"),
        ("ninety", 90.0, R, "number"),
        (-1.0, 90.0, R, "outside"),
        (90.0, 181.0, R, "outside"),
        (0.0, 180.0, R, "|c| >= R"),
        (10.0, 20.0, R, "inconsistent"),
        (90.0, 90.0, 0.0, "radius"),
    ],
)
def test_invalid_readings_are_clear_errors(phi1, phi2, radius, words):
    max_theta = 30.0 if words == "inconsistent" else 90.0
    with pytest.raises(g.GeometryError, match=None) as info:
        g.grasp_from_beams(phi1, phi2, radius, max_theta_deg=max_theta)
    assert words in str(info.value)
    assert isinstance(info.value, PinsertError) and isinstance(info.value, ValueError)


def test_forward_model_refuses_unmeasurable_poses():
    with pytest.raises(g.GeometryError, match="below the platform radius"):
        g.beams_from_grasp(0.0, R, R)
    with pytest.raises(g.GeometryError, match="outside"):
        g.beams_from_grasp(60.0, 5.0, R)  # |c| > R cos(theta)


def test_round_trip_through_the_simulated_platform():
    sim_util = pytest.importorskip("sim_util")
    from pinsert.hal.sim.oracle import oracle_for

    cell = sim_util.open_sim(seed=5)
    try:
        sim_util.grasp_pin(cell)
        o = oracle_for(cell)
        r = 8.0
        rng = np.random.default_rng(3)
        for theta, c in [(0.0, 0.0), *zip(rng.uniform(-30, 30, 4), rng.uniform(-3, 3, 4), strict=True)]:
            cell.platform.axis.move_to(0.0)
            sim_util.run_until(cell, sim_util.idle(cell.platform.axis), timeout=5.0)
            sim_util.set_grasp(o, float(theta), float(c))
            cell.platform.arm_beams()
            cell.platform.axis.move_to(180.0)
            sim_util.run_until(cell, sim_util.idle(cell.platform.axis), timeout=5.0)
            ev = cell.platform.beam_events()
            grasp = g.grasp_from_beams(ev.beam1, ev.beam2, r)
            assert grasp.theta_deg == pytest.approx(theta, abs=1e-9)
            assert grasp.offset_mm == pytest.approx(c, abs=1e-9)
    finally:
        cell.close()


# ------------------------------------------------------------------------------------------ homography


def _random_h(rng: np.random.Generator) -> np.ndarray:
    h = np.array([[11.0, 0.5, 160.0], [0.3, -5.5, 120.0], [1e-4, 8e-4, 1.0]])
    return h + rng.normal(0, 1, (3, 3)) * np.array([[1, 0.5, 5], [0.5, 1, 5], [1e-4, 1e-4, 0]])


def test_fit_homography_recovers_an_exact_mapping():
    rng = np.random.default_rng(0)
    for _ in range(20):
        h = _random_h(rng)
        src = rng.uniform(-10, 10, (13, 2))
        dst = g.apply_homography(h, src)
        fit = g.fit_homography(src, dst)
        probe = rng.uniform(-12, 12, (50, 2))
        assert np.abs(g.apply_homography(fit, probe) - g.apply_homography(h, probe)).max() < 1e-6


def test_fit_homography_errors():
    with pytest.raises(g.GeometryError, match="at least 4"):
        g.fit_homography([[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]])
    with pytest.raises(g.GeometryError, match="degenerate"):
        g.fit_homography([[0, 0], [1, 1], [2, 2], [3, 3]], [[0, 0], [1, 1], [2, 2], [3, 3]])
    with pytest.raises(g.GeometryError, match="differ in length"):
        g.fit_homography([[0, 0]] * 4, [[0, 0]] * 5)
    with pytest.raises(g.GeometryError, match="N x 2"):
        g.fit_homography(np.zeros((4, 3)), np.zeros((4, 3)))


def test_local_scale_is_the_jacobian_determinant():
    rng = np.random.default_rng(1)
    h = _random_h(rng)
    for uv in rng.uniform(-10, 10, (5, 2)):
        e = 1e-5
        p = g.apply_homography(h, np.stack([uv, uv + np.array([e, 0.0]), uv + np.array([0.0, e])]))
        jac = np.column_stack([(p[1] - p[0]) / e, (p[2] - p[0]) / e])
        assert g.local_scale(h, uv) == pytest.approx(math.sqrt(abs(np.linalg.det(jac))), rel=1e-4)


# ------------------------------------------------------------------------------------------ strip rule


@pytest.fixture(scope="module")
def camera_face():
    optics = pytest.importorskip("pinsert.hal.sim.optics")
    render = pytest.importorskip("pinsert.hal.sim.render")
    cam = optics.CameraModel()
    lay = load_connector("configs/connectors/circular13.yaml")
    con = render.ConnectorState(lay, centre=(0.7, 13.0, -0.6), rotation_deg=11.0)
    return cam, lay, con


def _raised_image(cam, foot, height):
    return cam.project([foot + np.array([0.0, height, 0.0])])[0]


def test_strip_target_matches_the_exact_camera(camera_face):
    cam, lay, con = camera_face
    uv = np.array([[h.u, h.v] for h in lay.holes])
    h = g.fit_homography(uv, cam.project(con.to_world(uv)))
    ref = con.to_world([lay.reference_touch])[0]
    ref_img = cam.project([ref])[0]
    lo, hi = 0.0, 10.0  # tip height that is 30 px above the reference image
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ref_img[1] - _raised_image(cam, ref, mid)[1] < 30.0 else (lo, mid)
    height = (lo + hi) / 2
    report_err = []
    for hole in lay.holes:
        foot = con.to_world([[hole.u, hole.v]])[0]
        true = _raised_image(cam, foot, height)
        foot_img = cam.project([foot])[0]
        target = g.strip_target(h, lay.reference_touch, (hole.u, hole.v), 30.0, principal_point=cam.principal_point)
        assert foot_img[1] - target.offset_px == pytest.approx(true[1], abs=0.01)
        assert foot_img[0] + target.x_shift_px == pytest.approx(true[0], abs=0.01)
        first = g.strip_offset(h, lay.reference_touch, (hole.u, hole.v), 30.0)
        assert abs(foot_img[1] - first - true[1]) < abs(foot_img[1] - 30.0 - true[1]) + 1e-9
        report_err.append(abs(foot_img[1] - 30.0 - true[1]))
    # the report's rule is measurably wrong under perspective (about half a pixel at the front)
    assert max(report_err) > 0.3


def test_estimated_focal_length_needs_no_calibration(camera_face):
    cam, lay, con = camera_face
    uv = np.array([[h.u, h.v] for h in lay.holes])
    h = g.fit_homography(uv, cam.project(con.to_world(uv)))
    assert g.estimate_focal_px(h, cam.principal_point) == pytest.approx(cam.focal_px, rel=1e-6)
    # an affine map has no perspective to measure
    assert math.isnan(g.estimate_focal_px(np.array([[10.0, 0, 0], [0, -5.0, 0], [0, 0, 1.0]]), (0.0, 0.0)))
