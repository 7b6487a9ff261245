"""Fakes of the robot (three axes), the wrist (two) and the gripper."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from pinsert.base.clock import Clock, SimClock
from pinsert.base.errors import DeviceFault
from pinsert.hal.interfaces import (
    Gripper,
    GripperState,
    MotionState,
    Robot,
    Vec3,
    Wrist,
)
from pinsert.hal.mock.axes import MockAxis, _axis
from pinsert.hal.mock.recording import _EPS, MockDevice, recorded

__all__ = ["MockGripper", "MockRobot", "MockWrist"]


class MockRobot(MockDevice, Robot):
    """A fake robot of three :class:`MockAxis` (``x``, ``y`` vertical, ``z``).

    Args:
        name: Device name (axes are ``<name>.x`` ...).
        clock: The cell's clock.
        x: Options of :class:`MockAxis` for the x axis (default 200 mm/s, +-300 mm).
        y: Options for the vertical axis (default 50 mm/s, -50..300 mm).
        z: Options for the z axis (default 200 mm/s, +-300 mm).
        latency: Default command and stop latency of the three axes.
    """

    QUERIES = frozenset({"position", "state"})

    def __init__(
        self,
        name: str = "robot",
        clock: Clock | None = None,
        *,
        x: Mapping[str, Any] | None = None,
        y: Mapping[str, Any] | None = None,
        z: Mapping[str, Any] | None = None,
        latency: float = 0.005,
    ) -> None:
        clock = clock or SimClock()
        super().__init__(name, clock)
        lat = {"command_latency": latency, "stop_latency": latency}
        self.x: MockAxis = _axis(f"{name}.x", clock, x, max_speed=200.0, limits=(-300.0, 300.0), **lat)
        self.y: MockAxis = _axis(f"{name}.y", clock, y, max_speed=50.0, limits=(-50.0, 300.0), **lat)
        self.z: MockAxis = _axis(f"{name}.z", clock, z, max_speed=200.0, limits=(-300.0, 300.0), **lat)

    @property
    def axes(self) -> tuple[MockAxis, MockAxis, MockAxis]:
        """``(x, y, z)``."""
        return (self.x, self.y, self.z)

    @recorded
    def move_to(self, target: Vec3, speed: float | None = None) -> None:
        """Start a coordinated straight-line move (every axis arrives together).

        The path speed is ``speed`` (default: the fastest every axis allows). A target outside
        any axis's limits is refused before any axis moves.
        """
        for axis, value in zip(self.axes, target.as_tuple(), strict=True):
            axis._sync()
            if axis._fault is not None:
                raise DeviceFault(self.name, f"axis {axis.name} is in FAULT ({axis._fault}); call reset() first")
            axis.check_target(value)
        if speed is not None and (not math.isfinite(speed) or speed <= 0):
            raise DeviceFault(self.name, f"speed must be a number > 0, got {speed}")
        here = Robot.position(self)
        delta = [abs(a - b) for a, b in zip(target.as_tuple(), here.as_tuple(), strict=True)]
        length = math.sqrt(sum(d * d for d in delta))
        path_speed = speed if speed is not None else math.inf
        for axis, d in zip(self.axes, delta, strict=True):
            if d > _EPS:
                path_speed = min(path_speed, axis.max_speed * length / d)
        for axis, value, d in zip(self.axes, target.as_tuple(), delta, strict=True):
            # Every axis gets the move (one not travelling holds its place, ending any jog).
            axis_speed = min(axis.max_speed, path_speed * d / length) if d > _EPS else axis.max_speed
            axis.move_to(value, max(axis_speed, 1e-6))

    @recorded
    def position(self) -> Vec3:
        """The end effector's reference point."""
        return Vec3(self.x.position(), self.y.position(), self.z.position())

    @recorded
    def state(self) -> MotionState:
        """The combined state of the three axes."""
        return Robot.state(self)

    @recorded
    def stop(self) -> None:
        """Stop every axis."""
        Robot.stop(self)

    def reset(self) -> None:
        """Reset every axis."""
        for a in self.axes:
            a.reset()

    def assert_stopped(self, since: float | None = None) -> None:
        """Assert that every axis that was asked to move was stopped afterwards."""
        for a in self.axes:
            if a.calls_to("move_to") or a.calls_to("jog"):
                a.assert_stopped(since)

    def close(self) -> None:
        """Close the robot and its axes."""
        for a in self.axes:
            a.close()
        super().close()


class MockWrist(MockDevice, Wrist):
    """A fake wrist: two lead-screw :class:`MockAxis` ``x`` and ``z`` (20 mm/s, +-30 mm, as the simulated cell)."""

    QUERIES = frozenset({"state"})

    def __init__(
        self,
        name: str = "wrist",
        clock: Clock | None = None,
        *,
        x: Mapping[str, Any] | None = None,
        z: Mapping[str, Any] | None = None,
        latency: float = 0.005,
    ) -> None:
        clock = clock or SimClock()
        super().__init__(name, clock)
        lat = {"command_latency": latency, "stop_latency": latency}
        self.x: MockAxis = _axis(f"{name}.x", clock, x, max_speed=20.0, limits=(-30.0, 30.0), **lat)
        self.z: MockAxis = _axis(f"{name}.z", clock, z, max_speed=20.0, limits=(-30.0, 30.0), **lat)

    @recorded
    def stop(self) -> None:
        """Stop both axes."""
        Wrist.stop(self)

    @recorded
    def state(self) -> MotionState:
        """The combined state of both axes."""
        return Wrist.state(self)

    def close(self) -> None:
        """Close the wrist and its axes."""
        self.x.close()
        self.z.close()
        super().close()


class MockGripper(MockDevice, Gripper):
    """Fake pneumatic fingers: MOVING for ``actuation_time`` after open/close, then OPEN/CLOSED.

    Args:
        name: Device name.
        clock: The cell's clock.
        actuation_time: Seconds the fingers take to open or close.
        initial: The state at start.
    """

    QUERIES = frozenset({"state"})

    def __init__(
        self,
        name: str = "gripper",
        clock: Clock | None = None,
        *,
        actuation_time: float = 0.15,
        initial: GripperState = GripperState.OPEN,
    ) -> None:
        super().__init__(name, clock or SimClock())
        if initial is GripperState.MOVING:
            raise ValueError("the initial gripper state must be OPEN or CLOSED")
        self.actuation_time = float(actuation_time)
        self._goal: GripperState = initial
        self._until = self.clock.now()
        self._stuck = False

    def _actuate(self, goal: GripperState) -> None:
        if goal is self._goal and self.clock.now() >= self._until:
            return
        self._goal = goal
        self._until = self.clock.now() + self.actuation_time

    @recorded
    def open(self) -> None:
        """Start opening."""
        self._actuate(GripperState.OPEN)

    @recorded
    def close_fingers(self) -> None:
        """Start closing."""
        self._actuate(GripperState.CLOSED)

    @recorded
    def state(self) -> GripperState:
        """OPEN, CLOSED, or MOVING while actuating (for ever, when scripted stuck)."""
        if self._stuck or self.clock.now() < self._until - _EPS:
            return GripperState.MOVING
        return self._goal

    def script_stuck(self, stuck: bool = True) -> None:
        """Make the fingers report MOVING for ever (a valve or finger jammed)."""
        self._stuck = stuck
