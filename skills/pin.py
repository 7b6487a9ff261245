"""The pin in the fingers: pick and put back at the stations, the grasp from the beams, release (steps 4, 5).

The LED pin of the reference teach (step 3) is picked, measured and put back with the same skills.
"""

from __future__ import annotations

import enum

from pinsert.base.errors import HalError
from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import GripperState, MotionState, Vec3
from pinsert.perception import geometry
from pinsert.skills.base import CellSkill, port
from pinsert.skills.types import GraspInfo

__all__ = ["AcquirePin", "MeasureOrientation", "RejectPin", "ReleasePin", "ReturnPin"]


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
