"""The insertion procedure of the report, one skill per step (BRIEF.md, "The procedure").

Every skill here works in pixels and in the robot's own coordinates. The camera is never
calibrated: the reference point, the strips and the hole images are pixels; the image
gains (pixels per millimetre of each axis) are measured by the cell itself during the
reference teach and refined while servoing; the surface height is taught by touch.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from pinsert.base.errors import HalError
from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import FixtureState, Frame, GripperState, MotionState, Vec3
from pinsert.perception import geometry, vision
from pinsert.perception.connector import ConnectorLayout, find_connector
from pinsert.skills.base import CellSkill, port
from pinsert.skills.support import AxisTrack, ImageServo, ServoSettings, ServoState
from pinsert.skills.types import GraspInfo, ImageGains, Reference, ServoPoint

__all__ = [
    "AcquirePin",
    "AdvanceToStrip",
    "DescendToStrip",
    "InsertToDetent",
    "LedTouch",
    "LocateHoles",
    "MeasureOrientation",
    "MoveAboveReference",
    "PlaceConnector",
    "ReleasePin",
    "ReturnPin",
    "SidestepToHole",
]

def resolve_connector(name_or_path: str) -> ConnectorLayout:
    """The layout of a connector type or file (:func:`pinsert.perception.connector.find_connector`)."""
    return find_connector(name_or_path)


# --------------------------------------------------------------------------------------
# 1. place the connector
# --------------------------------------------------------------------------------------
class PlaceConnector(CellSkill):
    """Have the robot place a connector in its fixture and wait until it is seated."""

    PARAMETERS = {"timeout_s": Param(float, 5.0, "how long seating may take, s", min=0.1)}
    INPUT_PORTS = {"connector": port(str, "connector type name or layout file")}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Ask the stations to load the connector."""
        self._layout = resolve_connector(self.get_input("connector"))
        self.c.stations.load_connector(self.get_input("connector"))
        self.set_phase("loading", self.params["timeout_s"])

    def step(self) -> Status:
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

    PARAMETERS = {
        "attempts": Param(int, 3, "frame pairs to try before failing", min=1),
        "min_found": Param(int, 4, "fewest holes that must be seen to fit the layout", min=2),
        "difference": Param(bool, True, "analyse back-lit minus front-lit (else the back-lit frame alone)"),
    }
    INPUT_PORTS = {
        "connector": port(str, "connector type name or layout file"),
        "previous": port(vision.HoleAnalysis, "an earlier analysis of this connector", required=False),
    }
    OUTPUT_PORTS = {"holes": port(vision.HoleAnalysis, "hole images, found and predicted")}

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
            self.want_frame_after()
            self.set_phase("waiting for a front-lit frame", 2.0)
        else:
            self.c.back_light.set(True)
            self.want_frame_after()
            self.set_phase("waiting for a back-lit frame", 2.0)

    def step(self) -> Status:
        """Take the frame pair, analyse, repeat until a good fit."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        if self.phase == "waiting for a front-lit frame":
            self._dark = frame.image
            self.c.back_light.set(True)
            self.want_frame_after()
            self.set_phase("waiting for a back-lit frame", 2.0)
            return Status.RUNNING
        self._tries += 1
        image = frame.image
        if self._dark is not None:
            image = np.clip(image.astype(np.int16) - self._dark.astype(np.int16), 0, 255).astype(np.uint8)
        analysis = vision.analyse_backlit(image, self._layout, prior=self._prior)
        enough = analysis.ok and len(analysis.found) >= self.params["min_found"]
        if enough:
            self.c.back_light.set(False)
            self._set_output("holes", analysis)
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

    def terminate(self, new_status: Status) -> None:
        """The back light is on only while the holes are analysed."""
        super().terminate(new_status)
        if new_status is not Status.SUCCESS and self.cell is not None:
            try:
                self.c.back_light.set(False)
            except HalError as exc:
                self.log.warning("back light: %s", exc)


# --------------------------------------------------------------------------------------
# pick and place at the stations
# --------------------------------------------------------------------------------------
class _StationMove(CellSkill):
    """Common moves: up to the safe height, across, down to a station, and back up."""

    def _station(self, which: str) -> Vec3:
        poses = self.c.stations.poses()
        return poses.led_rest if which == "led" else poses.feeder

    def _plan(self, target: Vec3, gripper_action: str) -> None:
        poses = self.c.stations.poses()
        pos = self.c.robot.position()
        safe = max(poses.safe_height, target.y)
        self._moves = [
            Vec3(pos.x, safe, pos.z),
            Vec3(target.x, safe, target.z),
            target,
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
            nxt = self._moves.pop(0)
            here = robot.position()
            if max(abs(here.x - nxt.x), abs(here.y - nxt.y), abs(here.z - nxt.z)) > 1e-3:
                robot.move_to(nxt)
                for ax in (robot.x, robot.y, robot.z):
                    self.motion.started(ax)
            self.set_phase(f"moving to {nxt.x:.1f}, {nxt.y:.1f}, {nxt.z:.1f}", 10.0)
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
            self.set_phase(action, 5.0)
            return None
        return Status.SUCCESS


class AcquirePin(_StationMove):
    """Grasp a pin: the LED pin from its rest, or a production pin from the feeder."""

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
        self.set_phase("preparing", 5.0)

    def step(self) -> Status:
        """Move, grasp, lift."""
        if self.c.platform.axis.state() is not MotionState.IDLE or self.c.wrist.state() is not MotionState.IDLE:
            return Status.RUNNING
        if self.params["which"] == "production" and self.phase == "preparing" and not self.c.stations.pin_ready():
            return Status.RUNNING
        done = self._step_moves()
        if done is None:
            return Status.RUNNING
        if self.c.gripper.state() is not GripperState.CLOSED:
            return self.fail("the fingers did not close")
        self.c.platform.zero()
        return Status.SUCCESS


class ReturnPin(_StationMove):
    """Put the held pin back: the LED pin on its rest, a production pin into the feeder's reject."""

    PARAMETERS = {"which": Param(str, "led", "which pin", choices=("production", "led"))}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Turn the pin back to its fed orientation, centre the wrist, plan the move to the station."""
        self.motion.move_to(self.c.platform.axis, 0.0)
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        self._plan(self._station(self.params["which"]), "open")
        self.set_phase("preparing", 5.0)

    def step(self) -> Status:
        """Move, release, lift."""
        if self.c.platform.axis.state() is not MotionState.IDLE or self.c.wrist.state() is not MotionState.IDLE:
            return Status.RUNNING
        done = self._step_moves()
        return Status.RUNNING if done is None else Status.SUCCESS


# --------------------------------------------------------------------------------------
# 5. measure the grasp with the beams, turn the pin vertical
# --------------------------------------------------------------------------------------
class MeasureOrientation(CellSkill):
    """Turn the platform through the beams, compute the pin's grasp angle and offset, turn it vertical."""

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

    def start(self) -> None:
        """Arm the beams and start the turn."""
        platform = self.c.platform
        self._start_angle = platform.axis.position()
        platform.arm_beams()
        self.motion.move_to(platform.axis, self._start_angle + self.params["turn_deg"], self.params["speed"])
        self.set_phase("turning through the beams", 10.0)

    def step(self) -> Status:
        """Turn until both beams were cut (at most ``turn_deg``), solve for the grasp, turn vertical."""
        axis = self.c.platform.axis
        if axis.state() is MotionState.FAULT:
            return self.fail("platform faulted")
        if self.params["stop_early"] and self.phase == "turning through the beams" and (
            axis.state() is MotionState.MOVING
        ):
            ev = self.c.platform.beam_events()
            if ev.beam1 is not None and ev.beam2 is not None:
                # both angles are known: turn only a little further (past both beams, so that a
                # controller that reports a beam's interval can close it), not the whole turn
                end = max(ev.beam1, ev.beam2) + self.params["past_beams_deg"]
                if end < self._start_angle + self.params["turn_deg"]:
                    self.motion.move_to(axis, end, self.params["speed"])
                self.set_phase("both beams cut", 5.0)
            return Status.RUNNING
        if axis.state() is not MotionState.IDLE:
            return Status.RUNNING
        if self.phase in ("turning through the beams", "both beams cut"):
            ev = self.c.platform.beam_events()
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
            self.set_phase("turning vertical", 10.0)
            return Status.RUNNING
        self._set_output("grasp", self._grasp)
        self.feedback_message = f"theta {self._grasp.theta_deg:+.2f} deg, offset {self._grasp.offset_mm:+.3f} mm"
        return Status.SUCCESS


# --------------------------------------------------------------------------------------
# 3. the LED-pin touch: reference point 1 and the image gains
# --------------------------------------------------------------------------------------
def _led_point(frame: Frame, use: str) -> tuple[float, float] | None:
    blob = vision.find_led(frame.image)
    if blob is None:
        return None
    return tuple(blob.bottom if use == "bottom" else blob.centroid)  # type: ignore[return-value]


def _led_reference(centroid: tuple[float, float], use: str, led_radius_mm: float, down_px_per_mm: float
                   ) -> tuple[float, float]:
    """Reference point 1 from the LED's image.

    The LED is a lit sphere resting on the pin's end, so its image's centroid is the image
    of a point one LED radius above the end, whatever the halo or saturation (both are
    symmetric). The end's image is that centroid moved down by the radius times the image
    gain the cell measured itself: a tool dimension and a self-measured number, no
    calibration.
    """
    if use != "centre":
        return centroid
    return (centroid[0], centroid[1] + led_radius_mm * down_px_per_mm)


class LedTouch(CellSkill):
    """Lower the LED pin onto the connector face until the fingertips feel it: reference point 1.

    The LED's image at contact is reference point 1, at surface height; strip 1 lies
    ``strip_offset_px`` above it. The cell also learns its own image gains (pixels per
    millimetre of each axis) without any calibration: the vertical gain from the LED's image
    during the last millimetres of the descent, the wrist gains from two short moves after
    the touch.
    """

    PARAMETERS = {
        "approach_speed": Param(float, 15.0, "descent speed until just above the highest possible face, mm/s",
                                min=0.1),
        "touch_speed": Param(float, 2.5, "descent speed near the face, mm/s", min=0.05),
        "contact_force": Param(float, 0.4, "mean total fingertip force over 5 ms that means contact, N",
                               min=0.05),
        "max_force": Param(float, 3.0, "force at which the touch is aborted, N", min=0.1),
        "release_force": Param(float, 0.08, "after contact, back off until the force is below this, N", min=0.0),
        "backoff_speed": Param(float, 0.2, "speed of the back-off after contact, mm/s", min=0.01),
        "backoff_mm": Param(float, 0.2, "the back-off goes at most this far (the contact's deflection is less), mm",
                            min=0.01),
        "clearance": Param(float, 4.0, "start this far above the highest possible face, mm", min=0.5),
        "strip_offset_px": Param(float, 30.0, "strip 1 lies this many px above the reference", min=4.0),
        "probe_mm": Param(float, 2.0, "distance of the wrist gain-measuring moves, mm", min=0.2),
        "reference_point": Param(
            str, "centre", "the reference: the LED's centre moved down by its radius (centre), or the blob's "
            "centroid or bottom point", choices=("centre", "centroid", "bottom")),
    }
    INPUT_PORTS = {
        "connector": port(str, "connector type name or layout file"),
        "grasp": port(GraspInfo, "the LED pin's measured grasp"),
    }
    OUTPUT_PORTS = {"reference": port(Reference, "the self-taught reference point and image gains")}

    def start(self) -> None:
        """Plan the move above the touch point."""
        layout = resolve_connector(self.get_input("connector"))
        grasp: GraspInfo = self.get_input("grasp")
        poses = self.c.stations.poses()
        self._axis_x = poses.fixture.x + layout.reference_touch[0]
        self._axis_z = poses.fixture.z + layout.reference_touch[1]
        led_len = float(self.options("led_protrusion_mm", 20.0))
        height_tol = float(self.options("surface_height_tolerance_mm", 2.0))
        highest_touch = poses.fixture.y + height_tol + led_len
        self._start_y = highest_touch + self.params["clearance"]
        self._slow_y = highest_touch + 2.0
        self._lowest_y = poses.fixture.y - 2 * height_tol + led_len - 3.0
        target = Vec3(self._axis_x, self._start_y, self._axis_z - grasp.offset_mm)
        here = self.c.robot.position()
        self._plan = [Vec3(here.x, max(here.y, self._start_y), here.z), target]
        self._track = AxisTrack(self.c.robot.y)
        self._descent: list[tuple[float, float]] = []
        self.want_frame_after()
        self._probe: list[tuple[str, float, float]] = []
        for f in self.c.forces:
            f.tare()
        self.set_phase("moving above the touch point", 10.0)

    def _mean_force(self, seconds: float = 0.005) -> float:
        total = 0.0
        for f in self.c.forces:
            h = f.history(seconds)
            total += float(np.mean(h[:, 1])) if len(h) else f.latest().force
        return total

    def step(self) -> Status:
        """Approach, touch, look, then measure the wrist gains."""
        robot = self.c.robot
        phase = self.phase
        if phase == "moving above the touch point":
            if not self.robot_idle():
                return Status.RUNNING
            if self._plan:
                nxt = self._plan.pop(0)
                robot.move_to(nxt)
                for ax in (robot.x, robot.y, robot.z):
                    self.motion.started(ax)
                return Status.RUNNING
            self.motion.move_to(robot.y, self._slow_y, self.params["approach_speed"])
            self.set_phase("approaching", 10.0)
            return Status.RUNNING
        if phase in ("approaching", "touching"):
            self._track.sample(self.now())
            force = self._mean_force()
            if force >= self.params["contact_force"]:
                robot.y.stop()
                self.set_phase("stopping on contact", 2.0)
                return Status.RUNNING
            frame = self.fresh_frame()
            if frame is not None:
                point = _led_point(frame, "centroid")
                if point is not None:
                    self._descent.append((self._track.at(frame.timestamp), point[1]))
            if phase == "approaching":
                if robot.y.state() is MotionState.IDLE:
                    self.motion.move_to(robot.y, self._lowest_y, self.params["touch_speed"])
                    self.set_phase("touching", 30.0)
                return Status.RUNNING
            if robot.y.state() is MotionState.IDLE:
                return self.fail("the LED pin never touched the face within its travel (connector missing?)")
            return Status.RUNNING
        if phase == "stopping on contact":
            if self._mean_force(0.002) > self.params["max_force"]:
                return self.fail(f"contact force {self._mean_force(0.002):.2f} N above {self.params['max_force']} N")
            if robot.y.state() is not MotionState.IDLE:
                return Status.RUNNING
            # the contact force deflects the fingertips and the face: back off until it is just touching
            self.motion.move_to(robot.y, robot.y.position() + self.params["backoff_mm"], self.params["backoff_speed"])
            self.set_phase("backing off", 10.0)
            return Status.RUNNING
        if phase == "backing off":
            released = self._mean_force(0.003) <= self.params["release_force"]
            if robot.y.state() is MotionState.IDLE:
                if not released:
                    return self.fail("the force never dropped while backing off the face")
            elif not released:
                return Status.RUNNING
            else:
                robot.y.stop()
            self.set_phase("just touching", 2.0)
            return Status.RUNNING
        if phase == "just touching":
            if robot.y.state() is not MotionState.IDLE:
                return Status.RUNNING
            self._contact_y = robot.y.position()
            self.want_frame_after()
            self.set_phase("looking at the LED", 2.0)
            return Status.RUNNING
        if phase == "looking at the LED":
            frame = self.fresh_frame()
            if frame is None:
                return Status.RUNNING
            use = self.params["reference_point"]
            point = _led_point(frame, "bottom" if use == "bottom" else "centroid")
            if point is None:
                return self.fail("the LED is not visible in the image")
            self._ref_image = point
            if self.journal is not None:
                self.journal.debug_frame("led_touch", frame.image, reference=point)
            self._probe_plan = [
                ("up", robot.y, self._contact_y + 1.0),
                ("x", self.c.wrist.x, self.c.wrist.x.position() + self.params["probe_mm"]),
                ("z", self.c.wrist.z, self.c.wrist.z.position() - self.params["probe_mm"]),
            ]
            self.set_phase("probing gains", 20.0)
            self._probe_state = "move"
            return Status.RUNNING
        if phase == "probing gains":
            return self._step_probe()
        if phase == "returning":
            if not (self.robot_idle() and self.c.wrist.state() is MotionState.IDLE):
                return Status.RUNNING
            self._set_output("reference", self._reference)
            return Status.SUCCESS
        return self.fail(f"unknown phase {phase}")

    def _step_probe(self) -> Status:
        if self._probe_state == "move":
            if not self._probe_plan:
                return self._finish_probe()
            label, axis, target = self._probe_plan[0]
            self.motion.move_to(axis, target, 5.0)
            self._probe_state = "wait"
            return Status.RUNNING
        label, axis, target = self._probe_plan[0]
        if axis.state() is not MotionState.IDLE:
            return Status.RUNNING
        if self._probe_state == "wait":
            self.want_frame_after()
            self._probe_state = "look"
            return Status.RUNNING
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        point = _led_point(frame, "centroid")
        if point is None:
            return self.fail(f"the LED left the image while probing {label}")
        self._probe.append((label, point[0], point[1]))
        self._probe_plan.pop(0)
        self._probe_state = "move"
        return Status.RUNNING

    def _down_gain(self) -> float | None:
        """Rows per mm of descent, fitted to the LED's image over the last 3 mm above the face."""
        pts = [(y, r) for y, r in self._descent if y - self._contact_y <= 3.0]
        if len(pts) < 6:
            return None
        ys = np.array([p[0] for p in pts])
        rows = np.array([p[1] for p in pts])
        if ys.max() - ys.min() < 1.5:
            return None
        slope = float(np.polyfit(ys, rows, 1)[0])
        return -slope

    def _finish_probe(self) -> Status:
        pts = {label: (x, y) for label, x, y in self._probe}
        d = self.params["probe_mm"]
        down = self._down_gain()
        if down is None:
            return self.fail("too few frames of the LED during the descent to measure the vertical image gain")
        right = (pts["x"][0] - pts["up"][0]) / d
        forward = (pts["z"][1] - pts["x"][1]) / d
        forward_col = (pts["z"][0] - pts["x"][0]) / d
        if not (down > 0 and right > 0 and forward > 0):
            return self.fail(
                f"image gains have unexpected signs (down {down:.2f}, right {right:.2f}, "
                f"forward {forward:.2f} px/mm): is the camera where the cell config says?"
            )
        gains = ImageGains(down, forward, right, forward_col)
        ref_image = _led_reference(self._ref_image, self.params["reference_point"],
                                   float(self.options("led_radius_mm", 0.8)), down)
        self._reference = Reference(
            image=(float(ref_image[0]), float(ref_image[1])),
            axis_x=self._axis_x,
            axis_z=self._axis_z,
            contact_y=self._contact_y,
            strip_offset_px=self.params["strip_offset_px"],
            gains=gains,
            taught_at=self.now(),
        )
        self.feedback_message = (
            f"reference at ({ref_image[0]:.2f}, {ref_image[1]:.2f}) px; gains "
            f"down {down:.3f}, forward {forward:.3f}, right {right:.3f} px/mm"
        )
        poses = self.c.stations.poses()
        robot = self.c.robot
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        self.motion.move_to(robot.y, max(poses.safe_height, robot.y.position()))
        self.set_phase("returning", 10.0)
        return Status.RUNNING


# --------------------------------------------------------------------------------------
# 6. above the reference, high enough for the longest pin
# --------------------------------------------------------------------------------------
def clear_column_offset(
    ref: Reference, holes: vision.HoleAnalysis | None, occupied: list[int], clearance_px: float, width: int,
    step_mm: float = 0.5, max_mm: float = 18.0,
) -> float:
    """The smallest sideways offset (mm of ``xw``) of the descent that no inserted wire hides.

    A wire rises from each occupied hole and hides what lies behind it in its image column.
    The image row of a point does not depend on its ``xw`` (the camera has no roll), so strip 1
    works the same at any ``xw`` along the reference's ``zw``: the descent moves sideways until
    its column is ``clearance_px`` from every wire's column, beside the connector if the
    wires leave no gap over it. Pixels and the measured gain only.
    """
    if not occupied or holes is None:
        return 0.0
    wire_cols = []
    for n in occupied:
        xy = holes.found.get(n) or holes.predicted.get(n)
        if xy is not None:
            wire_cols.append(xy[0])
    candidates = [0.0]
    k = 1
    while k * step_mm <= max_mm:
        candidates += [k * step_mm, -k * step_mm]
        k += 1
    for dx in candidates:
        col = ref.image[0] + dx * ref.gains.right_px_per_mm
        if not clearance_px <= col <= width - 1 - clearance_px:
            continue
        if all(abs(col - wc) >= clearance_px for wc in wire_cols):
            return dx
    return 0.0


class MoveAboveReference(CellSkill):
    """Bring the pin's axis above reference point 1, high enough that the longest pin's tip clears strip 1.

    When wires already stand in front of the reference, the pin goes to the same ``zw`` but
    sideways of them (``descent_dx``), where the camera still sees it.
    """

    PARAMETERS = {
        "margin_mm": Param(float, 3.0, "extra height above strip 1 for the longest pin, mm", min=0.0),
        "clearance_px": Param(float, 22.0, "keep the pin's image this far from an inserted wire's column, px",
                              min=0.0),
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "grasp": port(GraspInfo, "the production pin's measured grasp"),
        "pin_length_max": port(float, "longest pin protrusion the job allows, mm", required=False, default=40.0),
        "holes": port(vision.HoleAnalysis, "hole images (to see where wires stand)", required=False),
        "occupied": port(list, "holes that already hold a wire", required=False, default=[]),
    }
    OUTPUT_PORTS = {"descent_dx": port(float, "sideways offset of the descent from the reference, mm")}

    def start(self) -> None:
        """Plan: wrist to zero, up, across, down to the start height."""
        ref: Reference = self.get_input("reference")
        holes = self.optional_input("holes")
        dx = clear_column_offset(ref, holes, list(self.get_input("occupied")), self.params["clearance_px"],
                                 self.c.camera.resolution[0])
        self._set_output("descent_dx", dx)
        grasp: GraspInfo = self.get_input("grasp")
        led_len = float(self.options("led_protrusion_mm", 20.0))
        strip_h = ref.strip_offset_px / ref.gains.down_px_per_mm
        surface_y = ref.contact_y - led_len  # robot y that puts a tip of zero protrusion on the face
        y = surface_y + self.get_input("pin_length_max") + strip_h + self.params["margin_mm"]
        target = Vec3(ref.axis_x + dx, y, ref.axis_z - grasp.offset_mm)
        here = self.c.robot.position()
        safe = max(self.c.stations.poses().safe_height, y, here.y)
        self._plan = [Vec3(here.x, safe, here.z), Vec3(target.x, safe, target.z), target]
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        self.set_phase("moving above the reference", 10.0)

    def step(self) -> Status:
        """Walk the plan."""
        if not self.robot_idle() or self.c.wrist.state() is not MotionState.IDLE:
            return Status.RUNNING
        if self._plan:
            nxt = self._plan.pop(0)
            robot = self.c.robot
            here = robot.position()
            if max(abs(here.x - nxt.x), abs(here.y - nxt.y), abs(here.z - nxt.z)) > 1e-4:
                robot.move_to(nxt)
                for ax in (robot.x, robot.y, robot.z):
                    self.motion.started(ax)
            return Status.RUNNING
        return Status.SUCCESS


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

    def step(self) -> Status:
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
        self.set_phase("descending to strip 1", 20.0)

    def servo_failure(self, reason: str) -> str:
        """Why the servo failed, as the skill reports it."""
        return f"the tip never settled on strip 1: {reason}"

    def finished(self) -> Status:
        """Publish where the servo ended."""
        ref = self._ref
        tip = (self._col, float(self.servo.last_value or math.nan))
        offset = float(np.median(self._offsets)) if self._offsets else math.nan
        band_x = float(np.median(self._band_x)) if self._band_x else math.nan
        self._set_output("strip1", self.end_point(tip, (self._col, ref.strip1_row), self.servo.residual, offset,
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
    """
    hx, hy = _hole_image(holes, hole)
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
        self.set_phase(f"advancing to strip 2 of hole {hole}", 20.0)

    def servo_failure(self, reason: str) -> str:
        """Why the servo failed, as the skill reports it."""
        return f"the tip never settled on strip 2: {reason}"

    def finished(self) -> Status:
        """Publish where the servo ended."""
        tip = (self._col, float(self.servo.last_value or math.nan))
        self._set_output("strip2", self.end_point(tip, (math.nan, self._target), self.servo.residual))
        self.feedback_message = f"tip on strip 2 (residual {self.servo.residual:+.3f} px)"
        if self.journal is not None:
            w = float(self.c.camera.resolution[0])
            strip = vision.Strip(y=self._target - 2.0, height=4.0, x0=0.0, x1=w - 1)
            self.journal.debug_frame("strip2", self.c.camera.latest().image, tip=tip, strips=[strip])
        return Status.SUCCESS


class SidestepToHole(_ServoSkill):
    """Servo sideways (xw) until the pin's x centroid in strip 2 lines up with the hole's image x."""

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
        self.set_phase(f"sidestepping to hole {hole}", 20.0)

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

    def finished(self) -> Status:
        """Publish where the servo ended."""
        tip = (float(self.servo.last_value or math.nan), self._tip_row)
        self._set_output("aligned", self.end_point(tip, (self._target, math.nan), self.servo.residual))
        self.feedback_message = f"over the hole (residual {self.servo.residual:+.3f} px)"
        if self.journal is not None:
            frame = self.c.camera.latest()
            self.journal.debug_frame("aligned", frame.image, tip=tip, strips=[self._strip])
        return Status.SUCCESS


# --------------------------------------------------------------------------------------
# 10. insert to the detent
# --------------------------------------------------------------------------------------
class InsertToDetent(CellSkill):
    """Servo down until the insertion detent is felt; stop well below the cell's force limit."""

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
    }
    OUTPUT_PORTS = {
        "peak_force": port(float, "peak insertion force, N"),
        "detent_depth": port(float, "depth below the face at which the detent was felt, mm"),
    }

    def start(self) -> None:
        """Tare the sensors and start the approach."""
        ref: Reference = self.get_input("reference")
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
        self.motion.move_to(self.c.robot.y, self._slow_y, self.params["approach_speed"])
        self.set_phase("approaching the face", 10.0)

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

    def step(self) -> Status:
        """Watch the force every tick."""
        robot_y = self.c.robot.y
        force = self._forces_since()
        current = float(sum(f.latest().force for f in self.c.forces))
        if force > self._peak:
            self._peak = force
            self._peak_y = robot_y.position()
        if force >= self.params["stop_force_n"]:
            robot_y.stop()
            self._set_output("peak_force", self._peak)
            return self.fail(f"force {force:.2f} N reached without a detent: the pin met the face, not the hole")
        if self.phase == "approaching the face":
            if robot_y.state() is MotionState.IDLE:
                self.motion.move_to(robot_y, self._deepest_y, self.params["insert_speed"])
                self.set_phase("inserting", 20.0)
            return Status.RUNNING
        if self.phase == "inserting":
            if self._peak >= self.params["detent_min_n"] and current <= (1 - self.params["drop_fraction"]) * self._peak:
                robot_y.stop()
                self.set_phase("stopping at the detent", 2.0)
                return Status.RUNNING
            if robot_y.state() is MotionState.IDLE:
                self._set_output("peak_force", self._peak)
                return self.fail(f"no detent within {self.params['max_depth_mm']} mm (peak {self._peak:.2f} N)")
            return Status.RUNNING
        if self.phase == "stopping at the detent":
            if robot_y.state() is not MotionState.IDLE:
                return Status.RUNNING
            self._set_output("peak_force", self._peak)
            self._set_output("detent_depth", self._face_y - self._peak_y)
            self.feedback_message = f"detent at {self._face_y - self._peak_y:.2f} mm, peak {self._peak:.2f} N"
            if self.journal is not None:
                self.journal.note_peak(self._peak)
            return Status.SUCCESS
        return self.fail(f"unknown phase {self.phase}")


class ReleasePin(CellSkill):
    """Open the fingers, leaving the pin in its hole, and lift to the safe height."""

    PARAMETERS = {"lift_speed": Param(float, 50.0, "lift speed, mm/s", min=0.1)}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def start(self) -> None:
        """Open."""
        self.c.gripper.open()
        self.set_phase("opening", 3.0)

    def step(self) -> Status:
        """Open, then lift."""
        if self.phase == "opening":
            state = self.c.gripper.state()
            if state is GripperState.MOVING:
                return Status.RUNNING
            if state is not GripperState.OPEN:
                return self.fail("the fingers did not open")
            safe = self.c.stations.poses().safe_height
            self.motion.move_to(self.c.robot.y, max(safe, self.c.robot.y.position()), self.params["lift_speed"])
            self.set_phase("lifting", 5.0)
            return Status.RUNNING
        if not self.robot_idle():
            return Status.RUNNING
        return Status.SUCCESS
