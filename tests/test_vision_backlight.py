"""A weak back light (issue 17): the hole analysis measures the lit openings against the noise,
and ``locate_holes`` raises the back light, then averages frames, until they stand out.

The frames are rendered by the simulator's renderer with the level the back light is set to
(a real panel's light grows with its drive), CCD noise and defocus; the truth is the exact
projection of each hole's lit opening. A back light that gives nothing must still fail, loudly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from py_trees.common import Status

from pinsert.hal.mock import setup_skill, tick_until_done
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Lights, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import load_connector
from pinsert.skills.connector import LocateHoles

LAYOUT = load_connector("configs/connectors/circular13.yaml")
CAMERA = CameraModel()
CONNECTOR = ConnectorState(LAYOUT, centre=(-0.4, 11.3, 0.6), rotation_deg=-9.0)
NOISY = {"read_noise": 4.0, "blur": 1.2, "panel": 0.1}
"""The trials' worst camera (noise sigma 4, defocus 1.2 px) and a dim panel behind the connector."""


class WeakBackLight:
    """Camera script: the connector under a front light and a back light of the level it is set to.

    ``gain`` scales what the back light's drive gives (an ageing panel: 0.1 of its rating);
    ``fixed``, if set, is the back light's level whatever it is set to (a panel that cannot be
    raised).
    """

    def __init__(self, cell, *, gain: float = 1.0, fixed: float | None = None, front: float = 1.0) -> None:
        self.cell = cell
        self.gain = gain
        self.fixed = fixed
        self.front = front
        self.renderer = Renderer(CAMERA, NOISY, rng=np.random.default_rng(3))
        self.frame = 0

    def __call__(self, t: float) -> np.ndarray:
        self.frame += 1
        back = self.cell.back_light
        level = self.fixed if self.fixed is not None else back.level()
        lights = Lights(front_level=self.front, back_on=back.is_on(), back_level=min(1.0, self.gain * level))
        scene = Scene(connector=CONNECTOR, lights=lights, frame_number=self.frame, noise_seed=7)
        return self.renderer.render(scene)


def _truth() -> dict[int, np.ndarray]:
    led = CONNECTOR.to_world([LAYOUT.reference_touch])[0] + np.array([0.0, 0.8, 0.0])
    rows = CAMERA.project(led + np.array([[0, -0.5, 0], [0, 0.5, 0], [0, 0, -0.5], [0, 0, 0.5]]))[:, 1]
    shift = np.array([0.0, vision.opening_offset_px(LAYOUT, rows[0] - rows[1], rows[2] - rows[3])])
    return {h.number: CAMERA.project(CONNECTOR.to_world([[h.u, h.v]]))[0] + shift for h in LAYOUT.holes}


def _locate(cell, script: WeakBackLight, **params):
    cell.back_light.set(False, 0.08)  # set up weak: 8 % of the panel's drive (the trials' ratio 4 at a dim front)
    cell.camera.script(script)
    cell.advance(0.1)
    skill = setup_skill(LocateHoles(**params), cell, inputs={"connector": "circular13"})
    result = tick_until_done(skill, cell, max_ticks=20000)
    return skill, result


def test_a_weak_back_light_is_raised_until_the_openings_stand_out_of_the_noise(mock_cell):
    skill, result = _locate(mock_cell, WeakBackLight(mock_cell))
    assert result.status == Status.SUCCESS, skill.feedback_message
    holes = skill.get_last_output("holes")
    assert sorted(holes.found) == list(LAYOUT.numbers)
    assert mock_cell.back_light.level() > 0.5  # raised from 0.08
    truth = _truth()
    assert max(math.dist(holes.found[n], truth[n]) for n in truth) < 0.5
    assert not mock_cell.back_light.is_on()


def test_a_back_light_that_cannot_be_raised_gets_frames_averaged(mock_cell):
    # the panel gives 0.07 of its rating however it is driven: openings about as bright as the noise
    script = WeakBackLight(mock_cell, fixed=0.07)
    plain = _locate(mock_cell, script, target_snr=0.0, attempts=1)  # no adjustment: the analysis fails
    assert plain[1].status == Status.FAILURE
    skill, result = _locate(mock_cell, script)
    assert result.status == Status.SUCCESS, skill.feedback_message
    assert "frame(s)" in skill.feedback_message and "1 frame(s)" not in skill.feedback_message
    holes = skill.get_last_output("holes")
    truth = _truth()
    assert len(holes.found) >= 10
    assert max(math.dist(holes.found[n], truth[n]) for n in holes.found) < 0.8


def test_no_light_through_the_holes_still_fails_loudly(mock_cell):
    skill, result = _locate(mock_cell, WeakBackLight(mock_cell, fixed=0.0), attempts=2)
    assert result.status == Status.FAILURE
    assert "holes not located" in skill.feedback_message and "snr" in skill.feedback_message
    assert not mock_cell.back_light.is_on()


@pytest.mark.parametrize("back", [1.0, 0.25, 0.1])
def test_the_signal_measure_follows_the_back_light_not_a_setting(back):
    ren = Renderer(CAMERA, NOISY)
    on = ren.render(Scene(connector=CONNECTOR, lights=Lights(back_on=True, back_level=back), frame_number=1,
                          noise_seed=2))
    off = ren.render(Scene(connector=CONNECTOR, lights=Lights(), frame_number=2, noise_seed=2))
    diff = on.astype(np.float64) - off
    sig = vision.backlit_signal(diff)
    # the openings let through 0.95 of the back light: about 240 grey levels at full, less the blur
    assert 0.35 * 242 * back < sig.contrast < 1.1 * 242 * back + 3 * sig.noise
    assert 4.0 < sig.noise < 8.0  # two frames' noise of sigma 4
    noise_only = vision.backlit_signal(off.astype(np.float64) - ren.render(
        Scene(connector=CONNECTOR, lights=Lights(), frame_number=3, noise_seed=2)))
    assert noise_only.snr < 4.0 < sig.snr


def test_stretched_brings_weak_openings_up_and_leaves_strong_ones():
    a = np.zeros((20, 20))
    a[5:8, 5:8] = 10.25
    s = vision.stretched(a, 10.25)
    assert s.dtype == np.uint8 and s.max() == 160
    b = a * 20.0
    assert np.array_equal(vision.stretched(b, 205.0), np.rint(b).astype(np.uint8))
    with pytest.raises(vision.VisionError):
        vision.backlit_signal(np.zeros(5))
