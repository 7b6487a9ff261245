"""The pin in the fingers: pick and put back at the stations, the grasp from the beams, release (steps 4, 5).

The LED pin of the reference teach (step 3) is picked, measured and put back with the same skills.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import HalError
from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import GripperState, MotionState, Vec3
from pinsert.perception import geometry, vision
from pinsert.perception.connector import ConnectorLayout, find_connector
from pinsert.skills.base import CellSkill, port
from pinsert.skills.types import GraspInfo, Reference, ServoPoint

__all__ = ["AcquirePin", "CheckBend", "MeasureOrientation", "RejectPin", "ReleasePin", "ReturnPin", "bend_tolerance"]


# --------------------------------------------------------------------------------------
# pick and place at the stations
# --------------------------------------------------------------------------------------
class _StationMove(CellSkill):
    """Common moves: up to the safe height, across, down to a station, and back up.

    The platform and the wrist must be at rest before any phase goes on; every phase then
    walks the same plan (the moves, then the gripper's action, a settling tick and the lift).
    """

    class Phase(enum.Enum):
        """The plan's steps; ``MOVING`` shows its target in the tick log."""

        PREPARING = "preparing"
        MOVING = "moving to"
        CLOSE = "close"
        OPEN = "open"
        SETTLE = "settle"
        UP = "up"

    def _station(self, which: str) -> Vec3:
        poses = self.c.stations.poses()
        return poses.led_rest if which == "led" else poses.feeder

    def _plan(self, target: Vec3, gripper_action: str) -> None:
        """Up, across, down to the zone above the station at travel speed, the zone itself slowly.

        The station is a surface the cell knows of: its last ``safety.surface_zone_mm`` go no faster
        than the cell can stop before its force limit (:meth:`CellSkill.contact_speed_limit`).
        """
        poses = self.c.stations.poses()
        pos = self.c.robot.position()
        safe = max(poses.safe_height, target.y)
        zone = self.safety("surface_zone_mm", 5.0)
        above = Vec3(target.x, min(safe, target.y + zone), target.z)
        self._moves: list[tuple[Vec3, float | None]] = [
            (Vec3(pos.x, safe, pos.z), None),
            (Vec3(target.x, safe, target.z), None),
            (above, None),
            (target, self.contact_speed_limit()),
        ]
        self._after = [gripper_action, "settle", "up"]
        self._safe = safe
        self._target = target

    def _step_moves(self) -> Status | None:
        """Walk the planned moves; return SUCCESS when done, None while busy."""
        robot = self.c.robot
        if robot.state() is MotionState.FAULT:
            raise HalError("robot", "faulted")
        if robot.state() is not MotionState.IDLE:
            return None
        if self.c.gripper.state() is GripperState.MOVING:
            return None
        if self._moves:
            nxt, speed = self._moves.pop(0)
            here = robot.position()
            if speed is not None and max(abs(here.x - nxt.x), abs(here.z - nxt.z)) <= 1e-3:
                if abs(here.y - nxt.y) > 1e-3:
                    self.motion.move_to(robot.y, nxt.y, speed)  # the zone above the station, slowly
            elif max(abs(here.x - nxt.x), abs(here.y - nxt.y), abs(here.z - nxt.z)) > 1e-3:
                robot.move_to(nxt)
                for ax in (robot.x, robot.y, robot.z):
                    self.motion.started(ax)
            self.set_phase(self.Phase.MOVING, 10.0, text=f"moving to {nxt.x:.1f}, {nxt.y:.1f}, {nxt.z:.1f}")
            return None
        if self._after:
            action = self._after.pop(0)
            if action == "close":
                self.c.gripper.close_fingers()
            elif action == "open":
                self.c.gripper.open()
            elif action == "up":
                robot.move_to(Vec3(self._target.x, self._safe, self._target.z))
                for ax in (robot.x, robot.y, robot.z):
                    self.motion.started(ax)
            self.set_phase(self.Phase(action), 5.0)
            return None
        return Status.SUCCESS

    def step(self) -> Status:
        """Nothing goes on while the platform or the wrist is moving; then the phase's handler."""
        if not self._wrist_at_rest():
            return self.wait_until(self._wrist_at_rest)
        return super().step()

    def _wrist_at_rest(self) -> bool:
        return self.c.platform.axis.state() is MotionState.IDLE and self.c.wrist.state() is MotionState.IDLE

    def _busy(self) -> bool:
        """The robot moving (not at rest, not faulted) or the fingers moving: :meth:`_step_moves` waits."""
        return (self.c.robot.state() not in (MotionState.IDLE, MotionState.FAULT)
                or self.c.gripper.state() is GripperState.MOVING)

    def _walk(self) -> Status:
        """The next step of the plan; :meth:`arrived` once it is done."""
        if self._busy():
            return self.wait_until(lambda: not self._busy())
        done = self._step_moves()
        return Status.RUNNING if done is None else self.arrived()

    on_preparing = on_moving = on_close = on_open = on_settle = on_up = _walk

    def arrived(self) -> Status:
        """The plan is done (override to check its outcome)."""
        return Status.SUCCESS


class AcquirePin(_StationMove):
    """Grasp a pin: the LED pin from its rest, or a production pin from the feeder."""
    COMMANDS = frozenset({"gripper", "platform", "robot.x", "robot.y", "robot.z", "stations.feeder",
                          "wrist.x", "wrist.z"})

    PARAMETERS = {
        "which": Param(str, "production", "which pin", choices=("production", "led")),
        "platform_speed": Param(float, 360.0, "platform turn speed to its start angle, deg/s", min=1.0),
    }
    INPUT_PORTS = {"pin_type": port(str, "pin type to ask the feeder for", required=False, default="default")}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Open the fingers, turn the platform to its start angle and plan the pick."""
        which = self.params["which"]
        if which == "production":
            self.c.stations.present_pin(self.get_input("pin_type"))
        self.c.gripper.open()
        self.motion.move_to(self.c.platform.axis, 0.0, self.params["platform_speed"])
        self.c.wrist.x.move_to(0.0)
        self.c.wrist.z.move_to(0.0)
        self.motion.started(self.c.wrist.x)
        self.motion.started(self.c.wrist.z)
        self._plan(self._station(which), "close")
        self.set_phase(self.Phase.PREPARING, 5.0)

    def on_preparing(self) -> Status:
        """A production pin: wait until the feeder presents it, then start the plan."""
        if self.params["which"] == "production" and not self.c.stations.pin_ready():
            return Status.RUNNING
        return self._walk()

    def arrived(self) -> Status:
        """Grasped and lifted: the fingers must be closed."""
        if self.c.gripper.state() is not GripperState.CLOSED:
            return self.fail("the fingers did not close")
        self.c.platform.zero()
        return Status.SUCCESS


class ReturnPin(_StationMove):
    """Put the held pin back: the LED pin on its rest, a production pin into the feeder's reject."""
    COMMANDS = frozenset({"gripper", "platform", "robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"})

    PARAMETERS = {"which": Param(str, "led", "which pin", choices=("production", "led"))}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Turn the pin back to its fed orientation, centre the wrist, plan the move to the station."""
        self.motion.move_to(self.c.platform.axis, 0.0)
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        self._plan(self._station(self.params["which"]), "open")
        self.set_phase(self.Phase.PREPARING, 5.0)


class RejectPin(_StationMove):
    """Drop the held production pin into the feeder's reject bin (a bent pin: a defect of that pin).

    The bin lies ``bin_dx`` mm along ``xw`` from the feeder; the fingers open ``drop_height``
    mm above the feeder's height, and the pin falls out of them. A rejected pin never goes
    back into the feeder, so the next one acquired is another pin.
    """
    COMMANDS = frozenset({"gripper", "platform", "robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"})

    PARAMETERS = {
        "bin_dx": Param(float, 40.0, "the reject bin's offset from the feeder along xw, mm"),
        "drop_height": Param(float, 5.0, "open the fingers this far above the feeder's height, mm", min=0.0),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Turn the pin back to its fed orientation, centre the wrist, plan the move over the bin."""
        self.motion.move_to(self.c.platform.axis, 0.0)
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        feeder = self.c.stations.poses().feeder
        self._plan(Vec3(feeder.x + self.params["bin_dx"], feeder.y + self.params["drop_height"], feeder.z), "open")
        self.set_phase(self.Phase.PREPARING, 5.0)

    def arrived(self) -> Status:
        """Let go over the bin: the fingers must be open."""
        if self.c.gripper.state() is not GripperState.OPEN:
            return self.fail("the fingers did not open over the reject bin")
        self.feedback_message = "pin dropped into the reject bin"
        return Status.SUCCESS


# --------------------------------------------------------------------------------------
# 5. measure the grasp with the beams, turn the pin vertical
# --------------------------------------------------------------------------------------
class MeasureOrientation(CellSkill):
    """Turn the platform through the beams, compute the pin's grasp angle and offset, turn it vertical."""
    COMMANDS = frozenset({"platform"})

    PARAMETERS = {
        "which": Param(str, "production", "which pin is held", choices=("production", "led")),
        "turn_deg": Param(float, 180.0, "how far to turn counter-clockwise", min=10.0, max=180.0),
        "speed": Param(float, 180.0, "turn speed, deg/s", min=1.0),
        "stop_early": Param(bool, False, "end the turn soon after both beams were cut (exact beams only: a "
                            "controller that reports beam intervals needs the whole turn)"),
        "past_beams_deg": Param(float, 10.0, "with stop_early, turn this far past the later beam, deg", min=0.0),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS = {"grasp": port(GraspInfo, "the pin's grasp angle and offset")}

    class Phase(enum.Enum):
        """The turn through the beams, then to vertical."""

        TURNING = "turning through the beams"
        BOTH_CUT = "both beams cut"
        VERTICAL = "turning vertical"

    def start(self) -> None:
        """Arm the beams and start the turn."""
        platform = self.c.platform
        self._start_angle = platform.axis.position()
        platform.arm_beams()
        self.motion.move_to(platform.axis, self._start_angle + self.params["turn_deg"], self.params["speed"])
        self.set_phase(self.Phase.TURNING, 10.0)

    def step(self) -> Status:
        """Fail if the platform faulted; else the phase's handler."""
        if self.c.platform.axis.state() is MotionState.FAULT:
            return self.fail("platform faulted")
        return super().step()

    def on_turning(self) -> Status:
        """Turn until both beams were cut (at most ``turn_deg``)."""
        axis = self.c.platform.axis
        if self.params["stop_early"] and axis.state() is MotionState.MOVING:
            ev = self.c.platform.beam_events()
            if ev.beam1 is not None and ev.beam2 is not None:
                # both angles are known: turn only a little further (past both beams, so that a
                # controller that reports a beam's interval can close it), not the whole turn
                end = max(ev.beam1, ev.beam2) + self.params["past_beams_deg"]
                if end < self._start_angle + self.params["turn_deg"]:
                    self.motion.move_to(axis, end, self.params["speed"])
                self.set_phase(self.Phase.BOTH_CUT, 5.0)
            return Status.RUNNING
        return self.on_both_cut()

    def on_both_cut(self) -> Status:
        """Once the turn ends, solve for the grasp and turn the pin vertical."""
        axis = self.c.platform.axis
        if axis.state() is not MotionState.IDLE:
            return Status.RUNNING
        ev = self.c.platform.beam_events()
        self._beams = ev  # the skill's account (black box)
        if ev.beam1 is None or ev.beam2 is None:
            return self.fail(
                "a beam was never interrupted: no pin in the fingers, or it lies outside the beams' range"
            )
        try:
            g = geometry.grasp_from_beams(ev.beam1 - self._start_angle, ev.beam2 - self._start_angle,
                                          self.c.platform.radius)
        except geometry.GeometryError as exc:
            return self.fail(f"grasp not measurable: {exc}")
        vertical = geometry.vertical_angle(g)
        self._grasp = GraspInfo(g.theta_deg, g.offset_mm, vertical, self.params["which"])
        self.motion.move_to(axis, self._start_angle + vertical, self.params["speed"])
        self.set_phase(self.Phase.VERTICAL, 10.0)
        return Status.RUNNING

    def measurements(self) -> dict[str, object]:
        """The platform's start angle, the beams' interruption angles, the grasp solved from them."""
        return {"start_angle_deg": getattr(self, "_start_angle", None), "beams": getattr(self, "_beams", None),
                "grasp": getattr(self, "_grasp", None)}

    def on_vertical(self) -> Status:
        """Publish the grasp once the pin is vertical."""
        if self.c.platform.axis.state() is not MotionState.IDLE:
            return self.wait_until(lambda: self.c.platform.axis.state() in (MotionState.IDLE, MotionState.FAULT))
        self.set_output("grasp", self._grasp)
        self.feedback_message = f"theta {self._grasp.theta_deg:+.2f} deg, offset {self._grasp.offset_mm:+.3f} mm"
        return Status.SUCCESS



class ReleasePin(CellSkill):
    """Open the fingers, leaving the pin in its hole, and lift to the safe height."""
    COMMANDS = frozenset({"gripper", "robot.y"})

    EXPECTS_CONTACT = True
    """It touches on purpose: the contact guard lets it (:class:`pinsert.hal.safety.ContactGuard`)."""

    PARAMETERS = {"lift_speed": Param(float, 50.0, "lift speed, mm/s", min=0.1)}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    class Phase(enum.Enum):
        """Open, then lift."""

        OPENING = "opening"
        LIFTING = "lifting"

    def start(self) -> None:
        """Open."""
        self.c.gripper.open()
        self.set_phase(self.Phase.OPENING, 3.0)

    def on_opening(self) -> Status:
        """Once the fingers are open, lift to the safe height."""
        state = self.c.gripper.state()
        if state is GripperState.MOVING:
            return self.wait_until(lambda: self.c.gripper.state() is not GripperState.MOVING)
        if state is not GripperState.OPEN:
            return self.fail("the fingers did not open")
        safe = self.c.stations.poses().safe_height
        self.motion.move_to(self.c.robot.y, max(safe, self.c.robot.y.position()), self.params["lift_speed"])
        self.set_phase(self.Phase.LIFTING, 5.0)
        return Status.RUNNING

    def on_lifting(self) -> Status:
        """SUCCESS once the robot is at rest."""
        if not self.robot_idle():
            return self.wait_until(self.robot_idle)
        return Status.SUCCESS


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
