"""The simulated camera's exact pinhole model, checked against an independent projection."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.hal.sim.optics import CameraModel


def test_defaults_are_the_reports_numbers() -> None:
    cam = CameraModel()
    assert cam.q == pytest.approx(85.0)
    assert cam.p == pytest.approx(637.5)
    assert cam.m == pytest.approx(0.1333, abs=1e-4)
    assert cam.resolution == (320, 244)
    assert cam.depth([cam.target])[0] == pytest.approx(cam.p)


def test_target_projects_to_the_image_centre_and_height_moves_up() -> None:
    cam = CameraModel()
    c, r = cam.project([cam.target])[0]
    assert (c, r) == pytest.approx(((320 - 1) / 2, (244 - 1) / 2))
    up = cam.project([np.add(cam.target, (0.0, 1.0, 0.0))])[0]
    # about 9.6 px per mm of height (DEVELOPERS.md), upward = smaller row
    assert r - up[1] == pytest.approx(9.6, abs=0.1)
    right = cam.project([np.add(cam.target, (1.0, 0.0, 0.0))])[0]
    assert right[0] - c == pytest.approx(85.0 / 0.012 / 637.5, rel=1e-9)
    near = cam.project([np.add(cam.target, (0.0, 0.0, -5.0))])[0]
    assert near[1] > r  # nearer the camera appears lower


def test_project_matches_opencv_projectpoints() -> None:
    cam = CameraModel(elevation_deg=27.0, target=(3.0, 10.0, -2.0))
    rng = np.random.default_rng(1)
    pts = np.asarray(cam.target) + rng.uniform(-20, 20, size=(200, 3))
    # OpenCV's camera is (x right, y down, z forward); the world (x right, y up, z away) has the
    # other handedness, so project with x mirrored and mirror the image column back.
    rot = np.stack([-cam.right, -cam.up, cam.forward])
    rvec, _ = cv2.Rodrigues(rot)
    tvec = -rot @ cam.centre
    cx, cy = cam.principal_point
    k = np.array([[cam.focal_px, 0, cx], [0, cam.focal_px, cy], [0, 0, 1.0]])
    ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, k, None)
    ref = ref.reshape(-1, 2)
    ref[:, 0] = 2 * cx - ref[:, 0]
    np.testing.assert_allclose(cam.project(pts), ref, atol=1e-7)


def test_project_matches_the_developers_formula_by_hand() -> None:
    cam = CameraModel()
    q = math.radians(30.0)
    f = np.array([0, -math.sin(q), math.cos(q)])
    u = np.array([0, math.cos(q), math.sin(q)])
    centre = np.array([0.0, 12.0, 0.0]) - 637.5 * f
    point = np.array([4.0, 15.0, 6.0])
    d = point - centre
    col = 159.5 + (85 / 0.012) * d[0] / (d @ f)
    row = 121.5 - (85 / 0.012) * (d @ u) / (d @ f)
    assert cam.project(point)[0] == pytest.approx((col, row))


def test_ray_round_trip() -> None:
    cam = CameraModel()
    px = np.array([[0.0, 0.0], [319.0, 243.0], [100.25, 57.75]])
    rays = cam.ray(px)
    pts = cam.centre + 600.0 * rays
    np.testing.assert_allclose(cam.project(pts), px, atol=1e-9)


def test_linear_model_agrees_at_target_and_errs_by_perspective() -> None:
    cam = CameraModel()
    assert cam.project_linear([cam.target])[0] == pytest.approx(cam.project([cam.target])[0])
    # 10 mm to the side and 10 mm nearer: the exact image is larger by about dz/p
    point = np.add(cam.target, (10.0, 0.0, -10.0))
    exact = cam.project(point)[0][0] - 159.5
    linear = cam.project_linear(point)[0][0] - 159.5
    dz = cam.p - cam.depth(point)[0]
    assert exact / linear == pytest.approx(cam.p / (cam.p - dz), rel=1e-9)
    assert abs(exact - linear) > 0.1


def test_points_behind_the_camera_are_nan() -> None:
    cam = CameraModel()
    out = cam.project([cam.centre - cam.forward])
    assert np.all(np.isnan(out))


def test_from_config_reads_values_and_reports_locations() -> None:
    text = "focal_length: 50\nextender: 5\nresolution: [640, 480]\nelevation: 20\n"
    cam = CameraModel.from_config(yamlio.loads(text, "cam.yaml"))
    assert (cam.q, cam.width, cam.height, cam.elevation_deg) == (55.0, 640, 480, 20.0)
    assert cam.p == pytest.approx(50 * 55 / 5)
    with pytest.raises(ConfigError, match=r"cam.yaml:2:1: unknown key 'focal'"):
        CameraModel.from_config(yamlio.loads("elevation: 30\nfocal: 75\n", "cam.yaml"))
    with pytest.raises(ConfigError, match=r"cam.yaml:1:\d+: 'resolution' must be a list of 2 numbers"):
        CameraModel.from_config(yamlio.loads("resolution: [320]\n", "cam.yaml"))
    with pytest.raises(ConfigError, match="elevation"):
        CameraModel.from_config({"elevation": 95})
    with pytest.raises(ConfigError, match="pixel_pitch"):
        CameraModel.from_config({"pixel_pitch": 0})
