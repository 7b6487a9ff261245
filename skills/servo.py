"""The image servos of steps 7-9: down to strip 1, forward to strip 2, sideways over the hole.

Each servo works in pixels and in the robot's own coordinates, with the gains the cell measured
itself: strip 1 is a row above the taught reference, strip 2 the same height above the hole's
image (corrected for perspective from the face's homography alone).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from typing import Any

import numpy as np

from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import Frame
from pinsert.perception import geometry, vision
from pinsert.skills.base import CellSkill, port
from pinsert.skills.support import ImageServo, ServoSettings, ServoState
from pinsert.skills.types import Reference, ServoPoint

__all__ = ["AdvanceToStrip", "DescendToStrip", "SidestepToHole", "strip_target"]


# --------------------------------------------------------------------------------------
# servo skills (steps 7-9)
# --------------------------------------------------------------------------------------
def _tip_row(frame: Frame, column: float, half_width: float, max_row: float, target: float,
             near: float | None = None, strip_px: float = 4.0, band_px: float = 24.0,
             shoulder_offset: float | None = None) -> float | None:
    """The pin tip's image row near ``column`` (:func:`_tip_reading` without the strip's reading)."""
    return _tip_reading(frame, column, half_width, max_row, target, near, strip_px, band_px, shoulder_offset)[0]


def _tip_reading(frame: Frame, column: float, half_width: float, max_row: float, target: float,
                 near: float | None = None, strip_px: float = 4.0, band_px: float = 24.0,
                 shoulder_offset: float | None = None) -> tuple[float | None, vision.StripReading | None]:
    """The pin tip's image row near ``column``: coarse from the pin, fine from a strip at the target.

    Returns the row and the strip's reading (``None`` when the tip was too far from the
    target for the strip to be read).

    Far from the target the pin is found in a column band (:func:`vision.find_pin`): the
    rows down to ``max_row``, or only ``band_px`` either side of ``near`` (the last tip row)
    once the tip has been seen, which keeps a servo step cheap. Within ``strip_px`` of the
    target the row comes from the window strip itself (:func:`vision.measure_strip`), whose
    bar test compares each pixel with its two sides and so does not depend on what lies
    behind the tip (dark background or connector face). With ``shoulder_offset`` (the tip
    row minus the shoulder row, measured at strip 1 over a dark background) the fine row is
    the pin's shoulder (:func:`vision.pin_shoulder`) plus that offset: a rounded tip's last
    rows fade into a lit face, so where the silhouette ends depends on the background, but
    the shoulder does not.
    """
    h, w = frame.image.shape
    x0, x1 = max(0.0, column - half_width), min(w - 1.0, column + half_width)
    y0, y1 = 0.0, min(h - 1.0, max_row)
    if near is not None:
        y0, y1 = max(0.0, near - band_px), min(y1, near + band_px)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None, None
    obs = vision.find_pin(frame.image, roi=vision.Window(x0, y0, x1, y1))
    if obs is None and near is not None:
        obs = vision.find_pin(frame.image, roi=vision.Window(x0, 0.0, x1, min(h - 1.0, max_row)))
    if obs is None:
        return None, None
    coarse = float(obs.tip[1])
    if abs(coarse - target) > strip_px:
        return coarse, None
    strip = vision.Strip(y=target - strip_px, height=2 * strip_px, x0=x0, x1=x1)
    reading = vision.measure_strip(frame.image, strip)
    if shoulder_offset is not None:
        # The shoulder reads only the pin's own pixels: it needs the strip's reading only to
        # know roughly where the end is, and the coarse tip does when the strip test fails
        # (a bright hole rim beside a dim pin breaks its side comparison).
        if reading.tip_y is not None and reading.x_centroid is not None:
            x, end = reading.x_centroid, float(reading.tip_y)
        else:
            x, end = float(obs.tip[0]), coarse
        shoulder = vision.pin_shoulder(frame.image, x, end, below=6.0)
        if shoulder is not None:
            return shoulder + shoulder_offset, reading
    return (float(reading.tip_y) if reading.tip_y is not None else coarse), reading


def _shoulder_offset(frame: Frame, reading: vision.StripReading | None) -> float:
    """The tip row minus the shoulder row, from a strip's reading of ``frame`` (NaN when either is unknown)."""
    if reading is None or reading.tip_y is None or reading.x_centroid is None:
        return math.nan
    shoulder = vision.pin_shoulder(frame.image, reading.x_centroid, reading.tip_y)
    return math.nan if shoulder is None else float(reading.tip_y - shoulder)


SIDESTEP_BAND_PX = 4.0
"""Height of the band just above the tip in which the sidestep measures the pin's x centroid."""


SIDESTEP_GAP_PX = 3.0
"""Rows between the sidestep's band and the tip: the band lies on the pin's body, above the
rounded tip, whose last rows are dim under a light from above."""


def _band_lift(band: float, offset_px: float) -> float:
    """How much farther than the tip the band's centre lies from the face, as a ratio.

    A raised point's perspective shift grows with its height, and the band's centre lies
    ``band / 2 + SIDESTEP_GAP_PX`` rows above the tip, which is ``offset_px`` above the face.
    """
    return 1.0 + (band / 2.0 + SIDESTEP_GAP_PX) / offset_px if offset_px > 0 else 1.0


def _band_strip(tip_row: float, band: float, width: float) -> vision.Strip:
    """The sidestep's band: ``band`` rows ending :data:`SIDESTEP_GAP_PX` rows above the tip."""
    return vision.Strip(y=tip_row - band - SIDESTEP_GAP_PX, height=band, x0=0.0, x1=width - 1.0)


def _band_x(frame: Frame, tip_row: float, band: float) -> float | None:
    """The pin's x centroid in the sidestep's band above ``tip_row``."""
    reading = vision.measure_strip(frame.image, _band_strip(tip_row, band, float(frame.image.shape[1])))
    return None if reading.x_centroid is None else float(reading.x_centroid)


class _ServoSkill(CellSkill):
    """Runs one :class:`ImageServo` and reports where it ended."""

    OUTPUT_PORTS: dict[str, PortInformation] = {}
    servo: ImageServo

    class Phase(enum.Enum):
        """One phase, the servo; each skill names it in the tick log (``set_phase(..., text=)``)."""

        SERVOING = "servoing"

    def servo_settings(self, fast: float, creep: float, seek: float = 0.0, max_travel: float = 50.0) -> ServoSettings:
        p = self.params
        return ServoSettings(
            fast_speed=fast,
            creep_speed=creep,
            creep_px=p["creep_px"],
            seek_speed=seek,
            tolerance_px=p["tolerance_px"],
            max_travel=max_travel,
        )

    def on_servoing(self) -> Status:
        """Step the servo; SUCCESS/FAILURE when it ends. Any touch stops it at once.

        The pin is servoed in the air, above the face: a fingertip force means it met
        something it should not have (a tip not seen, a pin longer than allowed, a wire).
        """
        touch = float(self.options("servo_touch_force_n", 0.5))
        force = sum(f.latest().force for f in self.c.forces)
        if force >= touch:
            self.motion.stop_all()
            return self.fail(self.servo_failure(
                f"the pin touched something ({force:.2f} N) before reaching the target (tip not seen?)"))
        frame = self.fresh_frame()
        state = self.servo.step(self.now(), frame)
        if state is ServoState.DONE:
            return self.finished()
        if state is ServoState.FAILED:
            return self.fail(self.servo_failure(self.servo.reason))
        value = "-" if self.servo.last_value is None else f"{self.servo.last_value:.2f}"
        self.feedback_message = f"{state.value}: value {value} -> target {self.servo.target:.2f} px"
        return Status.RUNNING

    def start(self) -> None:
        """Tare the force sensors (the pin is in the air), then the subclass starts its servo."""
        for f in self.c.forces:
            f.tare()
        self.start_servo()

    def start_servo(self) -> None:
        raise NotImplementedError

    def servo_failure(self, reason: str) -> str:
        return reason

    def finished(self) -> Status:
        raise NotImplementedError

    def measurements(self) -> dict[str, Any]:
        """The servo's state: its last measured value and target (px), residual, frames used, corrections."""
        servo = getattr(self, "servo", None)
        if servo is None:
            return {}
        return {"servo_state": servo.state.value, "last_value_px": servo.last_value, "target_px": servo.target,
                "residual_px": servo.residual, "frames": servo.frames, "corrections": servo.corrections,
                "axis_start": servo.start_pos, "servo_reason": servo.reason}

    def _strip_at(self, row: float) -> dict[str, Any]:
        """Annotations: the 4 px strip centred on ``row``, the tip where the servo last saw it, the reference."""
        ref, col, servo = getattr(self, "_ref", None), getattr(self, "_col", None), getattr(self, "servo", None)
        out: dict[str, Any] = {"strips": [vision.Strip(y=row - 2.0, height=4.0, x0=0.0, x1=1e4)]}
        if ref is not None:
            out["reference"] = ref.image
        if col is not None and servo is not None and servo.last_value is not None:
            out["tip"] = (col, float(servo.last_value))
        return out

    def end_point(self, tip: tuple[float, float], target: tuple[float, float], residual: float,
                  shoulder_offset_px: float = math.nan, band_x_px: float = math.nan) -> ServoPoint:
        return ServoPoint(
            robot_y=self.c.robot.y.position(),
            wrist_x=self.c.wrist.x.position(),
            wrist_z=self.c.wrist.z.position(),
            tip=tip,
            target=target,
            residual_px=residual,
            shoulder_offset_px=shoulder_offset_px,
            band_x_px=band_x_px,
        )


_SERVO_PARAMS = {
    "creep_px": Param(float, 6.0, "creep within this many px of the target", min=0.0),
    "tolerance_px": Param(float, 0.12, "done when the residual at rest is within this, px", min=0.01),
    "window_px": Param(float, 12.0, "half-width of the image column band searched for the pin, px", min=5.0),
}


class DescendToStrip(_ServoSkill):
    """Servo down (-yw) until the pin's tip sits on strip 1, a known height above the face."""
    COMMANDS = frozenset({"forces", "robot.y"})

    PARAMETERS = {
        "seek_speed": Param(float, 12.0, "descent speed while the tip is not yet in view, mm/s", min=0.1),
        "fast_speed": Param(float, 12.0, "approach speed once the tip is seen, mm/s", min=0.1),
        "creep_speed": Param(float, 1.0, "speed in the last pixels, mm/s", min=0.01),
        **_SERVO_PARAMS,
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "pin_length_min": port(float, "shortest pin protrusion the job allows, mm", required=False, default=10.0),
        "pin_length_max": port(float, "longest pin protrusion the job allows, mm", required=False, default=40.0),
        "descent_dx": port(float, "sideways offset of the descent from the reference, mm", required=False,
                            default=0.0),
    }
    OUTPUT_PORTS = {"strip1": port(ServoPoint, "where the tip reached strip 1")}

    def start_servo(self) -> None:
        """Start seeking downward."""
        ref: Reference = self.get_input("reference")
        self._ref = ref
        travel = self.get_input("pin_length_max") - self.get_input("pin_length_min") + 8.0
        target = ref.strip1_row
        col = ref.image[0] + self.get_input("descent_dx") * ref.gains.right_px_per_mm
        self._col = col

        self._offsets: deque[float] = deque(maxlen=5)
        self._band_x: deque[float] = deque(maxlen=5)

        def measure(frame: Frame) -> float | None:
            row, reading = _tip_reading(frame, col, self.params["window_px"], target + 25, target,
                                        self.servo.last_value)
            if row is not None and abs(row - target) < 1.0:
                # over the dark background above the reference the tip's end is seen whole:
                # how far below the pin's shoulder it lies, for strip 2 over the lit face
                offset = _shoulder_offset(frame, reading)
                if math.isfinite(offset):
                    self._offsets.append(offset)
                # and where the sidestep's band sees the pin's x here, above the reference
                x = _band_x(frame, row, SIDESTEP_BAND_PX)
                if x is not None:
                    self._band_x.append(x)
            return row

        self.servo = ImageServo(
            self.c.robot.y,
            gain=-ref.gains.down_px_per_mm,
            measure=measure,
            target=target,
            settings=self.servo_settings(self.params["fast_speed"], self.params["creep_speed"],
                                         self.params["seek_speed"], travel),
            owner=self.motion,
            seek_direction=-1.0,
        )
        self.want_frame_after()
        self.set_phase(self.Phase.SERVOING, 20.0, text="descending to strip 1")

    def servo_failure(self, reason: str) -> str:
        """Why the servo failed, as the skill reports it."""
        return f"the tip never settled on strip 1: {reason}"

    def annotations(self) -> dict[str, Any]:
        """Strip 1, the tip as last seen, the reference."""
        ref = getattr(self, "_ref", None)
        return self._strip_at(ref.strip1_row) if ref is not None else {}

    def finished(self) -> Status:
        """Publish where the servo ended."""
        ref = self._ref
        tip = (self._col, float(self.servo.last_value or math.nan))
        offset = float(np.median(self._offsets)) if self._offsets else math.nan
        band_x = float(np.median(self._band_x)) if self._band_x else math.nan
        self.set_output("strip1", self.end_point(tip, (self._col, ref.strip1_row), self.servo.residual, offset,
                                                  band_x))
        self.feedback_message = f"tip on strip 1 (residual {self.servo.residual:+.3f} px)"
        if self.journal is not None:
            w = float(self.c.camera.resolution[0])
            strip = vision.Strip(y=ref.strip1_row - 2.0, height=4.0, x0=0.0, x1=w - 1)
            self.journal.debug_frame("strip1", self.c.camera.latest().image, tip=tip, strips=[strip],
                                     reference=ref.image)
        return Status.SUCCESS


def _hole_image(holes: vision.HoleAnalysis, hole: int) -> tuple[float, float]:
    if hole in holes.found:
        return holes.found[hole]
    if hole in holes.predicted:
        return holes.predicted[hole]
    raise KeyError(hole)


def strip_target(
    ref: Reference, holes: vision.HoleAnalysis, hole: int, image_size: tuple[int, int], perspective: str
) -> tuple[tuple[float, float], geometry.StripTarget]:
    """The hole's image and where the tip's image must be to be over it (strip 2).

    ``perspective``: ``"none"`` is the report's rule (strip 2 the same offset above the hole
    as strip 1 above the reference); ``"depth"`` scales the offset by the depth ratio the
    face homography gives; ``"full"`` also corrects the x alignment for the vertical's
    vanishing point, estimated from the homography with the principal point at the image
    centre. None of them needs a calibrated number.

    The hole's image is its face-plane centre's: the lit opening seen in the back-lit frame
    lies below the face, ``vision.opening_offset_px`` rows lower (from the layout and the image
    gains the LED teach measured).
    """
    hx, hy = _hole_image(holes, hole)
    if holes.layout is not None:
        hy -= vision.opening_offset_px(holes.layout, ref.gains.down_px_per_mm, ref.gains.forward_px_per_mm)
    if perspective == "none" or holes.homography is None:
        return (hx, hy), geometry.StripTarget(ref.strip_offset_px, 0.0, math.nan, math.nan)
    h = np.asarray(holes.homography, dtype=float)
    hinv = np.linalg.inv(h)
    ref_uv = geometry.apply_homography(hinv, [ref.image])[0]
    hole_uv = geometry.apply_homography(hinv, [(hx, hy)])[0]
    w, hh = image_size
    pp = ((w - 1) / 2.0, (hh - 1) / 2.0) if perspective == "full" else None
    return (hx, hy), geometry.strip_target(h, ref_uv, hole_uv, ref.strip_offset_px, principal_point=pp)


_PERSPECTIVE = Param(str, "full", "strip-2 rule: none (the report's), depth, or full perspective correction",
                     choices=("none", "depth", "full"))


class AdvanceToStrip(_ServoSkill):
    """Servo forward (-zw) until the tip sits on strip 2 above the target hole: the tip then has the hole's zw."""
    COMMANDS = frozenset({"forces", "wrist.z"})

    PARAMETERS = {
        "fast_speed": Param(float, 15.0, "wrist approach speed, mm/s", min=0.1),
        "creep_speed": Param(float, 1.0, "wrist speed in the last pixels, mm/s", min=0.01),
        "perspective": _PERSPECTIVE,
        "tip_feature": Param(str, "shoulder", "what strip 2 measures near the target: the pin's shoulder plus "
                             "the offset measured at strip 1 (shoulder), or the silhouette's end (end)",
                             choices=("shoulder", "end")),
        **_SERVO_PARAMS,
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "holes": port(vision.HoleAnalysis, "hole images"),
        "hole": port(int, "the target hole's number"),
        "strip1": port(ServoPoint, "where the tip reached strip 1", required=False),
    }
    OUTPUT_PORTS = {"strip2": port(ServoPoint, "where the tip reached strip 2")}

    def start_servo(self) -> None:
        """Start the forward servo."""
        ref: Reference = self.get_input("reference")
        holes: vision.HoleAnalysis = self.get_input("holes")
        hole = self.get_input("hole")
        try:
            (_, hy), st = strip_target(ref, holes, hole, self.c.camera.resolution, self.params["perspective"])
        except KeyError:
            self.failure_reason = f"hole {hole} is not in the connector's layout"
            return
        self._target = hy - st.offset_px
        self._ref = ref
        # the pin's column drifts a little as it comes forward; follow it from the last frame
        strip1 = self.optional_input("strip1")
        self._col = strip1.tip[0] if strip1 is not None else ref.image[0]
        offset = strip1.shoulder_offset_px if strip1 is not None else math.nan
        # the shoulder-to-tip distance is a length on the pin: its image scales as strip 2's
        # offset does with the depth at the hole
        scale = st.offset_px / ref.strip_offset_px if ref.strip_offset_px > 0 else 1.0
        shoulder = None
        if self.params["tip_feature"] == "shoulder" and math.isfinite(offset):
            shoulder = float(offset) * scale

        def measure(frame: Frame) -> float | None:
            return _tip_row(frame, self._col, self.params["window_px"], self._target + 25, self._target,
                            self.servo.last_value, shoulder_offset=shoulder)

        self.servo = ImageServo(
            self.c.wrist.z,
            gain=-ref.gains.forward_px_per_mm,
            measure=measure,
            target=self._target,
            settings=self.servo_settings(self.params["fast_speed"], self.params["creep_speed"], 0.0, 40.0),
            owner=self.motion,
        )
        self.want_frame_after()
        self.set_phase(self.Phase.SERVOING, 20.0, text=f"advancing to strip 2 of hole {hole}")

    def servo_failure(self, reason: str) -> str:
        """Why the servo failed, as the skill reports it."""
        return f"the tip never settled on strip 2: {reason}"

    def annotations(self) -> dict[str, Any]:
        """Strip 2 above the hole, the tip as last seen, the reference."""
        target = getattr(self, "_target", None)
        return self._strip_at(target) if target is not None else {}

    def finished(self) -> Status:
        """Publish where the servo ended."""
        tip = (self._col, float(self.servo.last_value or math.nan))
        self.set_output("strip2", self.end_point(tip, (math.nan, self._target), self.servo.residual))
        self.feedback_message = f"tip on strip 2 (residual {self.servo.residual:+.3f} px)"
        if self.journal is not None:
            w = float(self.c.camera.resolution[0])
            strip = vision.Strip(y=self._target - 2.0, height=4.0, x0=0.0, x1=w - 1)
            self.journal.debug_frame("strip2", self.c.camera.latest().image, tip=tip, strips=[strip])
        return Status.SUCCESS


class SidestepToHole(_ServoSkill):
    """Servo sideways (xw) until the pin's x centroid in strip 2 lines up with the hole's image x."""
    COMMANDS = frozenset({"forces", "wrist.x"})

    PARAMETERS = {
        "fast_speed": Param(float, 15.0, "wrist approach speed, mm/s", min=0.1),
        "creep_speed": Param(float, 1.0, "wrist speed in the last pixels, mm/s", min=0.01),
        "band_px": Param(float, SIDESTEP_BAND_PX, "height of the strip in which the x centroid is measured, px",
                         min=1.0),
        "perspective": _PERSPECTIVE,
        "x_bias": Param(str, "strip1", "the x centroid's shading bias: learned at strip 1 above the reference "
                        "(strip1), or not corrected (none)", choices=("strip1", "none")),
        **_SERVO_PARAMS,
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "holes": port(vision.HoleAnalysis, "hole images"),
        "hole": port(int, "the target hole's number"),
        "strip2": port(ServoPoint, "where the tip reached strip 2"),
        "strip1": port(ServoPoint, "where the tip reached strip 1 (for the x bias)", required=False),
    }
    OUTPUT_PORTS = {"aligned": port(ServoPoint, "where the pin ended, over the hole")}

    def start_servo(self) -> None:
        """Start the sideways servo."""
        ref: Reference = self.get_input("reference")
        holes: vision.HoleAnalysis = self.get_input("holes")
        hole = self.get_input("hole")
        strip2: ServoPoint = self.get_input("strip2")
        try:
            (hx, _), st = strip_target(ref, holes, hole, self.c.camera.resolution, self.params["perspective"])
        except KeyError:
            self.failure_reason = f"hole {hole} is not in the connector's layout"
            return
        tip_row = strip2.tip[1]
        band = self.params["band_px"]
        self.x_bias_px = self._x_bias(ref, holes, band) * (st.offset_px / ref.strip_offset_px)
        self._target = hx + st.x_shift_px * _band_lift(band, st.offset_px) + self.x_bias_px
        width = self.c.camera.resolution[0]
        self._strip = _band_strip(tip_row, band, float(width))
        self._tip_row = tip_row

        def measure(frame: Frame) -> float | None:
            reading = vision.measure_strip(frame.image, self._strip)
            return None if reading.x_centroid is None else float(reading.x_centroid)

        self.servo = ImageServo(
            self.c.wrist.x,
            gain=ref.gains.right_px_per_mm,
            measure=measure,
            target=self._target,
            settings=self.servo_settings(self.params["fast_speed"], self.params["creep_speed"], 0.0, 30.0),
            owner=self.motion,
        )
        self.want_frame_after()
        self.set_phase(self.Phase.SERVOING, 20.0, text=f"sidestepping to hole {hole}")

    def _x_bias(self, ref: Reference, holes: vision.HoleAnalysis, band: float) -> float:
        """How far the pin's x centroid lies from its axis's image, px, learned at strip 1 (0 if unknown).

        A side light brightens one flank of the pin, so the x centroid lies toward it (up to
        about 1 px at 30 deg). Above the reference the pin's axis is where the LED's axis was
        (the descent placed it there, compensating the grasp the beams measured), and the
        LED, a self-lit sphere, has no such bias: the difference is the pin's bias, the same
        above the hole (scaled with the depth). Only a descent straight above the reference
        gives it; beside wires (``descent_dx``) the pin's expected image is not known well
        enough.
        """
        strip1 = self.optional_input("strip1")
        if self.params["x_bias"] == "none" or strip1 is None or not math.isfinite(strip1.band_x_px):
            return 0.0
        if abs(strip1.tip[0] - ref.image[0]) > 0.25 or holes.homography is None:
            return 0.0
        h = np.asarray(holes.homography, dtype=float)
        ref_uv = geometry.apply_homography(np.linalg.inv(h), [ref.image])[0]
        w, hh = self.c.camera.resolution
        pp = ((w - 1) / 2.0, (hh - 1) / 2.0) if self.params["perspective"] == "full" else None
        st_ref = geometry.strip_target(h, ref_uv, ref_uv, ref.strip_offset_px, principal_point=pp)
        return float(strip1.band_x_px - (ref.image[0] + st_ref.x_shift_px * _band_lift(band, ref.strip_offset_px)))

    def servo_failure(self, reason: str) -> str:
        """Why the servo failed, as the skill reports it."""
        return f"the pin never lined up with the hole: {reason}"

    def annotations(self) -> dict[str, Any]:
        """The band the x centroid is measured in, the centroid as last seen, the reference."""
        out: dict[str, Any] = {}
        if getattr(self, "_strip", None) is not None:
            out["strips"] = [self._strip]
        servo = getattr(self, "servo", None)
        if servo is not None and servo.last_value is not None:
            out["centroid"] = float(servo.last_value)
        ref = getattr(self, "_ref", None)
        if ref is not None:
            out["reference"] = ref.image
        return out

    def finished(self) -> Status:
        """Publish where the servo ended."""
        tip = (float(self.servo.last_value or math.nan), self._tip_row)
        self.set_output("aligned", self.end_point(tip, (self._target, math.nan), self.servo.residual))
        self.feedback_message = f"over the hole (residual {self.servo.residual:+.3f} px)"
        if self.journal is not None:
            frame = self.c.camera.latest()
            self.journal.debug_frame("aligned", frame.image, tip=tip, strips=[self._strip])
        return Status.SUCCESS

