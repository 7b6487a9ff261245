"""The image-driven skills against the mocked HAL, with frames that follow the mocked motion.

The mock camera is scripted with a callable of time that renders (with the simulator's
renderer, a test-only helper here) a pin hanging from wherever the mocked robot and wrist
are at that moment. So the skills servo on real pixels, and the test checks the result
against the exact projection it used; the skills themselves never see it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from py_trees.common import Status

from pinsert.hal.interfaces import Vec3
from pinsert.hal.mock import preempt, setup_skill, tick_until_done
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Lights, PinState, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import load_connector
from pinsert.skills.connector import LocateHoles
from pinsert.skills.servo import AdvanceToStrip, DescendToStrip, SidestepToHole
from pinsert.skills.types import ImageGains, Reference, ServoPoint

LAYOUT = load_connector("configs/connectors/circular13.yaml")
CAMERA = CameraModel()
CONNECTOR = ConnectorState(LAYOUT, centre=(0.3, 12.4, -0.5), rotation_deg=7.0)
PROTRUSION = 22.0  # mm of pin below the platform centre
OFFSET = 0.8  # the pin's line is this far along +zw from the platform centre


class PinFollowsTheMock:
    """Camera script: renders the pin where the mocked axes put it at time t."""

    azimuth = 0.0  # the front light's azimuth, deg (a test may set it)

    def __init__(self, cell, *, pin: bool = True) -> None:
        self.cell = cell
        self.pin = pin
        self.renderer = Renderer(CAMERA, rng=np.random.default_rng(0))
        self.frame = 0

    def tip(self, t: float) -> np.ndarray:
        c = self.cell
        x = c.robot.x.position_at(t) + c.wrist.x.position_at(t)
        y = c.robot.y.position_at(t)
        z = c.robot.z.position_at(t) + c.wrist.z.position_at(t)
        return np.array([x, y - PROTRUSION, z + OFFSET])

    def __call__(self, t: float) -> np.ndarray:
        self.frame += 1
        pin = PinState(tip=self.tip(t), length=30.0) if self.pin else None
        lights = Lights(back_on=self.cell.back_light.is_on(), front_azimuth_deg=self.azimuth)
        scene = Scene(connector=CONNECTOR, pin=pin, lights=lights, frame_number=self.frame, noise_seed=1)
        return self.renderer.render(scene)


def _ref_world() -> np.ndarray:
    """The reference touch point on the face (world)."""
    return np.array([0.0, CONNECTOR.centre[1], 11.2])


def _gain(direction: np.ndarray, at: np.ndarray, axis: int) -> float:
    a = CAMERA.project(at[None])[0]
    b = CAMERA.project((at + direction)[None])[0]
    return float(b[axis] - a[axis])


def _reference() -> Reference:
    r = _ref_world()
    img = CAMERA.project(r[None])[0]
    above = r + np.array([0.0, 3.0, 0.0])
    gains = ImageGains(
        down_px_per_mm=-_gain(np.array([0.0, 1.0, 0.0]), above, 1),
        forward_px_per_mm=_gain(np.array([0.0, 0.0, -1.0]), above, 1),
        right_px_per_mm=_gain(np.array([1.0, 0.0, 0.0]), above, 0),
    )
    return Reference((float(img[0]), float(img[1])), float(r[0]), float(r[2]), 0.0, 30.0, gains, 0.0)


def _place_above_reference(cell, height: float) -> None:
    r = _ref_world()
    cell.robot.move_to(Vec3(r[0], r[1] + PROTRUSION + height, r[2] - OFFSET))
    cell.advance(2.0)


def _holes(cell) -> object:
    cell.camera.script(PinFollowsTheMock(cell, pin=False))
    cell.advance(0.1)
    skill = setup_skill(LocateHoles(), cell, inputs={"connector": "circular13"})
    result = tick_until_done(skill, cell, max_ticks=3000)
    assert result.status == Status.SUCCESS, skill.feedback_message
    return skill.get_last_output("holes")


# ----------------------------------------------------------------- locate holes
def test_locate_holes_finds_every_hole_with_the_back_light_and_turns_it_off(mock_cell):
    holes = _holes(mock_cell)
    assert sorted(holes.found) == list(LAYOUT.numbers)
    # the lit openings lie below the face: their light is seen vision.opening_offset_px rows lower
    led = CONNECTOR.to_world([LAYOUT.reference_touch])[0] + np.array([0.0, 0.8, 0.0])
    rows = CAMERA.project(led + np.array([[0, -0.5, 0], [0, 0.5, 0], [0, 0, -0.5], [0, 0, 0.5]]))[:, 1]
    shift = np.array([0.0, vision.opening_offset_px(LAYOUT, rows[0] - rows[1], rows[2] - rows[3])])
    truth = {h.number: CAMERA.project(CONNECTOR.to_world([[h.u, h.v]]))[0] + shift for h in LAYOUT.holes}
    worst = max(math.dist(holes.found[n], truth[n]) for n in truth)
    assert worst < 0.3
    mock_cell.back_light.assert_called("set", True)
    assert not mock_cell.back_light.is_on()


def test_locate_holes_fails_on_black_frames_and_leaves_the_back_light_off(mock_cell):
    mock_cell.camera.blank(0)
    mock_cell.advance(0.1)
    skill = setup_skill(LocateHoles(attempts=2), mock_cell, inputs={"connector": "circular13"})
    result = tick_until_done(skill, mock_cell, max_ticks=3000)
    assert result.status == Status.FAILURE
    assert "holes not located" in skill.feedback_message
    assert not mock_cell.back_light.is_on()


# ----------------------------------------------------------------- descend to strip 1
def _descend(mock_cell, **params):
    mock_cell.camera.script(PinFollowsTheMock(mock_cell))
    _place_above_reference(mock_cell, height=6.0)
    return setup_skill(DescendToStrip(**params), mock_cell,
                       inputs={"reference": _reference(), "pin_length_min": 10.0, "pin_length_max": 30.0})


def test_descend_puts_the_tip_on_strip_1(mock_cell):
    skill = _descend(mock_cell)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.SUCCESS, skill.feedback_message
    ref = _reference()
    tip_row = CAMERA.project(PinFollowsTheMock(mock_cell).tip(mock_cell.clock.now())[None])[0][1]
    # Lit from above, the rounded tip's last rows are dark: the end the strip sees lies 1-2 px
    # above the projected tip, so the true tip stops that much below strip 1 (a fixed point
    # of the pin is what the procedure needs; strip 2 measures the same point).
    assert ref.strip1_row + 0.5 <= tip_row <= ref.strip1_row + 2.5
    point = skill.get_last_output("strip1")
    assert point.residual_px == pytest.approx(0.0, abs=0.2)
    # and how far below the pin's shoulder that end lies, for strip 2
    assert 0.0 < point.shoulder_offset_px < 3.0


def test_descend_fails_when_the_pin_never_shows_and_stops(mock_cell):
    mock_cell.camera.script(PinFollowsTheMock(mock_cell, pin=False))
    _place_above_reference(mock_cell, height=6.0)
    skill = setup_skill(DescendToStrip(), mock_cell,
                        inputs={"reference": _reference(), "pin_length_min": 20.0, "pin_length_max": 22.0})
    result = tick_until_done(skill, mock_cell, max_ticks=40000)
    assert result.status == Status.FAILURE
    assert "never settled on strip 1" in skill.feedback_message
    mock_cell.robot.y.assert_stopped()
    mock_cell.advance(0.1)
    assert mock_cell.robot.y.state().value == "idle"


def test_descend_stops_at_once_when_the_pin_touches(mock_cell):
    skill = _descend(mock_cell)
    y = mock_cell.robot.y
    for f in mock_cell.forces:
        f.script(lambda t: 0.0 if t < 2.3 else 0.6)
    result = tick_until_done(skill, mock_cell, max_ticks=20000)
    assert result.status == Status.FAILURE
    assert "touched" in skill.feedback_message
    y.assert_stopped()


def test_descend_preempted_stops_the_robot(mock_cell):
    t = preempt(_descend(mock_cell), mock_cell, 0.2)
    mock_cell.robot.y.assert_stopped(since=t)


# ----------------------------------------------------------------- advance, sidestep
def _at_strip1(mock_cell):
    skill = _descend(mock_cell)
    assert tick_until_done(skill, mock_cell, max_ticks=20000).status == Status.SUCCESS
    return skill.get_last_output("strip1")


def _over_the_hole(mock_cell, hole, *, strip1_to_sidestep=False, **side_params):
    """Descend, advance and sidestep to ``hole``; the true tip minus the hole (world x, z), mm."""
    holes = _holes(mock_cell)
    strip1 = _at_strip1(mock_cell)
    assert math.isfinite(strip1.band_x_px)
    ref = _reference()
    adv = setup_skill(AdvanceToStrip(), mock_cell,
                      inputs={"reference": ref, "holes": holes, "hole": hole, "strip1": strip1})
    assert tick_until_done(adv, mock_cell, max_ticks=20000).status == Status.SUCCESS, adv.feedback_message
    strip2: ServoPoint = adv.get_last_output("strip2")
    inputs = {"reference": ref, "holes": holes, "hole": hole, "strip2": strip2}
    if strip1_to_sidestep:
        inputs["strip1"] = strip1
    side = setup_skill(SidestepToHole(**side_params), mock_cell, inputs=inputs)
    assert tick_until_done(side, mock_cell, max_ticks=20000).status == Status.SUCCESS, side.feedback_message
    tip = PinFollowsTheMock(mock_cell).tip(mock_cell.clock.now())
    h = LAYOUT.hole(hole)
    target = CONNECTOR.to_world([[h.u, h.v]])[0]
    return float(tip[0] - target[0]), float(tip[2] - target[2])


@pytest.mark.parametrize("hole", [1, 9])
def test_advance_and_sidestep_put_the_tip_over_the_hole(mock_cell, hole):
    dx, dz = _over_the_hole(mock_cell, hole)
    assert math.hypot(dx, dz) < 0.1  # mm, in the horizontal plane


@pytest.mark.parametrize("x_bias", ["strip1", "none"])
def test_sidestep_corrects_a_side_lights_x_bias_learned_at_strip_1(mock_cell, monkeypatch, x_bias):
    """Lit from 30 deg to the side, the pin's x centroid lies toward its lit flank (about
    0.1 mm here); the bias measured above the reference at strip 1 takes it out."""
    monkeypatch.setattr(PinFollowsTheMock, "azimuth", 30.0)
    dx, _ = _over_the_hole(mock_cell, 9, strip1_to_sidestep=True, x_bias=x_bias)
    if x_bias == "strip1":
        assert abs(dx) < 0.03
    else:
        assert abs(dx) > 0.05


def test_advance_preempted_stops_the_wrist(mock_cell):
    holes = _holes(mock_cell)
    strip1 = _at_strip1(mock_cell)
    adv = setup_skill(AdvanceToStrip(), mock_cell,
                      inputs={"reference": _reference(), "holes": holes, "hole": 9, "strip1": strip1})
    t = preempt(adv, mock_cell, 0.2)
    mock_cell.wrist.z.assert_stopped(since=t)


def test_advance_fails_for_a_hole_the_layout_lacks(mock_cell):
    holes = _holes(mock_cell)
    adv = setup_skill(AdvanceToStrip(), mock_cell, inputs={"reference": _reference(), "holes": holes, "hole": 99})
    result = tick_until_done(adv, mock_cell, max_ticks=100)
    assert result.status == Status.FAILURE
    assert "no" in adv.feedback_message and "99" in adv.feedback_message
