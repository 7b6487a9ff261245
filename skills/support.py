"""Building blocks the procedure's skills share: motion bookkeeping, fresh frames, servoing.

Nothing here blocks: each helper is stepped once per tick by the skill that owns it.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from pinsert.base.errors import HalError
from pinsert.hal.interfaces import Axis, Camera, Frame, MotionState

log = logging.getLogger(__name__)


class MotionOwner:
    """Remembers which axes a skill set moving, so that ``terminate()`` can stop exactly those."""

    def __init__(self) -> None:
        self._axes: dict[int, Axis] = {}

    def started(self, axis: Axis) -> Axis:
        """Note that ``axis`` was commanded; returns it for chaining."""
        self._axes[id(axis)] = axis
        return axis

    def move_to(self, axis: Axis, target: float, speed: float | None = None) -> None:
        """Command a move and remember the axis."""
        self.started(axis).move_to(target, speed)

    def jog(self, axis: Axis, velocity: float) -> None:
        """Command a jog and remember the axis."""
        self.started(axis).jog(velocity)

    def stop_all(self) -> list[str]:
        """Stop every axis this owner started; returns the errors met (stopping goes on)."""
        errors: list[str] = []
        for axis in self._axes.values():
            try:
                if axis.state() in (MotionState.MOVING, MotionState.STOPPING):
                    axis.stop()
            except HalError as exc:
                errors.append(str(exc))
                with contextlib.suppress(HalError):
                    axis.stop()
        self._axes.clear()
        return errors

    def all_idle(self) -> bool:
        """Whether every axis this owner started is at rest (IDLE or FAULT)."""
        return all(a.state() in (MotionState.IDLE, MotionState.FAULT) for a in self._axes.values())

    def faulted(self) -> Axis | None:
        """The first owned axis in FAULT, if any."""
        for a in self._axes.values():
            if a.state() is MotionState.FAULT:
                return a
        return None


class FrameGate:
    """Hands out each camera frame once, optionally only frames exposed after a time.

    A camera whose newest frame is too old raises DeviceTimeout from ``latest()`` itself, so
    :meth:`poll` passes that on (the skill then fails with the camera's message).

    Args:
        camera: The camera.
    """

    def __init__(self, camera: Camera) -> None:
        self.camera = camera
        self._last_number = -1
        self._not_before = -math.inf

    def require_after(self, t: float) -> None:
        """Only accept frames whose exposure started at or after ``t``."""
        self._not_before = t
        self._last_number = -1

    def poll(self) -> Frame | None:
        """The newest frame if it is new (and late enough), else None."""
        frame = self.camera.latest()
        if frame.number == self._last_number or frame.timestamp < self._not_before:
            return None
        self._last_number = frame.number
        return frame


class AxisTrack:
    """Samples an axis each tick so its position at a frame's exposure time can be found."""

    def __init__(self, axis: Axis, maxlen: int = 4096) -> None:
        self.axis = axis
        self._t: deque[float] = deque(maxlen=maxlen)
        self._x: deque[float] = deque(maxlen=maxlen)

    def sample(self, now: float) -> float:
        """Record and return the axis position now."""
        x = self.axis.position()
        if self._t and now <= self._t[-1]:
            self._x[-1] = x
        else:
            self._t.append(now)
            self._x.append(x)
        return x

    def at(self, t: float) -> float:
        """Position at time ``t`` (linear interpolation; clamped to the recorded span)."""
        if not self._t:
            return self.axis.position()
        if t <= self._t[0]:
            return self._x[0]
        if t >= self._t[-1]:
            return self._x[-1]
        # search from the end: frames are recent
        i = len(self._t) - 1
        while i > 0 and self._t[i - 1] > t:
            i -= 1
        t0, t1 = self._t[i - 1], self._t[i]
        x0, x1 = self._x[i - 1], self._x[i]
        return x0 + (x1 - x0) * (t - t0) / (t1 - t0) if t1 > t0 else x1


class ServoState(Enum):
    """Where an :class:`ImageServo` is."""

    SEEKING = "seeking"
    TRACKING = "tracking"
    SETTLING = "settling"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class ServoSettings:
    """How one image servo approaches its target.

    Attributes:
        fast_speed: Approach speed, axis units/s.
        creep_speed: Speed within ``creep_px`` of the target.
        creep_px: Distance (px) from the target at which to creep.
        seek_speed: Speed while the feature is not yet seen (0: do not seek, fail instead).
        tolerance_px: Done when the residual measured at rest is within this.
        max_corrections: Look-and-move corrections at rest before giving up on the tolerance.
        max_travel: Travel (axis units) from the start beyond which the servo fails.
        lost_frames: Consecutive frames without the feature (after it was seen) that fail.
        rest_frames: Frames at rest whose mean measurement judges the residual (sensor noise
            in one frame is a large part of a 0.1 px tolerance).
    """

    fast_speed: float
    creep_speed: float
    creep_px: float = 6.0
    seek_speed: float = 0.0
    tolerance_px: float = 0.15
    max_corrections: int = 4
    max_travel: float = 50.0
    lost_frames: int = 5
    rest_frames: int = 3


class ImageServo:
    """Drives one axis until a measured image coordinate reaches a target.

    Each new frame gives a measurement taken at the frame's exposure time. The axis
    position at that time (from :class:`AxisTrack`) and the gain (image px per axis unit,
    first from the reference teach, then refined from the measurements themselves) predict
    where the feature is *now*; the axis is commanded to the position that puts it on the
    target, at the fast speed when far and the creep speed when near. Because the axis is
    commanded to a position (not a velocity), its own deceleration plans the stop, and the
    frame latency is taken out by the prediction. At rest, a final look-and-move removes the
    remaining sub-pixel error.

    Args:
        axis: The axis to drive.
        gain: Image px per axis unit (signed: the image coordinate's change per unit of
            positive axis motion).
        measure: Returns the image coordinate in a frame, or None when the feature is absent.
        target: The image coordinate to reach.
        settings: Speeds and tolerances.
        owner: Records the motion so the skill's terminate() can stop it.
        seek_direction: +1 or -1: where to move while the feature is not yet seen.
    """

    def __init__(
        self,
        axis: Axis,
        gain: float,
        measure: Callable[[Frame], float | None],
        target: float,
        settings: ServoSettings,
        owner: MotionOwner,
        seek_direction: float = 0.0,
    ) -> None:
        if gain == 0 or not math.isfinite(gain):
            raise ValueError(f"servo gain must be finite and non-zero, got {gain}")
        self.axis = axis
        self.gain = gain
        self.measure = measure
        self.target = target
        self.s = settings
        self.owner = owner
        self.seek_direction = seek_direction
        self.track = AxisTrack(axis)
        self.state = ServoState.SEEKING
        self.reason = ""
        self.start_pos = axis.position()
        self.last_value: float | None = None
        self.last_frame_time = -math.inf
        self.residual = math.nan
        self.corrections = 0
        self.frames = 0
        self._commanded: tuple[float, float] | None = None
        self._samples: deque[tuple[float, float]] = deque(maxlen=64)
        self._missing = 0
        self._rest_since = math.inf
        self._rest_values: list[float] = []

    # -- the loop -------------------------------------------------------------------------
    def step(self, now: float, frame: Frame | None) -> ServoState:
        """Advance one tick; ``frame`` is a new frame or None."""
        if self.state in (ServoState.DONE, ServoState.FAILED):
            return self.state
        pos = self.track.sample(now)
        if abs(pos - self.start_pos) > self.s.max_travel:
            return self._fail(f"travelled {abs(pos - self.start_pos):.1f} without reaching the target")
        axis_state = self.axis.state()
        if axis_state is MotionState.FAULT:
            return self._fail(f"{self.axis.name} faulted")
        moving = axis_state in (MotionState.MOVING, MotionState.STOPPING)
        if (
            self.state is ServoState.TRACKING
            and self._commanded is not None
            and not moving
            and abs(pos - self._commanded[0]) < 1e-3
        ):
            self._settle(now)
        if frame is None:
            return self.state
        self.frames += 1
        value = self.measure(frame)
        if value is None:
            return self._on_missing()
        self._missing = 0
        pos_f = self.track.at(frame.timestamp)
        self._learn(pos_f, value)
        self.last_value = value
        self.last_frame_time = frame.timestamp
        if self.state is ServoState.SETTLING:
            if moving or frame.timestamp < self._rest_since:
                return self.state
            return self._at_rest(value, pos)
        # the value predicted now, and where the axis must go to put it on the target
        predicted = value + self.gain * (pos - pos_f)
        error = self.target - predicted
        goal = pos + error / self.gain
        speed = self.s.creep_speed if abs(error) <= self.s.creep_px else self.s.fast_speed
        self.state = ServoState.TRACKING
        if not moving and abs(error) <= self.s.tolerance_px:
            self._settle(now)
            return self.state
        if self._frozen():
            return self._fail("the measured image stopped following the axis (frozen measurement)")
        lo, hi = self.axis.limits
        if not lo <= goal <= hi:
            return self._fail(f"the target needs {self.axis.name} at {goal:.2f}, outside its travel [{lo:g}, {hi:g}]")
        if (
            self._commanded is None
            or abs(goal - self._commanded[0]) * abs(self.gain) > 0.05
            or speed != self._commanded[1]
        ):
            self.owner.move_to(self.axis, goal, speed)
            self._commanded = (goal, speed)
        return self.state

    def _frozen(self, frames: int = 6) -> bool:
        """Whether the last measurements stood still while the axis moved several pixels' worth."""
        if len(self._samples) < frames:
            return False
        recent = list(self._samples)[-frames:]
        moved_px = (max(p for p, _ in recent) - min(p for p, _ in recent)) * abs(self.gain)
        spread = max(v for _, v in recent) - min(v for _, v in recent)
        return moved_px > 6.0 and spread < 0.1 * moved_px

    # -- internals ------------------------------------------------------------------------
    def _settle(self, now: float) -> None:
        self.state = ServoState.SETTLING
        self._rest_since = now
        self._rest_values = []

    def _at_rest(self, value: float, pos: float) -> ServoState:
        self._rest_values.append(value)
        if len(self._rest_values) < self.s.rest_frames:
            return self.state
        value = sum(self._rest_values) / len(self._rest_values)
        self._rest_values = []
        error = self.target - value
        self.residual = error
        if abs(error) <= self.s.tolerance_px:
            self.state = ServoState.DONE
            return self.state
        if self.corrections >= self.s.max_corrections:
            if abs(error) <= max(3 * self.s.tolerance_px, 0.5):
                self.state = ServoState.DONE
                self.reason = f"residual {error:+.2f} px after {self.corrections} corrections"
                return self.state
            return self._fail(f"residual {error:+.2f} px after {self.corrections} corrections")
        self.corrections += 1
        goal = pos + error / self.gain
        self.owner.move_to(self.axis, goal, self.s.creep_speed)
        self._commanded = (goal, self.s.creep_speed)
        self.state = ServoState.TRACKING
        return self.state

    def _on_missing(self) -> ServoState:
        if self.last_value is None:
            if self.s.seek_speed <= 0 or self.seek_direction == 0:
                return self._fail("feature not visible")
            if self._commanded is None:
                self.owner.jog(self.axis, self.seek_direction * self.s.seek_speed)
                self._commanded = (math.inf * self.seek_direction, self.s.seek_speed)
            return self.state
        self._missing += 1
        if self._missing >= self.s.lost_frames:
            self.owner.stop_all()
            return self._fail(f"feature lost for {self._missing} frames")
        return self.state

    def _learn(self, pos: float, value: float) -> None:
        """Refine the gain from (axis position, measurement) pairs once they span enough."""
        self._samples.append((pos, value))
        if len(self._samples) < 4:
            return
        ps = [p for p, _ in self._samples]
        span = max(ps) - min(ps)
        if span * abs(self.gain) < 8.0:  # less than 8 px of motion: too little to refine
            return
        n = len(self._samples)
        mp = sum(ps) / n
        mv = sum(v for _, v in self._samples) / n
        sxx = sum((p - mp) ** 2 for p in ps)
        sxy = sum((p - mp) * (v - mv) for p, v in self._samples)
        if sxx <= 0:
            return
        slope = sxy / sxx
        if slope * self.gain > 0 and 0.5 < slope / self.gain < 2.0:
            self.gain = slope

    def _fail(self, reason: str) -> ServoState:
        self.reason = reason
        self.state = ServoState.FAILED
        self.owner.stop_all()
        return self.state
