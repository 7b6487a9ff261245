"""Reference point 1 and the image gains (step 3, the LED touch), and the move above it (step 6).

Nothing here knows millimetres per pixel: the reference is a pixel, the gains are what the cell
measures of its own motion, and the surface height is taught by touch.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from pinsert.base.errors import DeviceTimeout
from pinsert.bt.skill import Param, Status
from pinsert.hal.interfaces import Frame, MotionState, Vec3
from pinsert.perception import vision
from pinsert.skills.base import CellSkill, port
from pinsert.skills.connector import resolve_connector
from pinsert.skills.support import AxisTrack
from pinsert.skills.types import GraspInfo, ImageGains, Reference

__all__ = ["LedTouch", "MoveAboveReference", "clear_column_offset"]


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


class _Probe(enum.Enum):
    """The steps of one gain-measuring move: command it, wait for rest, look."""

    MOVE = "move"
    WAIT = "wait"
    LOOK = "look"


class LedTouch(CellSkill):
    """Lower the LED pin onto the connector face until the fingertips feel it: reference point 1.

    The LED's image at contact is reference point 1, at surface height; strip 1 lies
    ``strip_offset_px`` above it. The cell also learns its own image gains (pixels per
    millimetre of each axis) without any calibration: the vertical gain from the LED's image
    during the last millimetres of the descent, the wrist gains from two short moves after
    the touch.
    """
    COMMANDS = frozenset({"forces", "robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"})

    EXPECTS_CONTACT = True
    """It touches on purpose: the contact guard lets it (:class:`pinsert.hal.safety.ContactGuard`)."""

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

    class Phase(enum.Enum):
        """From above the touch point down to contact, back to just touching, the look, the gains."""

        MOVING_ABOVE = "moving above the touch point"
        APPROACHING = "approaching"
        TOUCHING = "touching"
        STOPPING = "stopping on contact"
        BACKING_OFF = "backing off"
        JUST_TOUCHING = "just touching"
        LOOKING = "looking at the LED"
        PROBING = "probing gains"
        RETURNING = "returning"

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
        self.set_phase(self.Phase.MOVING_ABOVE, 10.0)

    def _mean_force(self, seconds: float = 0.005) -> float:
        total = 0.0
        for f in self.c.forces:
            h = f.history(seconds)
            total += float(np.mean(h[:, 1])) if len(h) else f.latest().force
        return total

    def measurements(self) -> dict[str, object]:
        """Where it touched (robot y), its stop time, the LED's image, the probe points, the reference once taught."""
        return {"contact_y": getattr(self, "_contact_y", None), "stop_time_s": getattr(self, "_stop_time", None),
                "led_image": getattr(self, "_ref_image", None), "probe": list(getattr(self, "_probe", [])),
                "reference": getattr(self, "_reference", None)}

    def annotations(self) -> dict[str, object]:
        """The LED's image (the reference point), once seen."""
        point = getattr(self, "_ref_image", None)
        return {"reference": point} if point is not None else {}

    def on_moving_above(self) -> Status:
        """Walk the plan above the touch point, then start the approach."""
        robot = self.c.robot
        if not self.robot_idle():
            return self.wait_until(self.robot_idle)
        if self._plan:
            nxt = self._plan.pop(0)
            robot.move_to(nxt)
            for ax in (robot.x, robot.y, robot.z):
                self.motion.started(ax)
            return Status.RUNNING
        self.motion.move_to(robot.y, self._slow_y, self.params["approach_speed"])
        self.set_phase(self.Phase.APPROACHING, 10.0)
        return Status.RUNNING

    def _watch_descent(self) -> bool:
        """During the descent: stop on contact (True), else track the LED's image row (False)."""
        self._track.sample(self.now())
        force = self._mean_force()
        if force >= self.params["contact_force"]:
            self.c.robot.y.stop()
            speed = self.params["touch_speed" if self.phase is self.Phase.TOUCHING else "approach_speed"]
            self._stop_from = (self.c.robot.y.position(), speed)
            self.set_phase(self.Phase.STOPPING, 2.0)
            return True
        frame = self.fresh_frame()
        if frame is not None:
            point = _led_point(frame, "centroid")
            if point is not None:
                self._descent.append((self._track.at(frame.timestamp), point[1]))
        return False

    def on_approaching(self) -> Status:
        """Fast down to just above the highest possible face, then slowly on."""
        if self._watch_descent():
            return Status.RUNNING
        robot_y = self.c.robot.y
        if robot_y.state() is MotionState.IDLE:
            self.motion.move_to(robot_y, self._lowest_y, self.params["touch_speed"])
            self.set_phase(self.Phase.TOUCHING, 30.0)
        return Status.RUNNING

    def on_touching(self) -> Status:
        """Slowly down until contact; fail at the end of the travel."""
        if self._watch_descent():
            return Status.RUNNING
        if self.c.robot.y.state() is MotionState.IDLE:
            return self.fail("the LED pin never touched the face within its travel (connector missing?)")
        return Status.RUNNING

    def on_stopping(self) -> Status:
        """Once stopped on contact, back off (not above ``max_force``)."""
        robot_y = self.c.robot.y
        if self._mean_force(0.002) > self.params["max_force"]:
            return self.fail(f"contact force {self._mean_force(0.002):.2f} N above {self.params['max_force']} N")
        if robot_y.state() is not MotionState.IDLE:
            return Status.RUNNING
        # the contact force deflects the fingertips and the face: back off until it is just touching
        y0, speed = self._stop_from
        self._stop_time = (y0 - robot_y.position()) / speed if speed > 0 else math.nan
        self._backoff: list[tuple[float, float]] = []
        self.motion.move_to(robot_y, robot_y.position() + self.params["backoff_mm"], self.params["backoff_speed"])
        self.set_phase(self.Phase.BACKING_OFF, 10.0)
        return Status.RUNNING

    def on_backing_off(self) -> Status:
        """Back off until the force is released."""
        robot_y = self.c.robot.y
        self._backoff.append((robot_y.position(), sum(f.latest().force for f in self.c.forces)))
        released = self._mean_force(0.003) <= self.params["release_force"]
        if robot_y.state() is MotionState.IDLE:
            if not released:
                return self.fail("the force never dropped while backing off the face")
        elif not released:
            return Status.RUNNING
        else:
            robot_y.stop()
        self.set_phase(self.Phase.JUST_TOUCHING, 2.0)
        return Status.RUNNING

    def on_just_touching(self) -> Status:
        """At rest just touching: the contact height; look at the LED."""
        robot_y = self.c.robot.y
        if robot_y.state() is not MotionState.IDLE:
            return Status.RUNNING
        self._contact_y = robot_y.position()
        self.want_frame_after()
        self.set_phase(self.Phase.LOOKING, 2.0)
        return Status.RUNNING

    def on_looking(self) -> Status:
        """The LED's image is reference point 1; plan the gain-measuring moves."""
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
            ("up", self.c.robot.y, self._contact_y + 1.0),
            ("x", self.c.wrist.x, self.c.wrist.x.position() + self.params["probe_mm"]),
            ("z", self.c.wrist.z, self.c.wrist.z.position() - self.params["probe_mm"]),
        ]
        self.set_phase(self.Phase.PROBING, 20.0)
        self._probe_state = _Probe.MOVE
        return Status.RUNNING

    def on_returning(self) -> Status:
        """Publish the reference once back at rest."""
        if not (self.robot_idle() and self.c.wrist.state() is MotionState.IDLE):
            return Status.RUNNING
        self.set_output("reference", self._reference)
        return Status.SUCCESS

    def on_probing(self) -> Status:
        """Move each probe distance, wait for rest, look at the LED; then the gains."""
        if self._probe_state is _Probe.MOVE:
            if not self._probe_plan:
                return self._finish_probe()
            label, axis, target = self._probe_plan[0]
            self.motion.move_to(axis, target, 5.0)
            self._probe_state = _Probe.WAIT
            return Status.RUNNING
        label, axis, target = self._probe_plan[0]
        if axis.state() is not MotionState.IDLE:
            return Status.RUNNING
        if self._probe_state is _Probe.WAIT:
            self.want_frame_after()
            self._probe_state = _Probe.LOOK
            return Status.RUNNING
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        point = _led_point(frame, "centroid")
        if point is None:
            return self.fail(f"the LED left the image while probing {label}")
        self._probe.append((label, point[0], point[1]))
        self._probe_plan.pop(0)
        self._probe_state = _Probe.MOVE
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

    def _stiffness(self) -> float:
        """Force fall per mm of the back-off (the contact's stiffness), N/mm; NaN with too few samples."""
        pts = [(y, f) for y, f in self._backoff if f > self.params["release_force"]]
        if len(pts) < 10 or max(p[0] for p in pts) - min(p[0] for p in pts) < 0.005:
            return math.nan
        slope = float(np.polyfit([p[0] for p in pts], [p[1] for p in pts], 1)[0])
        return -slope if slope < 0 else math.nan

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
            stiffness_n_per_mm=self._stiffness(),
            stop_time_s=self._stop_time,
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
        self.set_phase(self.Phase.RETURNING, 10.0)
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

    The descent never lowers a tip the camera has seen too low: every frame during the
    descent is searched for the pin's tip in the descent's column, and a tip seen lower than
    the longest pin's should be (``watch_mm`` above strip 1; the longest pin ends ``margin_mm``
    above it) stops the descent at once; the pin then rises until its tip is seen above that
    row again (at most ``max_rise_mm``; else the skill fails, naming the pin length). The last
    ``safety.surface_zone_mm`` of the descent, where a pin longer than the job says could meet
    the face, go at most at the cell's contact speed limit (:meth:`CellSkill.contact_speed_limit`).
    """
    COMMANDS = frozenset({"robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"})

    PARAMETERS = {
        "margin_mm": Param(float, 3.0, "extra height above strip 1 for the longest pin, mm", min=0.0),
        "clearance_px": Param(float, 22.0, "keep the pin's image this far from an inserted wire's column, px",
                              min=0.0),
        "watch_mm": Param(float, 1.5, "a tip seen lower than this above strip 1 during the descent stops it, mm",
                          min=0.0),
        "near_speed": Param(float, 30.0, "descent speed in the last surface zone (capped by the cell's contact "
                            "speed limit: 27.8 mm/s on the default cell), mm/s", min=0.1),
        "rise_speed": Param(float, 10.0, "speed of the rise when the tip was seen too low, mm/s", min=0.1),
        "max_rise_mm": Param(float, 40.0, "fail when the tip is still too low after rising this far, mm", min=0.5),
        "window_px": Param(float, 14.0, "half width of the column band searched for the tip, px", min=4.0),
    }
    INPUT_PORTS = {
        "reference": port(Reference, "the taught reference"),
        "grasp": port(GraspInfo, "the production pin's measured grasp"),
        "pin_length_max": port(float, "longest pin protrusion the job allows, mm", required=False, default=40.0),
        "holes": port(vision.HoleAnalysis, "hole images (to see where wires stand)", required=False),
        "occupied": port(list, "holes that already hold a wire", required=False, default=[]),
    }
    OUTPUT_PORTS = {"descent_dx": port(float, "sideways offset of the descent from the reference, mm")}

    class Phase(enum.Enum):
        """The plan's moves, the slow last zone, and a rise when the tip was seen too low."""

        MOVING = "moving above the reference"
        APPROACHING = "descending slowly near the surface zone"
        STOPPING = "stopping: the tip was seen too low"
        RISING = "rising until the tip is seen above strip 1"
        SETTLING = "settling above strip 1"

    def start(self) -> None:
        """Plan: wrist to zero, up, across, down to the zone's top; then slowly to the start height."""
        ref: Reference = self.get_input("reference")
        holes = self.optional_input("holes")
        dx = clear_column_offset(ref, holes, list(self.get_input("occupied")), self.params["clearance_px"],
                                 self.c.camera.resolution[0])
        self.set_output("descent_dx", dx)
        grasp: GraspInfo = self.get_input("grasp")
        led_len = float(self.options("led_protrusion_mm", 20.0))
        strip_h = ref.strip_offset_px / ref.gains.down_px_per_mm
        surface_y = ref.contact_y - led_len  # robot y that puts a tip of zero protrusion on the face
        self._length_max = float(self.get_input("pin_length_max"))
        y = surface_y + self._length_max + strip_h + self.params["margin_mm"]
        zone = self.safety("surface_zone_mm", 5.0)
        self._start_y = y
        target = Vec3(ref.axis_x + dx, y, ref.axis_z - grasp.offset_mm)
        here = self.c.robot.position()
        safe = max(self.c.stations.poses().safe_height, y, here.y)
        zone_top = min(safe, y + zone)
        self._plan = [Vec3(here.x, safe, here.z), Vec3(target.x, safe, target.z), Vec3(target.x, zone_top, target.z)]
        self._col = ref.image[0] + dx * ref.gains.right_px_per_mm
        self._limit_row = ref.strip1_row - self.params["watch_mm"] * ref.gains.down_px_per_mm
        self._face_row = ref.image[1]
        self._risen_from = 0.0
        self._looking = False
        self.want_frame_after()
        self.motion.move_to(self.c.wrist.x, 0.0)
        self.motion.move_to(self.c.wrist.z, 0.0)
        self.set_phase(self.Phase.MOVING, 10.0)

    def _tip_too_low(self) -> bool | None:
        """Whether the newest frame shows the tip below the watch row (None: no new frame)."""
        try:
            frame = self.fresh_frame()
        except DeviceTimeout:
            return None  # no frame yet: nothing seen (the contact guard still watches the force)
        if frame is None:
            return None
        h, w = frame.image.shape
        half = self.params["window_px"]
        x0, x1 = max(0.0, self._col - half), min(w - 1.0, self._col + half)
        y1 = min(h - 1.0, self._face_row)
        if x1 - x0 < 3 or y1 < 3:
            return False
        obs = vision.find_pin(frame.image, roi=vision.Window(x0, 0.0, x1, y1))
        self._seen_row = None if obs is None else float(obs.tip[1])
        return obs is not None and obs.tip[1] > self._limit_row

    def _stop_descent(self) -> Status:
        self.c.robot.stop()
        self.log.warning("%s: tip seen at row %.1f, below the watch row %.1f: stopping the descent", self.name,
                         self._seen_row or math.nan, self._limit_row)
        self.set_phase(self.Phase.STOPPING, 2.0)
        return Status.RUNNING

    def on_moving(self) -> Status:
        """Walk the plan, watching for a tip seen too low."""
        if len(self._plan) < 3 and self._tip_too_low():  # from the first move on
            return self._stop_descent()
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
        speed = min(self.params["near_speed"], self.contact_speed_limit(ref=self.get_input("reference")))
        self.motion.move_to(self.c.robot.y, self._start_y, speed)
        self.set_phase(self.Phase.APPROACHING, 10.0 + 20.0 / speed)
        return Status.RUNNING

    def on_approaching(self) -> Status:
        """Slowly down the last zone to the start height; at rest, one look confirms the tip is not too low."""
        too_low = self._tip_too_low()
        if too_low:
            return self._stop_descent()
        if self.c.robot.y.state() is not MotionState.IDLE:
            return Status.RUNNING
        if not self._looking:
            self._looking = True
            self.want_frame_after()
            return Status.RUNNING
        return Status.RUNNING if too_low is None else Status.SUCCESS

    def on_stopping(self) -> Status:
        """Once at rest, rise (watching) until the tip is seen above the watch row."""
        if not self.robot_idle():
            return Status.RUNNING
        y = self.c.robot.y
        self._risen_from = y.position()
        self.motion.move_to(y, y.position() + self.params["max_rise_mm"], self.params["rise_speed"])
        self.want_frame_after()
        self.set_phase(self.Phase.RISING, 5.0 + self.params["max_rise_mm"] / self.params["rise_speed"])
        return Status.RUNNING

    def on_rising(self) -> Status:
        """Rise until a frame shows the tip above the watch row; fail at the end of the rise."""
        too_low = self._tip_too_low()
        y = self.c.robot.y
        if too_low is False:
            y.stop()
            self.set_phase(self.Phase.SETTLING, 2.0)
            return Status.RUNNING
        if y.state() is MotionState.IDLE:
            return self.fail(
                f"the pin's tip is still seen below strip 1 after rising {self.params['max_rise_mm']:.0f} mm: "
                f"the pin is much longer than the job's pin_length_max ({self._length_max:g} mm)")
        return Status.RUNNING

    def on_settling(self) -> Status:
        """At rest above strip 1 (the pin is longer than the job said: descend_to_strip takes it from here)."""
        if not self.robot_idle():
            return Status.RUNNING
        rose = self.c.robot.y.position() - self._risen_from
        self.feedback_message = (f"the tip was seen below strip 1: rose {rose:.1f} mm (the pin is longer than "
                                 f"the job's pin_length_max {self._length_max:g} mm)")
        self.log.warning("%s: %s", self.name, self.feedback_message)
        return Status.SUCCESS
