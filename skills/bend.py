"""A bent pin: its tip measured against its body before it goes near a hole, aimed or rejected (issue 17).

The beams measure the pin's body; a bent tip lies off that line. :class:`CheckBend` measures the
bend on strip 1 above the reference point and aims the tip when the hole can still take it;
beyond :func:`bend_tolerance` the tree rejects the pin (``reject_pin``, :mod:`pinsert.skills.pin`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from pinsert.bt.skill import Param, Status
from pinsert.hal.interfaces import MotionState
from pinsert.perception import vision
from pinsert.perception.connector import ConnectorLayout, find_connector
from pinsert.skills.base import CellSkill, port
from pinsert.skills.types import GraspInfo, Reference, ServoPoint

__all__ = ["BendMeasurement", "CheckBend", "bend_tolerance"]



# --------------------------------------------------------------------------------------
# 6a. a bent pin: the tip off the body's axis (the beams measure the body)
# --------------------------------------------------------------------------------------
def bend_tolerance(layout: ConnectorLayout, pin_diameter: float, compliance: float, servo_margin: float) -> float:
    """The largest bend a hole of ``layout`` still takes once the servo aims the pin's tip, mm.

    The tip goes in where the servo puts it; the body follows it ``bend`` mm off its line, and
    the hole must still capture the body: ``bend + servo_margin`` within the capture radius
    (half the hole, the chamfer, minus half the pin, plus the fingertips' compliance).
    """
    capture = layout.hole_diameter / 2.0 + layout.chamfer - pin_diameter / 2.0 + compliance
    return capture - servo_margin


@dataclass(frozen=True)
class BendMeasurement:
    """A pin's bend as :class:`CheckBend` measured it.

    Attributes:
        x_mm: The tip's offset from the body's axis along ``xw`` (from the image), mm.
        z_mm: The tip's offset along ``zw`` once vertical (from the touch and the image), mm.
        height_mm: The tip's height above the face at strip 1, from the touch, mm.
    """

    x_mm: float
    z_mm: float
    height_mm: float

    @property
    def magnitude(self) -> float:
        """How far the tip lies off the body's axis, mm."""
        return math.hypot(self.x_mm, self.z_mm)


def _column_centroid(image: npt.NDArray[np.generic], rows: tuple[int, int], col: float, half: int) -> float | None:
    """The background-subtracted intensity centroid of a vertical bar in ``rows`` near ``col``, px."""
    h, w = image.shape[:2]
    r0, r1 = max(0, rows[0]), min(h, rows[1])
    c0, c1 = max(0, round(col) - half), min(w, round(col) + half + 1)
    if r1 - r0 < 1 or c1 - c0 < 5:
        return None
    win = image[r0:r1, c0:c1].astype(np.float64)
    bg = np.minimum(win[:, :2].mean(axis=1), win[:, -2:].mean(axis=1))[:, None]
    weight = np.clip(win - bg, 0.0, None)
    total = float(weight.sum())
    if total <= 0.0:
        return None
    return float((weight.sum(axis=0) @ np.arange(c0, c1)) / total)


class CheckBend(CellSkill):
    """Measure how far the pin's tip lies off its body's axis; aim the tip, or fail with ``bent pin``.

    Run with the tip on strip 1 above reference point 1, before the pin goes near a hole. The
    beams measured the body's line; a bent pin's tip lies off it:

    - across the image (``xw``): the image shows it, the tip's column against the body's
      column well above the tip (``body_rows``), over the dark background above the reference;
    - along ``zw`` (toward the camera), which no image of a pin turning about ``xw`` shows
      across: the pin is lowered onto the face at the reference point (the face there is
      clear of every hole) until the fingertips feel it, giving the tip's true height at
      strip 1. Strip 1's row is ``image rows = down gain * height - forward gain * zw offset``
      from reference point 1, so with the height known the row gives the tip's ``zw`` offset.

    Within the tolerance (:func:`bend_tolerance`, from the layout's hole and chamfer, unless
    ``tolerance_mm`` is given) the wrist moves the tip over the reference point (by minus the
    bend) and the skill succeeds with ``aimed_grasp``: the grasp whose offset puts the tip, not
    the body, where the servo aims (``descend_to_strip`` must then servo strip 1 again). Beyond
    it the pin is lifted back to strip 1 and the skill fails with ``bent pin: ...``.
    """
    COMMANDS = frozenset({"forces", "robot.y", "wrist.x", "wrist.z"})

    EXPECTS_CONTACT = True
    """It touches the face on purpose: the contact guard lets it (:class:`pinsert.hal.safety.ContactGuard`)."""

    PARAMETERS = {
        "approach_speed": Param(float, 5.0, "descent speed down to near the face, mm/s (capped by the cell's "
                                "contact speed limit)", min=0.1),
        "touch_speed": Param(float, 0.5, "descent speed over the last of it, mm/s", min=0.01),
        "slow_mm": Param(float, 0.8, "descend slowly from this far above the face the strip puts it at, mm", min=0.1),
        "contact_force": Param(float, 0.3, "mean total fingertip force over 5 ms that means contact, N", min=0.05),
        "release_force": Param(float, 0.08, "after contact, back off until the force is below this, N", min=0.0),
        "backoff_speed": Param(float, 0.2, "speed of the back-off, mm/s", min=0.01),
        "max_force": Param(float, 3.0, "fail if the contact force exceeds this, N", min=0.1),
        "body_rows": Param(float, 16.0, "the body's column is measured in the 10 rows ending this many rows above "
                           "the tip (above a bent section up to about 1.6 mm long, at 9.6 px/mm), px", min=4.0),
        "window_px": Param(int, 9, "half width of the column window, px", min=4),
        "pin_diameter_mm": Param(float, 0.64, "the production pin's diameter, mm", min=0.01),
        "compliance_mm": Param(float, 0.05, "the fingertips' lateral compliance at the hole, mm", min=0.0),
        "servo_margin_mm": Param(float, 0.08, "the servo's own lateral error (p99 of the 2,000-trial campaign), mm",
                                 min=0.0),
        "zero_z_mm": Param(float, 0.25, "a straight pin's zw reading: the pin finder's tip row against the LED's "
                           "reference point (a rounded tip is read about 1.3 px above its end: 0.25 mm on the default "
                           "simulated cell, with straight pins); teach it with a straight master pin, mm"),
        "tolerance_mm": Param(float, -1.0, "the largest bend accepted, mm (negative: from the layout, "
                              "see bend_tolerance)"),
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "strip1": port(ServoPoint, "where the tip reached strip 1"),
        "grasp": port(GraspInfo, "the grasp the beams measured"),
        "connector": port(str, "connector type name or layout file (its holes and chamfer give the tolerance)"),
        "descent_dx": port(float, "sideways offset of the descent from the reference, mm", required=False,
                           default=0.0),
    }
    OUTPUT_PORTS = {
        "aimed_grasp": port(GraspInfo, "the grasp with the offset that puts the tip where the servo aims"),
        "bend_mm": port(float, "how far the tip lies off the body's axis, mm"),
    }

    class Phase(enum.Enum):
        """Look at the pin, touch the face, back off, then lift and aim the tip."""

        LOOKING = "looking at the tip and the body"
        SKIPPED = "not checked"
        APPROACHING = "approaching the face"
        TOUCHING = "touching the face"
        STOPPING = "stopping on contact"
        BACKING_OFF = "backing off"
        LIFTING = "lifting back to strip 1"

    def start(self) -> None:
        """Tare the gauges; look at the pin at rest on strip 1."""
        self._ref: Reference = self.get_input("reference")
        self._strip1: ServoPoint = self.get_input("strip1")
        layout = find_connector(self.get_input("connector"))
        tol = self.params["tolerance_mm"]
        self._tol = tol if tol >= 0.0 else bend_tolerance(layout, self.params["pin_diameter_mm"],
                                                          self.params["compliance_mm"], self.params["servo_margin_mm"])
        self._x_px = math.nan
        self._rejected: str | None = None
        if abs(float(self.get_input("descent_dx"))) > 0.01:
            # the descent is beside the reference (wires stand in front of it): the face under the
            # tip is not the reference point's, so it is not touched
            self.set_output("aimed_grasp", self.get_input("grasp"))
            self.set_output("bend_mm", math.nan)
            self.feedback_message = "not checked: the descent is beside the reference point"
            self.log.warning("%s: %s", self.name, self.feedback_message)
            self.set_phase(self.Phase.SKIPPED, 1.0)
            return
        for f in self.c.forces:
            f.tare()
        self.want_frame_after()
        self.set_phase(self.Phase.LOOKING, 2.0)

    def on_skipped(self) -> Status:
        """Not checked (see :meth:`start`)."""
        return Status.SUCCESS

    def _mean_force(self, seconds: float = 0.005) -> float:
        total = 0.0
        for f in self.c.forces:
            h = f.history(seconds)
            total += float(np.mean(h[:, 1])) if len(h) else f.latest().force
        return total

    def on_looking(self) -> Status:
        """The tip's column against the body's; then down toward the face."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        tip_row = self._strip1.tip[1]
        if not math.isfinite(tip_row):
            return self.fail("the tip's row on strip 1 is unknown")
        col = self._strip1.band_x_px if math.isfinite(self._strip1.band_x_px) else self._strip1.tip[0]
        half = self.params["window_px"]
        body_end = round(tip_row - self.params["body_rows"])
        tip = _column_centroid(frame.image, (round(tip_row) - 3, round(tip_row)), col, half)
        if tip is None:
            return self.fail(f"the pin's tip is not seen on strip 1 near column {col:.1f}, row {tip_row:.1f}")
        if body_end >= 4:
            body = _column_centroid(frame.image, (max(0, body_end - 10), body_end), col, half)
            if body is None:
                return self.fail(f"the pin's body is not seen above strip 1 near column {col:.1f}")
            self._x_px = tip - body
        else:
            # strip 1 lies too near the top of the image for the body's rows: the bend across the
            # image is not measured (the servo's sidestep still aims the tip section it sees)
            self._x_px = 0.0
            self.log.warning("%s: strip 1 at row %.1f: too near the image's top to see the body above a bent "
                             "tip; the bend across the image is not measured", self.name, tip_row)
        # the tip's row as the pin finder reads it (its line's end, from the rows' covered fraction): unlike
        # the strip's bar test it does not move with the tilt of a bent tip's rounded end
        h = frame.image.shape[0]
        obs = vision.find_pin(frame.image, roi=vision.Window(max(0.0, col - 14.0), 0.0, col + 14.0,
                                                             min(h - 1.0, self._ref.image[1] - 2.0)))
        if obs is None:
            return self.fail(f"the pin is not seen on strip 1 near column {col:.1f}")
        self._tip_row = float(obs.tip[1])
        ref = self._ref
        y = self.c.robot.y
        self._strip_y = y.position()
        nominal = ref.strip_offset_px / ref.gains.down_px_per_mm  # the tip's height of a straight pin
        self._slow_y = self._strip_y - max(nominal - self.params["slow_mm"], 0.0)
        self._lowest_y = self._strip_y - nominal - 2.0
        speed = min(self.params["approach_speed"], self.contact_speed_limit(ref=ref))
        self.motion.move_to(y, self._slow_y, speed)
        self.set_phase(self.Phase.APPROACHING, 10.0)
        return Status.RUNNING

    def _contact(self) -> bool:
        if self._mean_force() >= self.params["contact_force"]:
            self.c.robot.y.stop()
            self.set_phase(self.Phase.STOPPING, 2.0)
            return True
        return False

    def on_approaching(self) -> Status:
        """Down to near the face, then slowly on."""
        if self._contact():
            return Status.RUNNING
        y = self.c.robot.y
        if y.state() is MotionState.IDLE:
            speed = min(self.params["touch_speed"], self.contact_speed_limit(ref=self._ref))
            self.motion.move_to(y, self._lowest_y, speed)
            self.set_phase(self.Phase.TOUCHING, 10.0 + 3.0 / speed)
        return Status.RUNNING

    def on_touching(self) -> Status:
        """Slowly down until contact; fail at the end of the travel."""
        if self._contact():
            return Status.RUNNING
        if self.c.robot.y.state() is MotionState.IDLE:
            return self.fail("the pin never touched the face at the reference point")
        return Status.RUNNING

    def on_stopping(self) -> Status:
        """Once stopped on contact, back off until it just touches."""
        if self._mean_force(0.002) > self.params["max_force"]:
            return self.fail(f"contact force {self._mean_force(0.002):.2f} N above {self.params['max_force']} N")
        y = self.c.robot.y
        if y.state() is not MotionState.IDLE:
            return Status.RUNNING
        self.motion.move_to(y, y.position() + 0.2, self.params["backoff_speed"])
        self.set_phase(self.Phase.BACKING_OFF, 5.0)
        return Status.RUNNING

    def on_backing_off(self) -> Status:
        """Back off until the force is released: the contact height, the bend; then lift and aim."""
        y = self.c.robot.y
        released = self._mean_force(0.003) <= self.params["release_force"]
        if not released:
            if y.state() is MotionState.IDLE:
                return self.fail("the force never dropped while backing off the face")
            return Status.RUNNING
        y.stop()
        ref = self._ref
        height = self._strip_y - y.position()
        row_gap = ref.image[1] - self._tip_row  # rows the tip on strip 1 lies above reference point 1
        z = (row_gap - ref.gains.down_px_per_mm * height) / ref.gains.forward_px_per_mm - self.params["zero_z_mm"]
        x = self._x_px / ref.gains.right_px_per_mm
        self._bend = BendMeasurement(x, z, height)
        self.set_output("bend_mm", self._bend.magnitude)
        text = (f"tip {self._bend.magnitude:.3f} mm off the body's axis (x {x:+.3f}, z {z:+.3f} mm; "
                f"tolerance {self._tol:.3f} mm)")
        self.log.info("%s: %s", self.name, text)
        self.log.debug("%s: height %.4f mm, row gap %.3f px, gains down %.4f forward %.4f right %.4f px/mm", self.name,
                       height, row_gap, ref.gains.down_px_per_mm, ref.gains.forward_px_per_mm,
                       ref.gains.right_px_per_mm)
        wrist = self.c.wrist
        if self._bend.magnitude > self._tol:
            self._rejected = f"bent pin: {text}"
            self.motion.move_to(y, self._strip_y, self.params["approach_speed"])
        else:
            grasp: GraspInfo = self.get_input("grasp")
            self.set_output("aimed_grasp", replace(grasp, offset_mm=grasp.offset_mm + z))
            self.feedback_message = text
            self.motion.move_to(y, self._strip_y, self.params["approach_speed"])
            self.motion.move_to(wrist.x, wrist.x.position() - x)
            self.motion.move_to(wrist.z, wrist.z.position() - z)
        self.set_phase(self.Phase.LIFTING, 5.0)
        return Status.RUNNING

    def on_lifting(self) -> Status:
        """Back at strip 1's height (the tip over the reference point): succeed, or fail for a bent pin."""
        if not (self.robot_idle() and self.c.wrist.state() is MotionState.IDLE):
            return Status.RUNNING
        if self._rejected is not None:
            return self.fail(self._rejected)
        return Status.SUCCESS
