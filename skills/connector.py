"""Steps 1 and 2 of the procedure: seat the connector, locate its holes under the back light."""

from __future__ import annotations

import enum
import math

import numpy as np

from pinsert.base.errors import HalError
from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import FixtureState
from pinsert.perception import vision
from pinsert.perception.connector import ConnectorLayout, find_connector
from pinsert.skills.base import CellSkill, port

__all__ = ["LocateHoles", "PlaceConnector", "resolve_connector"]


def resolve_connector(name_or_path: str) -> ConnectorLayout:
    """The layout of a connector type or file (:func:`pinsert.perception.connector.find_connector`)."""
    return find_connector(name_or_path)


# --------------------------------------------------------------------------------------
# 1. place the connector
# --------------------------------------------------------------------------------------
class PlaceConnector(CellSkill):
    """Have the robot place a connector in its fixture and wait until it is seated."""
    COMMANDS = frozenset({"stations.fixture"})

    PARAMETERS = {"timeout_s": Param(float, 5.0, "how long seating may take, s", min=0.1)}
    INPUT_PORTS = {"connector": port(str, "connector type name or layout file")}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    class Phase(enum.Enum):
        """What the skill waits for."""

        LOADING = "loading"

    def start(self) -> None:
        """Ask the stations to load the connector."""
        self._layout = resolve_connector(self.get_input("connector"))
        self.c.stations.load_connector(self.get_input("connector"))
        self.set_phase(self.Phase.LOADING, self.params["timeout_s"])

    def on_loading(self) -> Status:
        """SUCCESS when the fixture reports the connector seated."""
        state = self.c.stations.fixture_state()
        if state is FixtureState.LOADED:
            return Status.SUCCESS
        if state is FixtureState.EMPTY and self.in_phase_for() > 0.5 * self.params["timeout_s"]:
            return self.fail("the fixture is still empty: no connector was placed")
        return Status.RUNNING


# --------------------------------------------------------------------------------------
# 2. locate the holes under the back light
# --------------------------------------------------------------------------------------
class LocateHoles(CellSkill):
    """Back light on: find the holes and the registration mark, fit the face's homography.

    The front light stays on (it always is), so a frame is taken with the back light off
    and one with it on, and the holes are found in their difference: what the front light
    adds to the holes' walls and chamfers cancels, and only the light through the holes
    remains. When an earlier analysis of the same connector is given (``previous``, e.g.
    from before wires hid some holes), its homography is where the matching starts.

    The light it needs is adjusted from what the difference shows
    (:func:`pinsert.perception.vision.backlit_signal`: the lit openings' contrast against
    the frame's noise), never from a setting: while that ratio is below ``target_snr`` the
    back light is raised (the signal grows with it, the read noise does not), and once it is
    at full, several frames of each kind are averaged (the noise falls with the square root
    of their number), up to ``max_frames``. A weak difference is brought up to the analysis'
    8-bit range (:func:`pinsert.perception.vision.stretched`). None of this relaxes what a
    numbering must show to be accepted (:func:`pinsert.perception.vision.analyse_backlit`).
    """
    COMMANDS = frozenset({"light.back"})

    PARAMETERS = {
        "attempts": Param(int, 3, "frame pairs analysed before failing (adjustments of the light not counted)",
                          min=1),
        "min_found": Param(int, 5, "fewest holes that must be seen to fit the layout (4 fit any numbering)", min=5),
        "difference": Param(bool, True, "analyse back-lit minus front-lit (else the back-lit frame alone)"),
        "target_snr": Param(float, 25.0, "lit openings' contrast over the noise the light is adjusted for "
                            "(0: no adjustment)", min=0.0),
        "max_frames": Param(int, 16, "most frames of each kind averaged when the signal is weak", min=1),
        "min_snr": Param(float, 5.0, "below this the openings are not told from the noise: the analysis is "
                         "not tried", min=0.0),
    }
    INPUT_PORTS = {
        "connector": port(str, "connector type name or layout file"),
        "previous": port(vision.HoleAnalysis, "an earlier analysis of this connector", required=False),
    }
    OUTPUT_PORTS = {"holes": port(vision.HoleAnalysis, "hole images, found and predicted")}

    MAX_ADJUSTMENTS = 6
    """Adjustments of the back light and of the frames averaged, at most, in one run of the skill."""

    class Phase(enum.Enum):
        """Which frames of the pair the skill waits for."""

        FRONT_LIT = "waiting for a front-lit frame"
        BACK_LIT = "waiting for a back-lit frame"

    def start(self) -> None:
        """Back light off; wait for a front-lit frame."""
        self._layout = resolve_connector(self.get_input("connector"))
        previous = self.optional_input("previous")
        self._prior = previous.homography if previous is not None and previous.ok else None
        self._tries = 0
        self._adjustments = 0
        self._frames = 1
        self._dark: np.ndarray | None = None
        self._sum: np.ndarray | None = None
        self._count = 0
        self._begin_pair()

    def _begin_pair(self) -> None:
        self._sum, self._count = None, 0
        timeout = 2.0 + self._frames / self.c.camera.frame_rate
        if self.params["difference"]:
            self.c.back_light.set(False)
            # a frame exposed right after a switch may still show the light as it was (a repeat pair
            # after a failed analysis compared two back-lit frames: 'dark or flat'): one a period later
            self.want_frame_after(self.now() + 1.0 / self.c.camera.frame_rate)
            self.set_phase(self.Phase.FRONT_LIT, timeout)
        else:
            self.c.back_light.set(True)
            self.want_frame_after()
            self.set_phase(self.Phase.BACK_LIT, timeout)

    def _accumulate(self, image: np.ndarray) -> bool:
        """Add a frame to the running sum; True when ``self._frames`` of them are in."""
        a = image.astype(np.float64)
        self._sum = a if self._sum is None else self._sum + a
        self._count += 1
        return self._count >= self._frames

    def on_front_lit(self) -> Status:
        """Keep the front-lit frames' mean, switch the back light on."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        if not self._accumulate(frame.image):
            return Status.RUNNING
        assert self._sum is not None
        self._dark = self._sum / self._count
        self._sum, self._count = None, 0
        self.c.back_light.set(True)
        self.want_frame_after(self.now() + 1.0 / self.c.camera.frame_rate)  # as after switching it off
        self.set_phase(self.Phase.BACK_LIT, 2.0 + self._frames / self.c.camera.frame_rate)
        return Status.RUNNING

    def on_back_lit(self) -> Status:
        """Analyse the back-lit frames (minus the front-lit ones); adjust the light, repeat until a good fit."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        if not self._accumulate(frame.image):
            return Status.RUNNING
        assert self._sum is not None
        lit = self._sum / self._count
        if self._dark is not None:
            lit = lit - self._dark
        signal = vision.backlit_signal(lit)  # before clipping: the noise is measured whole
        lit = np.clip(lit, 0.0, None)
        if self._adjust(signal):
            self._begin_pair()
            return Status.RUNNING
        self._tries += 1
        image = vision.stretched(lit, signal.contrast) if signal.snr >= self.params["min_snr"] else \
            np.clip(np.rint(lit), 0, 255).astype(np.uint8)
        analysis = vision.analyse_backlit(image, self._layout, prior=self._prior, min_holes=self.params["min_found"])
        self._analysis = analysis  # the skill's account (black box)
        enough = analysis.ok and len(analysis.found) >= self.params["min_found"]
        light = f"snr {signal.snr:.1f}, back light {self.c.back_light.level():.2f}, {self._frames} frame(s)"
        if enough:
            self.c.back_light.set(False)
            self.set_output("holes", analysis)
            self.feedback_message = (
                f"{len(analysis.found)} holes found, missing {list(analysis.missing)}, "
                f"rms {analysis.residual_px:.3f} px ({light})"
            )
            if self.journal is not None:
                self.journal.debug_frame("locate_holes", frame.image, holes=analysis)
            return Status.SUCCESS
        reason = analysis.reason or f"only {len(analysis.found)} holes found"
        if self._tries >= self.params["attempts"]:
            self.c.back_light.set(False)
            return self.fail(f"holes not located: {reason} ({light})")
        self._begin_pair()
        return Status.RUNNING

    def _adjust(self, signal: vision.BacklitSignal) -> bool:
        """Raise the back light, else average more frames, when the openings are weak against the noise.

        Returns whether anything was changed (then the frames are taken again).
        """
        target = self.params["target_snr"]
        if target <= 0 or signal.snr >= target or self._adjustments >= self.MAX_ADJUSTMENTS:
            return False
        need = target / max(signal.snr, 1.0)
        back = self.c.back_light
        level = back.level()
        if level < 0.99:
            new = min(1.0, max(level, 0.05) * max(need, 1.5))
            back.set(True, new)
            what = f"back light {level:.2f} -> {new:.2f}"
        elif self._frames < self.params["max_frames"]:
            frames = min(self.params["max_frames"], max(self._frames + 1, math.ceil(self._frames * need**2)))
            what = f"frames averaged {self._frames} -> {frames}"
            self._frames = frames
        else:
            return False
        self._adjustments += 1
        self.log.info("%s: openings' contrast %.1f over noise %.2f (snr %.1f < %.1f): %s", self.name,
                      signal.contrast, signal.noise, signal.snr, target, what)
        self.feedback_message = f"weak back-lit signal (snr {signal.snr:.1f}): {what}"
        return True

    def measurements(self) -> dict[str, object]:
        """Frame pairs analysed, and the last analysis: holes found and missing, why it failed, fit residual."""
        a = getattr(self, "_analysis", None)
        out: dict[str, object] = {"pairs_analysed": getattr(self, "_tries", 0),
                                  "frames_averaged": getattr(self, "_frames", 1)}
        if a is not None:
            out.update(found=sorted(a.found), missing=list(a.missing), analysis_ok=a.ok, analysis_reason=a.reason,
                       residual_px=a.residual_px, rotation_deg=a.rotation_deg)
        return out

    def annotations(self) -> dict[str, object]:
        """The last analysis: found holes, predicted ones, the window and the mark."""
        a = getattr(self, "_analysis", None)
        if a is None:
            return {}
        return {"holes": a.found, "predicted": {k: v for k, v in a.predicted.items() if k not in a.found},
                "window": a.window, "mark": a.mark}

    def terminate(self, new_status: Status) -> None:
        """The back light is on only while the holes are analysed."""
        super().terminate(new_status)
        if new_status is not Status.SUCCESS and self.cell is not None:
            try:
                self.c.back_light.set(False)
            except HalError as exc:
                self.log.warning("back light: %s", exc)


