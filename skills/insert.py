"""Step 10: down to the face, then slowly into the hole until the detent is felt."""

from __future__ import annotations

import enum
import math

import numpy as np

from pinsert.bt.skill import Param, Status
from pinsert.hal.interfaces import MotionState
from pinsert.hal.safety import CONTACT_THRESHOLD_N
from pinsert.perception import geometry, vision
from pinsert.skills.base import CellSkill, port
from pinsert.skills.types import Reference

HOLE_TOLERANCE_PX = 2.0
"""How far a hole (or the mark) may be seen from where the face's homography puts it, px."""


def hole_identity_problem(holes: vision.HoleAnalysis, hole: int, tol_px: float = HOLE_TOLERANCE_PX) -> str | None:
    """Why the hole about to be entered may not be the hole the job names (None: it is).

    Pixels only: the face's homography must keep the layout's handedness (a face seen from the
    camera's side never appears mirrored: ``u`` to the right and ``v``, away from the camera, up
    the image), the hole must be one the layout has, and the hole and the mark, where seen,
    must lie where the homography puts them.
    """
    if holes.homography is None or holes.layout is None:
        return "no hole numbering to check the hole against"
    if hole not in holes.layout.numbers:
        return f"connector {holes.layout.name} has no hole {hole}"
    h = np.asarray(holes.homography, dtype=float)
    p0, pu, pv = geometry.apply_homography(h, [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)])
    det = (pu[0] - p0[0]) * (pv[1] - p0[1]) - (pu[1] - p0[1]) * (pv[0] - p0[0])
    if det >= 0:
        return "the holes are seen mirrored against the layout: not the connector the job names"
    pred = holes.predicted.get(hole)
    seen = holes.found.get(hole)
    if pred is not None and seen is not None and math.dist(pred, seen) > tol_px:
        return f"hole {hole} seen {math.dist(pred, seen):.1f} px from where the numbering puts it"
    if holes.mark is not None:
        mark = geometry.apply_homography(h, [holes.layout.mark])[0]
        if math.dist(mark, holes.mark) > 2 * tol_px + max(holes.layout.mark_size) * 10.0:
            off = math.dist(mark, holes.mark)
            return f"the registration mark is seen {off:.1f} px from where the numbering puts it"
    return None

__all__ = ["InsertToDetent"]


# --------------------------------------------------------------------------------------
# 10. insert to the detent
# --------------------------------------------------------------------------------------
class InsertToDetent(CellSkill):
    """Servo down until the insertion detent is felt; stop well below the cell's force limit."""
    COMMANDS = frozenset({"forces", "robot.y"})

    EXPECTS_CONTACT = True
    """It touches on purpose: the contact guard lets it (:class:`pinsert.hal.safety.ContactGuard`)."""

    PARAMETERS = {
        "approach_speed": Param(float, 25.0, "speed down to just above the face, mm/s", min=0.1),
        "insert_speed": Param(float, 6.0, "speed from just above the face on, mm/s", min=0.05),
        "clearance_mm": Param(float, 0.8, "slow down this far above the face (height from strip 1), mm", min=0.0),
        "detent_min_n": Param(float, 1.5, "smallest peak that counts as a detent, N", min=0.1),
        "drop_fraction": Param(float, 0.3, "relative drop after the peak that means the detent, 0-1",
                               min=0.05, max=0.95),
        "stop_force_n": Param(float, 7.0, "stop and fail at this total force (below the cell limit), N", min=0.5),
        "max_depth_mm": Param(float, 12.0, "fail if no detent within this depth below the face, mm", min=0.5),
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "holes": port(vision.HoleAnalysis, "hole images (checked: still the hole the job names)", required=False),
        "hole": port(int, "the hole the job names", required=False),
    }
    OUTPUT_PORTS = {
        "peak_force": port(float, "peak insertion force, N"),
        "detent_depth": port(float, "depth below the face at which the detent was felt, mm"),
    }

    class Phase(enum.Enum):
        """Fast to just above the face, slowly in until the detent, stop."""

        APPROACHING = "approaching the face"
        INSERTING = "inserting"
        STOPPING = "stopping at the detent"

    def start(self) -> None:
        """Tare the sensors and start the approach."""
        ref: Reference = self.get_input("reference")
        holes, hole = self.optional_input("holes"), self.optional_input("hole")
        if holes is not None and hole is not None:
            problem = hole_identity_problem(holes, hole)
            if problem is not None:
                self.failure_reason = f"not inserting into hole {hole}: {problem}"
                return
        limit = float(self.options("force_limit_n", 10.0))
        if self.params["stop_force_n"] >= limit:
            self.failure_reason = (
                f"stop_force_n {self.params['stop_force_n']} N must be below the cell's force limit {limit} N"
            )
            return
        for f in self.c.forces:
            f.tare()
        y0 = self.c.robot.y.position()
        height = ref.strip_offset_px / ref.gains.down_px_per_mm  # the tip's height above the face, mm
        self._face_y = y0 - height
        self._slow_y = self._face_y + self.params["clearance_mm"]
        self._deepest_y = self._face_y - self.params["max_depth_mm"]
        self._peak = 0.0
        self._peak_y = math.nan
        self._last_t = self.now()
        # The approach expects no contact: it stops at the contact threshold, so it may go as fast as that
        # lets the cell stop (a pin that slipped lower meets the face early); the insertion stops at
        # stop_force_n with the force watchdog behind it, and goes no faster than the watchdog's trip allows.
        self._speed_cap = self.contact_speed_limit(ref=ref)
        approach_cap = self.contact_speed_limit(trip_n=CONTACT_THRESHOLD_N, ref=ref)
        self.motion.move_to(self.c.robot.y, self._slow_y, min(self.params["approach_speed"], approach_cap))
        self.set_phase(self.Phase.APPROACHING, 10.0)

    def _forces_since(self) -> float:
        """Largest total force in the samples since the last tick (both sensors)."""
        now = self.now()
        window = max(now - self._last_t, 0.0) + 1e-3
        self._last_t = now
        f1, f2 = self.c.forces[0], self.c.forces[1]
        h1 = f1.history(window)
        h2 = f2.history(window)
        if len(h1) == 0 or len(h2) == 0:
            return float(f1.latest().force + f2.latest().force)
        n = min(len(h1), len(h2))
        total = h1[-n:, 1] + h2[-n:, 1]
        return float(np.max(total))

    def measurements(self) -> dict[str, object]:
        """The face's height strip 1 gave, the peak force and where, the force now, the speed cap, the deepest y."""
        return {"face_y": getattr(self, "_face_y", None), "peak_force_n": getattr(self, "_peak", None),
                "peak_y": getattr(self, "_peak_y", None), "force_n": getattr(self, "_current", None),
                "speed_cap_mm_s": getattr(self, "_speed_cap", None), "deepest_y": getattr(self, "_deepest_y", None)}

    def step(self) -> Status:
        """Watch the force every tick (fail at ``stop_force_n``); then the phase's handler."""
        robot_y = self.c.robot.y
        force = self._forces_since()
        self._current = float(sum(f.latest().force for f in self.c.forces))
        if force > self._peak:
            self._peak = force
            self._peak_y = robot_y.position()
        if self.phase is self.Phase.APPROACHING and force >= CONTACT_THRESHOLD_N:
            robot_y.stop()
            return self.fail(f"contact ({force:.2f} N) {robot_y.position() - self._face_y:.2f} mm above where "
                             "strip 1 puts the face, during the approach: the tip is lower than strip 1 said "
                             "(did the pin slip in the grasp?)")
        if force >= self.params["stop_force_n"]:
            robot_y.stop()
            self.set_output("peak_force", self._peak)
            return self.fail(f"force {force:.2f} N reached without a detent: the pin met the face, not the hole")
        return super().step()

    def on_approaching(self) -> Status:
        """Once just above the face, go on at the insertion speed."""
        robot_y = self.c.robot.y
        if robot_y.state() is MotionState.IDLE:
            self.motion.move_to(robot_y, self._deepest_y, min(self.params["insert_speed"], self._speed_cap))
            self.set_phase(self.Phase.INSERTING, 20.0)
        return Status.RUNNING

    def on_inserting(self) -> Status:
        """Stop at the detent (a peak, then a drop); fail at the deepest point."""
        robot_y = self.c.robot.y
        dropped = self._current <= (1 - self.params["drop_fraction"]) * self._peak
        if self._peak >= self.params["detent_min_n"] and dropped:
            robot_y.stop()
            self.set_phase(self.Phase.STOPPING, 2.0)
            return Status.RUNNING
        if robot_y.state() is MotionState.IDLE:
            self.set_output("peak_force", self._peak)
            return self.fail(f"no detent within {self.params['max_depth_mm']} mm (peak {self._peak:.2f} N)")
        return Status.RUNNING

    def on_stopping(self) -> Status:
        """Publish the peak and the detent's depth once stopped."""
        if self.c.robot.y.state() is not MotionState.IDLE:
            return Status.RUNNING
        self.set_output("peak_force", self._peak)
        self.set_output("detent_depth", self._face_y - self._peak_y)
        self.feedback_message = f"detent at {self._face_y - self._peak_y:.2f} mm, peak {self._peak:.2f} N"
        if self.journal is not None:
            self.journal.note_peak(self._peak)
        return Status.SUCCESS
