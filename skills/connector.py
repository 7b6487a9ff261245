"""Steps 1 and 2 of the procedure: seat the connector, locate its holes under the back light."""

from __future__ import annotations

import enum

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
    """
    COMMANDS = frozenset({"light.back"})

    PARAMETERS = {
        "attempts": Param(int, 3, "frame pairs to try before failing", min=1),
        "min_found": Param(int, 5, "fewest holes that must be seen to fit the layout (4 fit any numbering)", min=5),
        "difference": Param(bool, True, "analyse back-lit minus front-lit (else the back-lit frame alone)"),
    }
    INPUT_PORTS = {
        "connector": port(str, "connector type name or layout file"),
        "previous": port(vision.HoleAnalysis, "an earlier analysis of this connector", required=False),
    }
    OUTPUT_PORTS = {"holes": port(vision.HoleAnalysis, "hole images, found and predicted")}

    class Phase(enum.Enum):
        """Which frame of the pair the skill waits for."""

        FRONT_LIT = "waiting for a front-lit frame"
        BACK_LIT = "waiting for a back-lit frame"

    def start(self) -> None:
        """Back light off; wait for a front-lit frame."""
        self._layout = resolve_connector(self.get_input("connector"))
        previous = self.optional_input("previous")
        self._prior = previous.homography if previous is not None and previous.ok else None
        self._tries = 0
        self._dark: np.ndarray | None = None
        self._begin_pair()

    def _begin_pair(self) -> None:
        if self.params["difference"]:
            self.c.back_light.set(False)
            # a frame exposed right after a switch may still show the light as it was (a repeat pair
            # after a failed analysis compared two back-lit frames: 'dark or flat'): one a period later
            self.want_frame_after(self.now() + 1.0 / self.c.camera.frame_rate)
            self.set_phase(self.Phase.FRONT_LIT, 2.0)
        else:
            self.c.back_light.set(True)
            self.want_frame_after()
            self.set_phase(self.Phase.BACK_LIT, 2.0)

    def on_front_lit(self) -> Status:
        """Keep the front-lit frame, switch the back light on."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        self._dark = frame.image
        self.c.back_light.set(True)
        self.want_frame_after(self.now() + 1.0 / self.c.camera.frame_rate)  # as after switching it off
        self.set_phase(self.Phase.BACK_LIT, 2.0)
        return Status.RUNNING

    def on_back_lit(self) -> Status:
        """Analyse the back-lit frame (minus the front-lit one); repeat until a good fit."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        self._tries += 1
        image = frame.image
        if self._dark is not None:
            image = np.clip(image.astype(np.int16) - self._dark.astype(np.int16), 0, 255).astype(np.uint8)
        analysis = vision.analyse_backlit(image, self._layout, prior=self._prior, min_holes=self.params["min_found"])
        self._analysis = analysis  # the skill's account (black box)
        enough = analysis.ok and len(analysis.found) >= self.params["min_found"]
        if enough:
            self.c.back_light.set(False)
            self.set_output("holes", analysis)
            self.feedback_message = (
                f"{len(analysis.found)} holes found, missing {list(analysis.missing)}, "
                f"rms {analysis.residual_px:.3f} px"
            )
            if self.journal is not None:
                self.journal.debug_frame("locate_holes", frame.image, holes=analysis)
            return Status.SUCCESS
        reason = analysis.reason or f"only {len(analysis.found)} holes found"
        if self._tries >= self.params["attempts"]:
            self.c.back_light.set(False)
            return self.fail(f"holes not located: {reason}")
        self._begin_pair()
        return Status.RUNNING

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


