"""pinsert.perception.vision against the simulated camera's ground truth (small versions of the benchmark).

The full-size figures come from ``python -m benchmarks.accuracy_vision``.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from pinsert.perception import geometry, vision
from pinsert.perception.connector import load_connector
from pinsert.perception.debugview import draw, save_png

optics = pytest.importorskip("pinsert.hal.sim.optics")
render = pytest.importorskip("pinsert.hal.sim.render")

ROOT = Path(__file__).resolve().parents[1]
CAM = optics.CameraModel()


@pytest.fixture(scope="module")
def ren():
    return render.Renderer(CAM)


def layout(name: str = "circular13"):
    return load_connector(ROOT / "configs" / "connectors" / f"{name}.yaml")


def random_connector(rng, lay):
    centre = (rng.uniform(-1, 1), 12.0 + rng.uniform(-2, 2), rng.uniform(-1, 1))
    return render.ConnectorState(lay, centre=centre, rotation_deg=float(rng.uniform(-15, 15)))


def backlit(ren, con, level, gradient, wires=(), frame=0):
    return ren.render(render.Scene(
        connector=con, wires=wires, lights=render.Lights(front_level=level, back_on=True, back_level=level),
        gradient=gradient, frame_number=frame, noise_seed=frame,
    ))


def teach_gains(con):
    """The image gains the LED teach measures (rows per mm down and toward the camera), from the exact camera."""
    led = con.to_world([con.layout.reference_touch])[0] + np.array([0.0, 0.8, 0.0])
    dy, dz = np.array([0.0, 0.5, 0.0]), np.array([0.0, 0.0, 0.5])
    rows = CAM.project(np.array([led - dy, led + dy, led - dz, led + dz]))[:, 1]
    return float(rows[0] - rows[1]), float(rows[2] - rows[3])


def truth(con):
    """Where each hole's light is seen: its face-plane centre's exact image, the lit opening's
    offset below it (``vision.opening_offset_px``: the hole's top hides part of the opening)."""
    lay = con.layout
    px = CAM.project(con.to_world([[h.u, h.v] for h in lay.holes]))
    px[:, 1] += vision.opening_offset_px(lay, *teach_gains(con))
    return {h.number: px[i] for i, h in enumerate(lay.holes)}


TIP_LIT = -60.0
"""Front light elevation (from below) under which a pin's rounded end faces the light: its
whole silhouette is visible, so estimates of the end can be compared with the true tip. Lit
from above (the cell's 10 deg), the end's last rows are dark; see
test_shoulder_does_not_move_with_the_background."""


def pin_frame(ren, con, tip, *, finish="silver", level=1.0, gradient=(0.0, 0.0), wires=(), frame=0, axis=(0, 1, 0),
              elevation=TIP_LIT):
    tip = np.asarray(tip, dtype=float)
    return ren.render(render.Scene(
        connector=con, wires=wires,
        pin=render.PinState(tip=tuple(tip), axis=axis, diameter=0.64, length=25.0, finish=finish),
        fingertips=render.Fingertips(centre=tuple(tip + np.array([0.0, 30.0, 0.0]))),
        lights=render.Lights(front_level=level, front_elevation_deg=elevation), gradient=gradient,
        frame_number=frame, noise_seed=1000 + frame,
    ))


# ------------------------------------------------------------------------------------------ back-lit


def test_holes_found_numbered_and_sub_pixel_over_the_lighting_range(ren):
    rng = np.random.default_rng(4)
    lay = layout()
    errors = []
    for i in range(24):
        con = random_connector(rng, lay)
        level = float(rng.uniform(0.25, 1.0))
        grad = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
        a = vision.analyse_backlit(backlit(ren, con, level, grad, frame=i), lay)
        assert a.ok, a.reason
        assert a.missing == () and len(a.found) == 13
        assert a.mark is not None
        t = truth(con)
        errors += [math.hypot(x - t[n][0], y - t[n][1]) for n, (x, y) in a.found.items()]
        # the window is the face's image
        w = a.window
        assert w is not None and w.contains(*t[1]) and 200 < w.width < 320 and 100 < w.height < 180
    assert max(errors) < 0.25
    assert np.percentile(errors, 99) <= 0.15


def test_occluded_holes_are_reported_missing_and_predicted(ren):
    rng = np.random.default_rng(5)
    lay = layout()
    pred_err = []
    for i in range(16):
        con = random_connector(rng, lay)
        wires = tuple(int(v) for v in rng.choice(lay.numbers, size=int(rng.integers(1, 5)), replace=False))
        a = vision.analyse_backlit(backlit(ren, con, float(rng.uniform(0.4, 1.0)), (0.2, -0.2), wires, i), lay)
        assert a.ok, a.reason
        assert set(wires) <= set(a.missing), "a plugged hole must be reported missing, not guessed"
        assert set(a.found) | set(a.missing) == set(lay.numbers)
        t = truth(con)
        for n in a.found:
            assert math.hypot(*(np.array(a.found[n]) - t[n])) < 0.3
        pred_err += [math.hypot(*(np.array(a.predicted[n]) - t[n])) for n in a.missing]
    assert np.percentile(pred_err, 95) <= 0.3


@pytest.mark.parametrize("name", ["circular7", "rect2x6"])
def test_other_layouts(ren, name):
    rng = np.random.default_rng(6)
    lay = layout(name)
    for i in range(4):
        con = random_connector(rng, lay)
        a = vision.analyse_backlit(backlit(ren, con, 0.8, (0.3, 0.0), frame=i), lay)
        assert a.ok, a.reason
        t = truth(con)
        assert a.missing == ()
        assert all(math.hypot(*(np.array(p) - t[n])) < 0.3 for n, p in a.found.items())


def test_frames_it_cannot_analyse_say_why(ren):
    lay = layout()
    black = np.full((244, 320), 2, np.uint8)
    a = vision.analyse_backlit(black, lay)
    assert not a.ok and "dark" in a.reason and a.homography is None
    empty = ren.render(render.Scene(lights=render.Lights(back_on=True)))
    a = vision.analyse_backlit(empty, lay)
    assert not a.ok and a.reason
    with pytest.raises(vision.VisionError, match="uint8"):
        vision.analyse_backlit(black.astype(np.float32), lay)


def test_expected_window_restricts_the_search(ren):
    lay = layout()
    con = render.ConnectorState(lay, centre=(0.3, 12.5, 0.2), rotation_deg=-7.0)
    img = backlit(ren, con, 0.9, (0.0, 0.0))
    full = vision.analyse_backlit(img, lay)
    part = vision.analyse_backlit(img, lay, expected=full.window)
    assert part.ok and part.found.keys() == full.found.keys()
    for n in full.found:
        assert part.found[n] == pytest.approx(full.found[n], abs=1e-6)
        assert part.predicted[n] == pytest.approx(full.predicted[n], abs=1e-6)


# ------------------------------------------------------------------------------------------ strips


def _height_for_row(foot, row):
    lo, hi = 0.0, 40.0
    for _ in range(50):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if CAM.project([foot + np.array([0, mid, 0])])[0][1] > row else (lo, mid)
    return (lo + hi) / 2


@pytest.mark.parametrize("finish", ["silver", "gold"])
def test_strip_entry_within_one_frame_of_the_truth(ren, finish):
    rng = np.random.default_rng(7 if finish == "silver" else 8)
    lay = layout()
    frame = 0
    for _run in range(6):
        con = random_connector(rng, lay)
        level = float(rng.uniform(0.25, 1.0))
        grad = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
        foot = con.to_world([lay.reference_touch])[0]
        ref_img = CAM.project([foot])[0]
        strip = vision.Strip(y=float(ref_img[1] - 30.0), x0=ref_img[0] - 140, x1=ref_img[0] + 140)
        step = float(rng.uniform(2.0, 10.0)) / CAM.frame_rate
        h = _height_for_row(foot, strip.y) + step * (5 + rng.random())
        true_k = det_k = None
        for k in range(12):
            tip = foot + np.array([0.0, h - k * step, 0.0])
            r = vision.measure_strip(pin_frame(ren, con, tip, finish=finish, level=level, gradient=grad, frame=frame),
                                     strip)
            frame += 1
            row = CAM.project([tip])[0][1]
            if true_k is None and row >= strip.y:
                true_k = k
            if det_k is None and r.entered:
                det_k = k
                assert r.present and r.x_centroid == pytest.approx(CAM.project([tip])[0][0], abs=0.3)
            if r.tip_y is not None:
                assert abs(r.tip_y - row) < 1.2
        assert true_k is not None and det_k is not None and abs(det_k - true_k) <= 1


def test_no_strip_detection_without_a_pin(ren):
    rng = np.random.default_rng(9)
    lay = layout()
    false = 0
    for i in range(240):
        if i % 40 == 0:
            con = random_connector(rng, lay)
            wires = tuple(int(v) for v in rng.choice(lay.numbers, size=3, replace=False))
            level = float(rng.uniform(0.25, 1.0))
            grad = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
        img = ren.render(render.Scene(connector=con, wires=wires, lights=render.Lights(front_level=level),
                                      gradient=grad, frame_number=i, noise_seed=5000 + i))
        strip = vision.Strip(y=float(rng.uniform(10, 200)), x0=10, x1=309)
        r = vision.measure_strip(img, strip)
        false += r.entered or r.tip_in or r.present
    assert false == 0


def test_strip_reading_of_a_pin_passing_through():
    img = np.full((244, 320), 40, np.uint8)
    img[:150, 100:107] = 200  # a bright 7 px bar ending at row 149 (edge at 149.5)
    r = vision.measure_strip(img, vision.Strip(y=60.0))
    assert r.present and r.entered and not r.tip_in and r.tip_y is None
    assert r.x_centroid == pytest.approx(103.0, abs=0.05)
    r = vision.measure_strip(img, vision.Strip(y=147.0))
    assert r.tip_in and r.tip_y == pytest.approx(149.5, abs=0.05)
    r = vision.measure_strip(img, vision.Strip(y=150.6))
    assert r.present and not r.entered and r.tip_y == pytest.approx(149.5, abs=0.05)
    r = vision.measure_strip(img, vision.Strip(y=170.0))
    assert not r.present
    # a step edge or a gradient is not a pin
    edge = np.tile(np.linspace(20, 220, 320).astype(np.uint8), (244, 1))
    edge[:, 160:] = 230
    assert not vision.measure_strip(edge, vision.Strip(y=100.0)).present


# ------------------------------------------------------------------------------------------ pin, LED, lighting


def test_find_pin_tip_centroid_and_lean(ren):
    lay = layout()
    con = render.ConnectorState(lay, centre=(0.0, 12.0, 0.0))
    foot = con.to_world([[2.0, 10.0]])[0]
    tip = foot + np.array([0.0, 4.0, 0.0])
    p = vision.find_pin(pin_frame(ren, con, tip))
    t = CAM.project([tip])[0]
    assert p is not None
    assert p.tip[0] == pytest.approx(t[0], abs=0.3) and p.tip[1] == pytest.approx(t[1], abs=1.0)
    assert abs(p.lean_deg) < 0.5 and p.contrast > 50 and 3 < p.width_px < 9
    lean = 10.0
    axis = (math.sin(math.radians(lean)), math.cos(math.radians(lean)), 0.0)
    p = vision.find_pin(pin_frame(ren, con, tip, axis=axis))
    assert p is not None and p.lean_deg == pytest.approx(-lean * 1.0, abs=1.5)  # tip left of the top
    assert vision.find_pin(ren.render(render.Scene(connector=con))) is None


@pytest.mark.parametrize("background", [10, 40, 120])
def test_shoulder_is_where_the_centre_line_falls_to_the_level(background):
    img = np.full((120, 200), background, np.uint8)
    img[:50, 100:107] = 200
    img[50, 100:107] = 150
    img[51, 100:107] = 80
    # 3 x 200 in the body, 3 x 150 then 3 x 80: 0.6 x 600 = 360 is crossed at 50 + 90 / 210
    assert vision.pin_shoulder(img, 103.0, 52.0) == pytest.approx(50.0 + 90.0 / 210.0, abs=1e-9)
    assert vision.pin_shoulder(img, 103.3, 52.0) == pytest.approx(50.0 + 90.0 / 210.0, abs=1e-9)
    # near the frame's top edge, with fewer body rows
    top = np.roll(img, -40, axis=0)
    assert vision.pin_shoulder(top, 103.0, 12.0) == pytest.approx(10.0 + 90.0 / 210.0, abs=1e-9)


def test_shoulder_is_none_without_a_pin_or_a_crossing():
    flat = np.full((120, 200), 60, np.uint8)
    assert vision.pin_shoulder(flat, 103.0, 52.0) is None
    bar = flat.copy()
    bar[:, 100:107] = 200  # the bar goes on: no shoulder within the rows searched
    assert vision.pin_shoulder(bar, 103.0, 52.0) is None
    assert vision.pin_shoulder(bar, 1.0, 52.0) is None  # too near the edge
    assert vision.pin_shoulder(bar, 103.0, 5.0) is None  # the body's rows are off the frame


@pytest.mark.parametrize("finish", ["silver", "gold"])
def test_shoulder_does_not_move_with_the_background(ren, finish):
    """Lit from above, a rounded tip's end fades into a lit face: the silhouette's end moves
    with the background, the shoulder does not (the same pin over the dark background above
    the reference and over the face above a hole)."""
    lay = layout()
    con = render.ConnectorState(lay, centre=(0.0, 12.0, 0.0))
    ends, shoulders = {}, {}
    for where, uv in (("dark", lay.reference_touch), ("face", [lay.holes[4].u, lay.holes[4].v])):
        foot = con.to_world([uv])[0]
        e, sh = [], []
        for k in range(8):
            target = CAM.project([foot])[0][1] - 30.0 + k / 8.0
            tip = foot + np.array([0.0, _height_for_row(foot, target), 0.0])
            row = CAM.project([tip])[0][1]
            img = pin_frame(ren, con, tip, finish=finish, frame=k, elevation=10.0)
            r = vision.measure_strip(img, vision.Strip(y=row - 4.0, height=8.0, x0=0.0, x1=319.0))
            assert r.tip_y is not None and r.x_centroid is not None
            s = vision.pin_shoulder(img, r.x_centroid, r.tip_y)
            assert s is not None
            e.append(r.tip_y - row)
            sh.append(s - row)
        ends[where], shoulders[where] = float(np.mean(e)), float(np.mean(sh))
    assert shoulders["dark"] < ends["dark"] - 0.2  # the shoulder is above the end
    assert abs(shoulders["face"] - shoulders["dark"]) < 0.1
    if finish == "gold":  # a dim end over the face: the silhouette's end moves up
        assert ends["dark"] - ends["face"] > 0.3


def test_find_led_bottom_is_the_reference_point(ren):
    lay = layout()
    rng = np.random.default_rng(10)
    for i in range(4):
        con = random_connector(rng, lay)
        tip = con.to_world([lay.reference_touch])[0]
        level = 1.0 if i % 2 else 0.35  # saturated, and not
        img = ren.render(render.Scene(connector=con, led_pin=render.LedPinState(tip=tuple(tip), led_level=level),
                                      lights=render.Lights(front_level=0.8), frame_number=i, noise_seed=i))
        led = vision.find_led(img)
        t = CAM.project([tip])[0]
        assert led is not None and led.centroid[1] < t[1] < led.bottom[1] < t[1] + 2.5
        # the contact point, with the vertical ratio measured from the back-lit face
        a = vision.analyse_backlit(backlit(ren, con, 1.0, (0.0, 0.0), frame=i), lay)
        ratio = geometry.vertical_ratio(a.homography, lay.reference_touch, CAM.principal_point)
        assert ratio == pytest.approx(math.cos(math.radians(30.0)), abs=0.02)
        # a clipped LED's edge is known to about half a pixel; dim it for better
        assert led.saturated == (level == 1.0)
        assert led.contact(ratio) == pytest.approx(tuple(t), abs=0.7 if led.saturated else 0.3)
    assert vision.find_led(ren.render(render.Scene(connector=con))) is None


def test_lighting_quality_suggests_an_exposure(ren):
    lay = layout()
    con = render.ConnectorState(lay)
    tip = con.to_world([[0.0, 11.0]])[0] + np.array([0.0, 3.0, 0.0])
    good = vision.lighting_quality(pin_frame(ren, con, tip, level=1.0))
    assert good.ok and not good.dark and good.suggested_gain == 1.0
    dim = vision.lighting_quality(pin_frame(ren, con, tip, level=0.12, finish="gold"))
    assert not dim.ok and dim.suggested_gain > 1.5
    black = vision.lighting_quality(np.full((244, 320), 2, np.uint8))
    assert black.dark and not black.ok and black.suggested_gain > 1
    sat = vision.lighting_quality(np.full((244, 320), 255, np.uint8))
    assert sat.saturated_fraction == 1.0 and not sat.ok and sat.suggested_gain < 1
    back = vision.lighting_quality(backlit(ren, con, 1.0, (0.0, 0.0)), backlit=True)
    assert back.ok and back.contrast > 50


def test_debug_picture(ren, tmp_path):
    lay = layout()
    con = render.ConnectorState(lay)
    img = backlit(ren, con, 1.0, (0.0, 0.0), wires=(3,))
    a = vision.analyse_backlit(img, lay)
    pic = draw(img, strips=[vision.Strip.around(a.window, 60.0)], holes=a.found, predicted=a.predicted,
               window=a.window, mark=a.mark, tip=(100.0, 50.0), centroid=100.0, reference=(160.0, 60.0),
               text="test", scale=2)
    assert pic.shape == (488, 640, 3) and pic.dtype == np.uint8
    assert (pic[..., 1] > pic[..., 0] + 50).any()  # green hole circles
    path = save_png(tmp_path / "sub" / "d.png", pic)
    back = cv2.imread(str(path))
    assert back is not None and back.shape == pic.shape


def test_a_prior_homography_numbers_the_holes_when_wires_hide_many():
    """Re-locating after wires went in: the earlier fit is where the matching starts."""
    from pinsert.hal.sim.optics import CameraModel
    from pinsert.hal.sim.render import ConnectorState, Lights, Renderer, Scene

    lay = load_connector("configs/connectors/circular13.yaml")
    cam = CameraModel()
    renderer = Renderer(cam, rng=np.random.default_rng(0))
    conn = ConnectorState(lay, centre=(0.4, 11.2, -0.6), rotation_deg=-9.0)
    lights = Lights(back_on=True, back_level=0.3, front_level=0.3)
    before = vision.analyse_backlit(renderer.render(Scene(connector=conn, lights=lights, noise_seed=1)), lay)
    assert before.ok
    wires = (3, 12, 8, 9)
    after = renderer.render(Scene(connector=conn, wires=wires, lights=lights, frame_number=2, noise_seed=2))
    a = vision.analyse_backlit(after, lay, prior=before.homography)
    assert a.ok, a.reason
    seen = truth(conn)
    assert all(math.dist(a.found[k], seen[k]) < 1.0 for k in a.found)  # numbered right
    assert all(math.dist(a.predicted[w], seen[w]) < 0.5 for w in wires)
