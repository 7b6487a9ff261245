"""The fake axis: latency, speed, soft limits, stop, faults and stalls, on the cell's clock."""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pinsert.base.clock import Clock
from pinsert.base.errors import DeviceFault, SafetyStop
from pinsert.hal.interfaces import (
    Axis,
    MotionState,
)
from pinsert.hal.mock.recording import _EPS, Call, MockDevice, recorded

log = logging.getLogger(__name__)

__all__ = ["MockAxis"]


@dataclass
class _Command:
    t: float
    kind: str  # "move" | "jog" | "stop"
    target: float = 0.0
    speed: float = 0.0


class MockAxis(MockDevice, Axis):
    """A fake axis moving at constant speed on the cell's clock.

    A command takes effect after ``command_latency`` (the axis reports MOVING meanwhile), a
    stop after ``stop_latency`` (STOPPING meanwhile); commands take effect in the order they
    were sent. Velocity changes are immediate once a command takes effect. A jog stops at the
    soft limit it runs into.

    Args:
        name: e.g. ``robot.y``.
        clock: The cell's clock.
        max_speed: Top speed (units/s); faster requests are clamped to it.
        limits: Soft travel limits (min, max); targets outside are refused with SafetyStop.
        position: Initial position.
        command_latency: Seconds from a move/jog call to the start of motion.
        stop_latency: Seconds from a stop call to the axis at rest.
        unit: ``"mm"`` or ``"deg"``, for messages.
    """

    QUERIES = frozenset({"position", "velocity", "state"})

    def __init__(
        self,
        name: str,
        clock: Clock,
        *,
        max_speed: float = 20.0,
        limits: tuple[float, float] = (-50.0, 50.0),
        position: float = 0.0,
        command_latency: float = 0.005,
        stop_latency: float = 0.005,
        unit: str = "mm",
    ) -> None:
        super().__init__(name, clock)
        if max_speed <= 0:
            raise ValueError(f"{name}: max_speed must be > 0, got {max_speed}")
        if limits[0] >= limits[1]:
            raise ValueError(f"{name}: limits must be (min, max) with min < max, got {limits}")
        if not limits[0] <= position <= limits[1]:
            raise ValueError(f"{name}: initial position {position} is outside the limits {limits}")
        if command_latency < 0 or stop_latency < 0:
            raise ValueError(f"{name}: latencies must be >= 0")
        self._max_speed = float(max_speed)
        self._limits = (float(limits[0]), float(limits[1]))
        self.command_latency = float(command_latency)
        self.stop_latency = float(stop_latency)
        self.unit = unit
        self._t = clock.now()
        self._pos = float(position)
        self._vel = 0.0
        self._target: float | None = None
        self._queue: list[_Command] = []
        self._fault: str | None = None
        self._fault_at: tuple[float, str] | None = None
        self._stall_at: float | None = None
        self._stalled = False
        self._watchers: list[Callable[[float, float], None]] = []
        self._trace: list[tuple[float, float, float]] = [(self._t, self._pos, 0.0)]

    # -- interface -----------------------------------------------------------------------

    @property
    def max_speed(self) -> float:
        """Top speed in units per second."""
        return self._max_speed

    @property
    def limits(self) -> tuple[float, float]:
        """Soft travel limits (min, max)."""
        return self._limits

    def check_target(self, target: float) -> None:
        """Raise SafetyStop when ``target`` lies outside the soft limits (nothing is recorded)."""
        lo, hi = self._limits
        if not math.isfinite(target) or target < lo - _EPS or target > hi + _EPS:
            raise SafetyStop(
                self.name, f"target {target:g} {self.unit} is outside the travel limits [{lo:g}, {hi:g}] {self.unit}"
            )

    def _check_can_move(self) -> None:
        self._sync()
        if self._fault is not None:
            raise DeviceFault(self.name, f"axis is in FAULT ({self._fault}); call reset() first")

    @recorded
    def move_to(self, target: float, speed: float | None = None) -> None:
        """Start a move to ``target`` at ``speed`` (default: top speed)."""
        self._check_can_move()
        self.check_target(target)
        v = self._checked_speed(speed)
        self._enqueue(_Command(0.0, "move", float(target), v), self.command_latency)

    @recorded
    def jog(self, velocity: float) -> None:
        """Start moving at ``velocity`` (signed) until stopped or a limit is reached."""
        self._check_can_move()
        if not math.isfinite(velocity):
            raise DeviceFault(self.name, f"jog velocity must be finite, got {velocity}")
        v = max(-self._max_speed, min(self._max_speed, float(velocity)))
        self._enqueue(_Command(0.0, "jog", 0.0, v), self.command_latency)

    @recorded
    def stop(self) -> None:
        """Stop after the stop latency (STOPPING until then, even from rest)."""
        self._sync()
        self._enqueue(_Command(0.0, "stop"), self.stop_latency)

    @recorded
    def position(self) -> float:
        """The position at the current cell time."""
        self._sync()
        return self._pos

    @recorded
    def velocity(self) -> float:
        """The velocity at the current cell time (0 while stalled)."""
        self._sync()
        return 0.0 if self._stalled else self._vel

    @recorded
    def state(self) -> MotionState:
        """IDLE, MOVING (also while a command waits out its latency), STOPPING or FAULT."""
        self._sync()
        if self._fault is not None:
            return MotionState.FAULT
        pending_motion = any(c.kind != "stop" for c in self._queue)
        in_motion = self._target is not None or self._vel != 0.0
        if any(c.kind == "stop" for c in self._queue):
            return MotionState.STOPPING  # until the stop takes effect, even from rest (as the simulated axis)
        if in_motion or pending_motion:
            return MotionState.MOVING
        return MotionState.IDLE

    @recorded
    def reset(self) -> None:
        """Clear a fault or stall; the axis is at rest afterwards."""
        self._sync()
        self._fault = None
        self._fault_at = None
        self._stall_at = None
        self._stalled = False
        self._queue.clear()
        self._target = None
        self._vel = 0.0
        self._mark()

    # -- scripting -----------------------------------------------------------------------

    def script_fault(self, message: str = "drive alarm (scripted)", *, at: float | None = None) -> None:
        """Fault at cell time ``at`` (default now): the axis halts, reports FAULT, refuses motion until reset()."""
        self._sync()
        t = self.clock.now() if at is None else at
        if t <= self.clock.now() + _EPS:
            self._apply_fault(message)
            self._mark()
        else:
            self._fault_at = (t, message)

    def script_stall(self, *, at: float | None = None) -> None:
        """Stall from cell time ``at`` (default now): the position freezes but a motion never ends.

        The axis keeps reporting MOVING (as a servo that cannot reach its target) until it is
        stopped; later motions stall too, until :meth:`reset`.
        """
        self._sync()
        t = self.clock.now() if at is None else at
        if t <= self.clock.now() + _EPS:
            self._stalled = True
            self._mark()
        else:
            self._stall_at = t

    def watch(self, callback: Callable[[float, float], None]) -> None:
        """Call ``callback(p_from, p_to)`` for every stretch of travel (the platform's beams use it)."""
        self._watchers.append(callback)

    def rezero(self) -> None:
        """Declare the current position zero (the limits stay where they are, in the new frame)."""
        self._sync()
        shift = self._pos
        self._pos = 0.0
        if self._target is not None:
            self._target -= shift
        for c in self._queue:
            if c.kind == "move":
                c.target -= shift
        self._trace = [(t, p - shift, v) for t, p, v in self._trace]
        self._mark()

    def position_at(self, t: float) -> float:
        """The position the axis had at cell time ``t`` (at most now; not recorded).

        For scripts that depend on motion, e.g. a force that rises once the robot is low
        enough: ``force.script(lambda t: 3.0 if robot.y.position_at(t) < -2.0 else 0.0)``.
        """
        self._sync()
        if t >= self._t:
            return self._pos
        i = bisect.bisect_right(self._trace, t, key=lambda e: e[0]) - 1
        if i < 0:
            return self._trace[0][1]
        t0, p0, v0 = self._trace[i]
        return p0 + v0 * (t - t0)

    def _mark(self) -> None:
        self._trace.append((self._t, self._pos, 0.0 if self._stalled else self._vel))
        if len(self._trace) > 20_000:
            del self._trace[:10_000]

    @property
    def target(self) -> float | None:
        """The target of the move under way, if any."""
        self._sync()
        return self._target

    # -- assertions ----------------------------------------------------------------------

    def assert_stopped(self, since: float | None = None) -> Call:
        """Assert that stop() was called (since ``since``) and no motion was asked for after it.

        Returns:
            The last stop call.
        """
        stops = [c for c in self.calls_to("stop") if since is None or c.t >= since - _EPS]
        if not stops:
            raise AssertionError(f"expected {self.name}.stop() to be called; recorded:\n" + self._record_text())
        last = stops[-1]
        later = [c for c in self.calls[self.calls.index(last) + 1 :] if c.method in ("move_to", "jog")]
        if later:
            raise AssertionError(f"{self.name} was stopped at t={last.t:.4f} but asked to move again: {later[0]}")
        return last

    def assert_not_moving(self) -> None:
        """Assert that the axis is at rest now (IDLE, nothing pending)."""
        s = self.state()
        if s is not MotionState.IDLE:
            raise AssertionError(f"expected {self.name} to be IDLE at t={self.clock.now():.4f}, it is {s.name}")

    # -- kinematics ----------------------------------------------------------------------

    def _checked_speed(self, speed: float | None) -> float:
        if speed is None:
            return self._max_speed
        if not math.isfinite(speed) or speed <= 0:
            raise DeviceFault(self.name, f"speed must be a number > 0, got {speed}")
        if speed > self._max_speed:
            log.debug("%s: speed %g clamped to %g", self.name, speed, self._max_speed)
        return min(float(speed), self._max_speed)

    def _enqueue(self, cmd: _Command, latency: float) -> None:
        t = self.clock.now() + latency
        if self._queue:
            t = max(t, self._queue[-1].t)
        cmd.t = t
        self._queue.append(cmd)
        self._sync()

    def _sync(self) -> None:
        self._advance(self.clock.now())

    def _travel(self, t_to: float) -> None:
        if t_to <= self._t:
            return
        if self._vel != 0.0 and not self._stalled:
            p0 = self._pos
            self._pos = p0 + self._vel * (t_to - self._t)
            for w in self._watchers:
                w(p0, self._pos)
        self._t = t_to

    def _apply_fault(self, message: str) -> None:
        self._fault = message
        self._fault_at = None
        self._vel = 0.0
        self._target = None
        self._queue.clear()
        log.debug("%s: fault: %s", self.name, message)

    def _advance(self, t_end: float) -> None:
        for _ in range(10_000):
            events: list[tuple[float, str]] = []
            if self._queue:
                events.append((self._queue[0].t, "command"))
            if self._fault_at is not None:
                events.append((self._fault_at[0], "fault"))
            if self._stall_at is not None:
                events.append((self._stall_at, "stall"))
            if self._vel != 0.0 and not self._stalled:
                if self._target is not None:
                    events.append((self._t + abs(self._target - self._pos) / abs(self._vel), "arrive"))
                else:
                    edge = self._limits[1] if self._vel > 0 else self._limits[0]
                    events.append((self._t + max(0.0, (edge - self._pos) / self._vel), "limit"))
            if not events:
                break
            t_next, kind = min(events)
            if t_next > t_end:
                break
            self._travel(max(t_next, self._t))
            if kind == "arrive":
                assert self._target is not None
                self._pos, self._vel, self._target = self._target, 0.0, None
            elif kind == "limit":
                self._pos = self._limits[1] if self._vel > 0 else self._limits[0]
                self._vel = 0.0
                log.debug("%s: jog stopped at the soft limit %g", self.name, self._pos)
            elif kind == "fault":
                assert self._fault_at is not None
                self._apply_fault(self._fault_at[1])
            elif kind == "stall":
                self._stall_at = None
                self._stalled = True
            else:
                self._execute(self._queue.pop(0))
            self._mark()
        self._travel(t_end)

    def _execute(self, cmd: _Command) -> None:
        if self._fault is not None:
            return
        if cmd.kind == "stop":
            self._vel, self._target = 0.0, None
        elif cmd.kind == "move":
            if abs(cmd.target - self._pos) <= _EPS:
                self._pos, self._vel, self._target = cmd.target, 0.0, None
            else:
                self._target = cmd.target
                self._vel = math.copysign(cmd.speed, cmd.target - self._pos)
        else:
            lo, hi = self._limits
            blocked = (cmd.speed > 0 and self._pos >= hi - _EPS) or (cmd.speed < 0 and self._pos <= lo + _EPS)
            self._target = None
            self._vel = 0.0 if blocked else cmd.speed


def _axis(name: str, clock: Clock, spec: Mapping[str, Any] | None, **defaults: Any) -> MockAxis:
    return MockAxis(name, clock, **{**defaults, **dict(spec or {})})
