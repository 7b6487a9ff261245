"""The simulated camera's renderer: geometry, light, materials, occlusion, sensor, determinism."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import (
    ConnectorState,
    Fingertips,
    LedPinState,
    Lights,
    PinState,
    Renderer,
    Scene,
)
from pinsert.perception.connector import ConnectorLayout, load_connector

CONNECTORS = Path(__file__).resolve().parents[1] / "configs" / "connectors"
CAM = CameraModel()
BACK = Lights(back_on=True)
FRONT = Lights()


@pytest.fixture(scope="module")
def layout() -> ConnectorLayout:
    return load_connector(CONNECTORS / "circular13.yaml")


@pytest.fixture(scope="module")
def clean() -> Renderer:
    """A renderer without sensor noise (geometry tests)."""
    return Renderer(CAM, {"noise": False})


def _img(r: Renderer, scene: Scene) -> np.ndarray:
    return r.render(scene).astype(np.float64)


def _hole_centroid(diff: np.ndarray, col: float, row: float) -> tuple[float, float]:
    """Intensity centroid of ``diff`` in a window around (col, row)."""
    c0, r0 = round(col), round(row)
    win = diff[r0 - 6 : r0 + 7, c0 - 9 : c0 + 10].clip(min=0)
    ys, xs = np.mgrid[r0 - 6 : r0 + 7, c0 - 9 : c0 + 10]
    total = win.sum()
    return float((win * xs).sum() / total), float((win * ys).sum() / total)


def _hole_offsets(layout: ConnectorLayout, r: Renderer, depth_of_truth: float, n: int = 10) -> tuple[list, list]:
    """Back-lit minus front-lit hole centroids against the exact projection of each hole's centre
    ``depth_of_truth`` below the face: (distances, (dx, dy) from the face-plane centre)."""
    rng = np.random.default_rng(7)
    errors, offsets = [], []
    for _ in range(n):
        centre = (rng.uniform(-6, 6), 12.0 + rng.uniform(-2, 2), rng.uniform(-6, 6))
        state = ConnectorState(layout, centre, rng.uniform(-180, 180))
        diff = _img(r, Scene(connector=state, lights=BACK)) - _img(r, Scene(connector=state, lights=FRONT))
        for hole in layout.holes:
            face = state.hole_world(hole.number)
            col, row = CAM.project(face)[0]
            if not (12 <= col <= CAM.width - 13 and 9 <= row <= CAM.height - 10):
                continue
            tc, tr = CAM.project(face - np.array([0.0, depth_of_truth, 0.0]))[0]
            mc, mr = _hole_centroid(diff, col, row)
            errors.append(np.hypot(mc - tc, mr - tr))
            offsets.append((mc - col, mr - row))
    return errors, offsets


def test_an_opening_on_the_face_is_centred_on_the_face_plane_hole(layout: ConnectorLayout, clean: Renderer) -> None:
    """No chamfer, the opening at the face: the centroid within 0.1 px of the projected centre."""
    flat = dataclasses.replace(layout, chamfer=0.0, opening_depth=0.0)
    errors, _ = _hole_offsets(flat, clean, 0.0)
    assert len(errors) > 80  # holes all over the image
    assert max(errors) < 0.1


def test_a_lit_opening_below_the_face_is_its_exact_projection(layout: ConnectorLayout, clean: Renderer) -> None:
    """A contact cavity narrows the opening to 0.4 mm at the chamfer's bottom (0.2 mm down): seen
    whole through the chamfer, its centroid is the exact projection of the opening's centre."""
    narrow = dataclasses.replace(layout, opening_diameter=0.4)
    assert narrow.opening_depth == narrow.chamfer == 0.2
    errors, offsets = _hole_offsets(narrow, clean, 0.2)
    assert len(errors) > 80
    assert max(errors) < 0.1
    # ... about 9.6 px/mm x 0.2 mm below the face-plane hole centre
    assert all(abs(dx) < 0.05 and 1.7 < dy < 2.1 for dx, dy in offsets)


def test_the_near_wall_hides_part_of_a_wide_or_deep_opening(layout: ConnectorLayout, clean: Renderer) -> None:
    """The brief's hole (0.8 mm, 0.2 mm chamfer, the opening at its bottom): the chamfer's near
    wall hides the opening's near part, so the lit region is 1.6 px below the face-plane centre
    (the issue's independent rendering: 1.6 px). An opening 1 mm deep is out of direct view: the
    bore's far wall, lit through it, is what is seen."""
    _, offsets = _hole_offsets(layout, clean, 0.0, n=3)
    assert all(abs(dx) < 0.05 and 1.5 < dy < 1.7 for dx, dy in offsets)
    deep = dataclasses.replace(layout, opening_depth=1.0)
    _, offsets = _hole_offsets(deep, clean, 0.0, n=3)
    assert all(abs(dx) < 0.05 and 1.6 < dy < 1.9 for dx, dy in offsets)


def test_the_front_light_puts_a_crescent_on_the_chamfers_far_wall(layout: ConnectorLayout, clean: Renderer) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    off = _img(clean, Scene(connector=state, lights=FRONT))
    col, row = CAM.project(state.hole_world(1))[0]
    far = CAM.project(state.to_world([[0.0, 0.5]]))[0]  # the chamfer behind the hole's axis
    near = CAM.project(state.to_world([[0.0, -0.55]]))[0]
    face = off[round(row) + 12, round(col)]
    assert off[round(far[1]), round(far[0])] > 1.5 * face > 1.5 * off[round(near[1]), round(near[0])]


def test_back_light_shows_holes_and_mark_bright_through_a_dark_face(layout: ConnectorLayout, clean: Renderer) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    lit = _img(clean, Scene(connector=state, lights=BACK))
    off = _img(clean, Scene(connector=state, lights=FRONT))
    col, row = CAM.project(state.hole_world(1))[0]
    row += 1.6  # the lit opening, 0.2 mm below the face (test_the_near_wall_hides_part_of_a_wide_or_deep_opening)
    hole_lit, hole_off = lit[round(row), round(col)], off[round(row), round(col)]
    face = off[round(row) + 12, round(col)]  # a face point just in front of hole 1
    assert hole_lit > 200 > lit[round(row) + 12, round(col)] + 100  # bright hole in a dark face
    assert hole_off < face  # back light off: the hole is dark
    mc, mr = CAM.project(state.to_world(layout.mark))[0]
    assert lit[round(mr), round(mc)] > 200
    # the surroundings (the back light panel) are moderately bright, darker than the holes
    assert 80 < lit[3, 3] < hole_lit
    assert off[3, 3] < 30


def test_wire_occludes_its_hole(layout: ConnectorLayout, clean: Renderer) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    lit = _img(clean, Scene(connector=state, wires=[1], lights=BACK))
    col, row = CAM.project(state.hole_world(1))[0]
    assert lit[round(row), round(col)] < 60
    other_c, other_r = CAM.project(state.hole_world(5))[0]
    assert lit[round(other_r + 1.6), round(other_c)] > 200  # the lit opening, 1.6 px below the face
    with pytest.raises(ValueError, match="no such hole"):
        clean.render(Scene(connector=state, wires=[99]))


def _pin_column(img: np.ndarray, col: float) -> np.ndarray:
    return img[:, round(col)]


def _lower_end(profile: np.ndarray, background: float) -> float:
    """Row where the column profile falls to half between the pin and the background (last)."""
    level = profile.max()
    half = background + 0.5 * (level - background)
    rows = np.nonzero(profile > half)[0]
    i = rows.max()
    a, b = profile[i], profile[i + 1]
    return float(i + (a - half) / (a - b))


FROM_BELOW = Lights(front_elevation_deg=-60.0)
"""A front light from below the pin: its rounded tip faces the light, and is as bright as the body."""


def test_pin_lower_end_tracks_the_projected_tip(clean: Renderer) -> None:
    """A vertical pin's rendered lower end follows its projected tip to sub-pixel precision."""
    measured = []
    for k in range(12):
        tip = np.array([0.3, 10.0 - 0.013 * k, -2.0])  # steps of about 1/8 px
        img = _img(clean, Scene(pin=PinState(tip=tip, axis=(0, 1, 0), length=15.0), lights=FROM_BELOW))
        col, row = CAM.project(tip)[0]
        measured.append(_lower_end(_pin_column(img, col), img[5, 5]) - row)
    bias = np.mean(measured)
    assert abs(bias) < 1.0  # reported by benchmarks.bench_render
    assert np.std(measured) < 0.1  # the grey levels carry the sub-pixel position (steps are 1/8 px)


def test_rounded_tip_turns_away_from_a_light_above() -> None:
    """The cap's normals turn toward the tip (down): lit from 10 deg above, the cap's end is
    darker than the body (it was once rendered brighter, with the normals mirrored up)."""
    ren = Renderer(CAM, {"noise": False, "background": 0.0})
    tip = np.array([0.3, 10.0, -2.0])
    img = ren.render(Scene(pin=PinState(tip=tip, axis=(0, 1, 0), length=15.0), lights=FRONT)).astype(float)
    col, row = CAM.project(tip)[0]
    profile = img[:, round(col)]
    body = float(np.median(profile[round(row) - 20 : round(row) - 8]))
    end = round(row) - 1  # fully covered, within the cap
    assert profile[end] < 0.8 * body
    lit = ren.render(Scene(pin=PinState(tip=tip, axis=(0, 1, 0), length=15.0), lights=FROM_BELOW)).astype(float)
    assert lit[end, round(col)] > profile[end]


def test_pin_is_a_bright_vertical_bar_ending_at_the_tip(clean: Renderer) -> None:
    tip = np.array([0.0, 12.0, 0.0])
    img = _img(clean, Scene(pin=PinState(tip=tip, axis=(0, 1, 0), length=10.0), lights=FRONT))
    col, row = CAM.project(tip)[0]
    top = CAM.project(tip + np.array([0, 10, 0]))[0]
    bar = img[round(top[1]) + 5 : round(row) - 5, round(col)]
    assert bar.min() > 120  # bright all along
    assert img[round(row) + 4, round(col)] < 30  # nothing below the tip
    assert img[round(row) - 20, round(col) + 8] < 30  # narrow: dark beside it


def _pin_mean(r: Renderer, finish: str, axis: tuple[float, float, float] = (0, 1, 0), lights: Lights = FRONT) -> float:
    tip = np.array([0.0, 14.0, 0.0])
    img = _img(r, Scene(pin=PinState(tip=tip, axis=axis, length=20.0, finish=finish), lights=lights))
    bg = _img(r, Scene(lights=lights))
    return float((img - bg).clip(min=0).sum())


def test_gold_reflects_about_half_of_silver(clean: Renderer) -> None:
    silver, gold = _pin_mean(clean, "silver"), _pin_mean(clean, "gold")
    assert 0.35 < gold / silver < 0.65
    with pytest.raises(ValueError, match="finish"):
        _pin_mean(clean, "copper")


def test_highlight_depends_on_tilt_and_light_direction(clean: Renderer) -> None:
    """The specular stripe moves across the pin as the light swings sideways, and fades with tilt."""
    def stripe(lights: Lights, axis: tuple[float, float, float]) -> tuple[float, float]:
        tip = np.array([0.0, 14.0, 0.0])
        img = _img(clean, Scene(pin=PinState(tip=tip, axis=axis, length=20.0), lights=lights))
        col, row = CAM.project(tip + 8 * np.asarray(axis) / np.linalg.norm(axis))[0]
        line = img[round(row), round(col) - 8 : round(col) + 9]
        return float(np.argmax(line)) - 8, float(line.max())

    left, _ = stripe(Lights(front_azimuth_deg=-40.0), (0, 1, 0))
    right, _ = stripe(Lights(front_azimuth_deg=40.0), (0, 1, 0))
    assert right - left >= 2  # the stripe follows the light
    # light and camera both in front and above: the cylinder mirrors the light to the camera when
    # its axis is square to the half-way vector, i.e. with its top tilted about 20 deg away
    _, mirror = stripe(FRONT, (0, 0.94, 0.34))
    _, facing = stripe(FRONT, (0, 0.94, -0.34))
    assert mirror > facing + 40


def test_pin_in_front_occludes_the_connector_and_behind_is_hidden(layout: ConnectorLayout, clean: Renderer) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    base = _img(clean, Scene(connector=state, lights=FRONT))
    # in front of the body (nearer the camera than its front side at z = -12.5)
    front_tip = np.array([3.0, 9.5, -16.0])
    img = _img(clean, Scene(connector=state, pin=PinState(tip=front_tip, length=15.0), lights=FRONT))
    for height in (2.0, 7.0):  # over the image of the body's side, then of the face
        col, row = CAM.project(front_tip + np.array([0, height, 0]))[0]
        assert img[round(row), round(col)] > base[round(row), round(col)] + 60
    # behind the connector and below its face: hidden by the body
    back_tip = np.array([3.0, 2.0, 16.0])
    img = _img(clean, Scene(connector=state, pin=PinState(tip=back_tip, length=6.0), lights=FRONT))
    assert np.array_equal(img, base)
    # inserted into hole 1: the part below the face is inside the connector
    hole = state.hole_world(1)
    img = _img(clean, Scene(connector=state, pin=PinState(tip=hole - np.array([0, 5, 0]), length=25.0), lights=FRONT))
    col, row = CAM.project(hole - np.array([0, 2.0, 0]))[0]
    assert img[round(row), round(col)] == base[round(row), round(col)]
    col, row = CAM.project(hole + np.array([0, 5.0, 0]))[0]
    assert img[round(row), round(col)] > 120


def test_led_pin_shows_a_bright_blob_at_its_end(layout: ConnectorLayout, clean: Renderer) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    touch = state.to_world(layout.reference_touch)[0]
    grasp = Fingertips(centre=touch + np.array([0, 35, 0]))
    scene = Scene(connector=state, led_pin=LedPinState(tip=touch), fingertips=grasp, lights=FRONT)
    img = _img(clean, scene)
    col, row = CAM.project(touch)[0]
    assert img[round(row) - 3, round(col)] == 255  # the lit LED saturates
    assert img[round(row) + 4, round(col)] < 100  # the face below it
    dark = _img(clean, Scene(connector=state, led_pin=LedPinState(tip=touch, led_on=False), lights=FRONT))
    assert dark[round(row) - 3, round(col)] < 200


def test_lights_off_and_exposure_zero_give_black_frames(layout: ConnectorLayout) -> None:
    r = Renderer(CAM)
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    off = r.render(Scene(connector=state, lights=Lights(front_on=False, back_on=False)))
    assert off.mean() < 5
    zero = r.render(Scene(connector=state, lights=BACK, exposure=0.0))
    assert zero.mean() < 5


def test_light_levels_and_gradient_scale_the_image(layout: ConnectorLayout, clean: Renderer) -> None:
    full = _img(clean, Scene(lights=Lights(front_on=False, back_on=True, back_level=1.0)))
    quarter = _img(clean, Scene(lights=Lights(front_on=False, back_on=True, back_level=0.25)))
    black = 2.0  # black level
    ratio = (quarter[100:140, 140:180] - black).mean() / (full[100:140, 140:180] - black).mean()
    assert ratio == pytest.approx(0.25, abs=0.02)
    grad = _img(clean, Scene(lights=Lights(front_on=False, back_on=True), gradient=(1.0, 0.0)))
    left, right = grad[110:130, 2:6].mean() - black, grad[110:130, -6:-2].mean() - black
    assert right / left == pytest.approx(1.5 / 0.5, rel=0.1)  # +-50 % across the frame


def test_noise_is_one_to_two_grey_levels_and_deterministic(layout: ConnectorLayout) -> None:
    state = ConnectorState(layout, (0, 12, 0), 0.0)
    scene = Scene(connector=state, lights=BACK)
    a = Renderer(CAM, rng=np.random.default_rng(3))
    b = Renderer(CAM, rng=np.random.default_rng(3))
    frames_a = [a.render(scene) for _ in range(3)]
    frames_b = [b.render(scene) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(frames_a, frames_b, strict=True))
    assert not np.array_equal(frames_a[0], frames_a[1])  # noise differs frame to frame
    diff = frames_a[0].astype(float) - frames_a[1].astype(float)
    sigma = diff[:20, :60].std() / np.sqrt(2)  # the back light panel, about mid-grey
    assert 1.0 <= sigma <= 2.0
    # with a noise seed the frame depends only on (seed, frame number), not on call order
    seeded = [Scene(connector=state, lights=BACK, noise_seed=11, frame_number=n) for n in (1, 2)]
    x2, x1 = a.render(seeded[1]), a.render(seeded[0])
    assert np.array_equal(b.render(seeded[0]), x1) and np.array_equal(b.render(seeded[1]), x2)


def test_rect_connector_and_rotation_render(clean: Renderer) -> None:
    rect = load_connector(CONNECTORS / "rect2x6.yaml")
    state = ConnectorState(rect, (1.0, 12.0, -1.0), 20.0)
    img = _img(clean, Scene(connector=state, lights=BACK))
    for hole in rect.holes:
        col, row = CAM.project(state.hole_world(hole.number))[0]
        assert img[round(row + 1.6), round(col)] > 200  # the lit opening, 1.6 px below the face


def test_bad_render_config_is_a_located_config_error() -> None:
    with pytest.raises(ConfigError, match=r"r.yaml:2:1: unknown key 'nosie'.*did you mean 'noise'"):
        Renderer(CAM, yamlio.loads("supersample: 4\nnosie: false\n", "r.yaml"))
    with pytest.raises(ConfigError, match="'read_noise' must be >= 0"):
        Renderer(CAM, {"read_noise": -1})
    with pytest.raises(ConfigError, match="'supersample' must be"):
        Renderer(CAM, {"supersample": 0})
