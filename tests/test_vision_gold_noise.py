"""A gold pin under CCD noise and defocus (issue 17): the pin, its band and its tip are still seen.

Frames from the simulator's renderer with the trials' worst camera (read noise sigma 4,
defocus 1.5 px); the truth is the exact projection of the tip and of the pin's axis. Before
this, a gold pin over the lit face was lost in most frames of the sidestep's band, and
``find_pin`` ended the pin where a hole's lit chamfer beside it broke the bar test (its tip
tens of px too high: the advance's "frozen measurement").
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Fingertips, Lights, PinState, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import load_connector

LAYOUT = load_connector("configs/connectors/circular13.yaml")
CAMERA = CameraModel()
CONNECTOR = ConnectorState(LAYOUT, centre=(0.0, 12.0, 0.0), rotation_deg=0.0)
NOISY = {"read_noise": 4.0, "blur": 1.5}


def _height_for_row(foot: np.ndarray, row: float) -> float:
    lo, hi = 0.0, 30.0
    for _ in range(50):
        m = 0.5 * (lo + hi)
        if CAMERA.project([foot + np.array([0.0, m, 0.0])])[0][1] > row:
            lo = m
        else:
            hi = m
    return 0.5 * (lo + hi)


def _frames(n: int, finish: str, seed: int = 4):
    """Frames of a vertical pin whose tip is 30 px above the image of a hole: (image, tip world, tip image)."""
    rng = np.random.default_rng(seed)
    ren = Renderer(CAMERA, NOISY)
    holes = [h for h in LAYOUT.holes if h.number in (1, 3, 5, 7, 9, 11)]
    for i in range(n):
        h = holes[i % len(holes)]
        foot = CONNECTOR.to_world([[h.u, h.v]])[0]
        row = float(CAMERA.project([foot])[0][1]) - 30.0 + float(rng.uniform(-0.5, 0.5))
        tip = foot + np.array([float(rng.uniform(-0.05, 0.05)), _height_for_row(foot, row), 0.0])
        lights = Lights(front_level=float(rng.uniform(0.5, 1.0)), front_azimuth_deg=float(rng.uniform(-30, 30)))
        scene = Scene(connector=CONNECTOR, pin=PinState(tip=tuple(tip), diameter=0.64, length=25.0, finish=finish),
                      fingertips=Fingertips(centre=tuple(tip + np.array([0.0, 30.0, 0.0]))), lights=lights,
                      frame_number=i, noise_seed=11)
        yield ren.render(scene), tip, CAMERA.project([tip])[0]


@pytest.mark.parametrize("finish", ["gold", "silver"])
def test_the_sidesteps_band_sees_the_pin_over_the_lit_face(finish):
    errs = []
    n = 30
    for img, tip, t in _frames(n, finish):
        axis_x = float(CAMERA.project([tip + np.array([0.0, 0.6, 0.0])])[0][0])
        r = vision.measure_strip(img, vision.Strip(y=t[1] - 7.0, height=4.0, x0=0.0, x1=CAMERA.width - 1.0))
        if r.x_centroid is not None:
            errs.append(r.x_centroid - axis_x)
    assert len(errs) >= 0.85 * n  # was 0.38 of the frames for gold (accuracy_vision pin_noise)
    assert max(abs(e) for e in errs) < 1.6


def test_find_pin_follows_a_gold_pin_past_a_lit_chamfer_to_its_tip():
    ends = []
    for img, _tip, t in _frames(30, "gold", seed=5):
        obs = vision.find_pin(img, roi=vision.Window(t[0] - 12.0, 0.0, t[0] + 12.0, t[1] + 25.0))
        assert obs is not None
        ends.append(obs.tip[1] - t[1])
    # the visible end lies a few px above the rounded tip's point (its last rows fade into the
    # lit face); never at a crossing far above (was up to 88 px: accuracy_vision pin_noise)
    assert max(abs(e) for e in ends) < 9.0, ends
    assert abs(float(np.median(ends))) < 6.0


def test_noise_alone_or_a_pin_high_above_is_no_tip_in_the_strip():
    rng = np.random.default_rng(9)
    ren = Renderer(CAMERA, NOISY)
    ref = CONNECTOR.to_world([LAYOUT.reference_touch])[0]
    ref_img = CAMERA.project([ref])[0]
    false = 0
    for i in range(120):
        y = float(ref_img[1] - rng.uniform(5.0, 120.0))
        strip = vision.Strip(y=y, height=4.0, x0=10.0, x1=CAMERA.width - 11.0)
        scene = Scene(connector=CONNECTOR, lights=Lights(front_level=float(rng.uniform(0.25, 1.0))),
                      frame_number=i, noise_seed=12)
        if i % 2:
            foot = ref + np.array([rng.uniform(-6, 6), 0.0, 0.0])
            h = _height_for_row(foot, y - vision.MARGIN_ABOVE - 2.0) + float(rng.uniform(0.0, 10.0))
            tip = foot + np.array([0.0, h, 0.0])
            scene = replace(scene, pin=PinState(tip=tuple(tip), length=25.0, finish="gold" if i % 4 == 1 else "silver"))
        r = vision.measure_strip(ren.render(scene), strip)
        false += r.entered or r.tip_in
    assert false == 0
