"""A hole is numbered only when the numbering is proven (issue 17, section 1).

The frames that found the failure: a strong front light, a weak back light and a dim back
panel (the front-lit connector side is the brightest thing in view), CCD noise and blur, the
back-lit frame alone (``locate_holes`` with ``difference: false``). Before the fix
``analyse_backlit`` numbered 3 of these 40 frames wrongly and said ``ok=True`` (4-5 holes,
the registration mark not seen, a 4-point homography's residual of 0).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from pinsert.perception import vision
from pinsert.perception.connector import load_connector

optics = pytest.importorskip("pinsert.hal.sim.optics")
render = pytest.importorskip("pinsert.hal.sim.render")

ROOT = Path(__file__).resolve().parents[1]
CAM = optics.CameraModel()
LAYOUT = load_connector(ROOT / "configs" / "connectors" / "circular13.yaml")


def hard_frames(n: int, *, panel: float = 0.2, front: float = 0.9, back: float = 0.14, blur: float = 0.9,
                sigma: float = 3.0, seed: int = 5):
    """``n`` back-lit frames under the failing conditions, with each connector's true hole images."""
    ren = render.Renderer(CAM, {"noise": False, "panel": panel})
    rng = np.random.default_rng(seed)
    for i in range(n):
        con = render.ConnectorState(LAYOUT, centre=(rng.uniform(-1, 1), 12 + rng.uniform(-2, 2), rng.uniform(-1, 1)),
                                    rotation_deg=float(rng.uniform(-15, 15)))
        img = ren.render(render.Scene(connector=con, lights=render.Lights(front_level=front, back_on=True,
                                                                          back_level=back)))
        f = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur) if blur > 0 else img.astype(np.float32)
        f += np.random.default_rng(i).normal(0.0, sigma, img.shape).astype(np.float32)
        truth = {h.number: CAM.project(con.to_world([[h.u, h.v]]))[0] for h in LAYOUT.holes}
        yield np.clip(np.round(f), 0, 255).astype(np.uint8), truth


def misnumbered(a: vision.HoleAnalysis, truth: dict[int, np.ndarray]) -> list[int]:
    """Holes whose centroid lies nearer another hole's true image than its own."""
    return [k for k, p in a.found.items() if min(truth, key=lambda j: math.dist(p, truth[j])) != k]


def test_no_wrong_numbering_is_accepted_under_a_strong_front_light_and_a_dim_panel():
    """A back light this weak leaves the registration slot as bright as the face: never proven."""
    wrong, unproven, accepted = [], [], 0
    for i, (img, truth) in enumerate(hard_frames(40)):
        a = vision.analyse_backlit(img, LAYOUT)
        if not a.ok:
            assert a.reason and a.homography is None
            continue
        accepted += 1
        if misnumbered(a, truth):
            wrong.append((i, len(a.found), a.reason))
        if not (a.mark is not None and len(a.found) > 4 and a.residual_px <= 1.0):  # what ok=True means
            unproven.append((i, len(a.found), a.mark, a.residual_px))
    assert not wrong, f"accepted wrong numberings: {wrong}"
    assert not unproven, f"accepted without proof: {unproven}"


def test_the_face_is_found_behind_a_dim_panel():
    """The front-lit side is the brightest thing in view: the dark region is the panel and the face."""
    from pinsert.perception.vision.backlit import _find_face

    rng = np.random.default_rng(5)  # the connectors of hard_frames(seed=5)
    t = np.linspace(0.0, 2.0 * math.pi, 90)
    for img, truth in hard_frames(12, back=0.25):
        con = render.ConnectorState(LAYOUT, centre=(rng.uniform(-1, 1), 12 + rng.uniform(-2, 2), rng.uniform(-1, 1)),
                                    rotation_deg=float(rng.uniform(-15, 15)))
        rim = CAM.project(con.to_world(np.c_[12.5 * np.cos(t), 12.5 * np.sin(t)]))
        face = _find_face(img, 0, 0)
        assert not isinstance(face, str)
        w = face.window
        assert (w.x0, w.y0, w.x1, w.y1) == pytest.approx(
            (rim[:, 0].min(), rim[:, 1].min(), rim[:, 0].max(), rim[:, 1].max()), abs=2.0)
        a = vision.analyse_backlit(img, LAYOUT)
        assert a.ok, a.reason
        assert not misnumbered(a, truth) and a.mark is not None


def _hide(img: np.ndarray, a: vision.HoleAnalysis, keep: set[int], mark: bool) -> np.ndarray:
    """``img`` with every hole but ``keep`` (and the mark unless ``mark``) painted over with the face."""
    out = img.copy()
    spots = [p for k, p in a.predicted.items() if k not in keep] + ([] if mark else [a.mark])
    for x, y in spots:
        c, r = round(x), round(y)
        ring = np.concatenate([out[r - 8, c - 12:c + 13], out[r + 8, c - 12:c + 13]])
        cv2.ellipse(out, (c, r), (11, 6), 0, 0, 360, int(np.median(ring)), -1)
    return out


@pytest.mark.parametrize(("keep", "mark", "why"), [
    ({1, 2, 3, 5}, True, "4 holes matched"),
    ({1, 2, 3, 4, 5, 6}, False, "registration mark is not seen"),
])
def test_an_unproven_fit_says_why(keep, mark, why):
    """Four holes fit a homography exactly; without the mark a symmetric layout fits any rotation."""
    ren = render.Renderer(CAM)
    con = render.ConnectorState(LAYOUT, centre=(0.3, 11.5, -0.4), rotation_deg=6.0)
    img = ren.render(render.Scene(connector=con, lights=render.Lights(back_on=True), noise_seed=1))
    full = vision.analyse_backlit(img, LAYOUT)
    assert full.ok and full.mark is not None and len(full.found) == 13
    a = vision.analyse_backlit(_hide(img, full, keep, mark), LAYOUT)
    assert not a.ok and "numbering not proven" in a.reason and why in a.reason, a.reason
    assert a.homography is None and not a.found


def test_a_four_hole_numbering_cannot_be_asked_for():
    with pytest.raises(vision.VisionError):
        vision.analyse_backlit(np.zeros((10, 10), np.uint8), LAYOUT, min_holes=4)
