"""Fakes of every device of :mod:`pinsert.hal.interfaces`, for unit-testing skills.

Every fake obeys its interface and the error hierarchy of :mod:`pinsert.base.errors`, and
behaves like a real device where a skill could notice the difference:

* Motion is not instantaneous. An axis starts moving after its command latency, moves at
  its speed on the cell's clock, reports ``MOVING`` until it arrives, stops after its stop
  latency (``STOPPING`` meanwhile), refuses targets outside its limits with
  :class:`~pinsert.base.errors.SafetyStop` and can be scripted to fault, stall or time out.
* Sensors produce samples and frames at their rate, on the cell's clock: a camera frame
  exposed at ``n / fps`` is available one frame period later, so ``latest()`` raises
  :class:`~pinsert.base.errors.DeviceTimeout` until the first frame is read out, and when frames
  stop coming.

Every fake records what was asked of it (:attr:`MockDevice.calls`) and offers helpers to
assert on the record. Readings and frames are scripted with a fixed value, a sequence (one
element per sample or frame, the last one held) or a callable of the cell time.

Nothing here moves the clock: the test (or :func:`pinsert.hal.mock.fixtures.tick_until_done`)
advances the :class:`~pinsert.base.clock.SimClock` and the fakes compute their state lazily, exactly,
at the time they are asked.
"""

from __future__ import annotations

import bisect
import functools
import inspect
import itertools
import logging
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

import numpy as np
import numpy.typing as npt

from pinsert.base.clock import Clock, SimClock
from pinsert.base.errors import DeviceFault, DeviceTimeout, SafetyStop
from pinsert.hal.interfaces import (
    Axis,
    BeamEvents,
    Camera,
    Cell,
    Device,
    FixtureState,
    ForceSample,
    ForceSensor,
    Frame,
    Gripper,
    GripperState,
    Light,
    MotionState,
    Platform,
    Robot,
    StationPoses,
    Stations,
    Vec3,
    Wrist,
)

log = logging.getLogger(__name__)

__all__ = [
    "Call",
    "MockAxis",
    "MockCamera",
    "MockCell",
    "MockDevice",
    "MockForceSensor",
    "MockGripper",
    "MockLight",
    "MockPlatform",
    "MockRobot",
    "MockStations",
    "MockWrist",
    "make_mock_cell",
]

F = TypeVar("F", bound=Callable[..., Any])
_SEQUENCE = itertools.count()
_EPS = 1e-9

DEFAULT_POSES = StationPoses(
    fixture=Vec3(0.0, 0.0, 0.0),
    feeder=Vec3(60.0, 40.0, -40.0),
    led_rest=Vec3(-60.0, 40.0, -40.0),
    safe_height=60.0,
)
"""Station poses of the mock cell when none are given (those of ``configs/cells/mock.yaml``)."""


# --------------------------------------------------------------------------------------------
# Recording


@dataclass(frozen=True)
class Call:
    """One recorded call to a fake.

    Attributes:
        device: The device's name (``robot.y``, ``camera``, ...).
        method: The method name.
        args: Positional arguments as given.
        kwargs: Keyword arguments as given.
        params: Every argument by parameter name, defaults filled in.
        t: The cell time of the call.
        seq: A process-wide call counter (orders calls made at the same cell time).
    """

    device: str
    method: str
    args: tuple[Any, ...]
    kwargs: Mapping[str, Any]
    params: Mapping[str, Any]
    t: float
    seq: int = field(default_factory=lambda: next(_SEQUENCE))

    def __str__(self) -> str:
        parts = [repr(a) for a in self.args] + [f"{k}={v!r}" for k, v in self.kwargs.items()]
        return f"t={self.t:.4f} {self.device}.{self.method}({', '.join(parts)})"


def recorded(fn: F) -> F:
    """Decorate a fake's public method: record the call, raise a scripted error, then run it."""
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def wrapper(self: MockDevice, *args: Any, **kwargs: Any) -> Any:
        bound = signature.bind(self, *args, **kwargs)
        bound.apply_defaults()
        params = dict(bound.arguments)
        params.pop("self", None)
        self._record(Call(self.name, fn.__name__, tuple(args), dict(kwargs), params, self.clock.now()))
        if self._closed and fn.__name__ != "close":
            raise DeviceFault(self.name, f"{fn.__name__}() called after close()")
        self._raise_scripted(fn.__name__)
        return fn(self, *args, **kwargs)

    wrapper.__signature__ = signature  # type: ignore[attr-defined]
    return cast(F, wrapper)


@dataclass
class _ScriptedError:
    error: BaseException
    method: str | None
    at: float
    times: int | None


class MockDevice(Device):
    """Base of every fake: a name, the cell clock, the call record and scripted errors.

    Args:
        name: The device's name, used in error messages and in :class:`Call`.
        clock: The cell's clock (usually a :class:`~pinsert.base.clock.SimClock`).
    """

    QUERIES: frozenset[str] = frozenset()
    """Methods that only read state (listed by :meth:`commands` filters)."""

    def __init__(self, name: str, clock: Clock) -> None:
        self.name = name
        self.clock = clock
        self.calls: list[Call] = []
        self._errors: list[_ScriptedError] = []
        self._closed = False

    # -- recording -----------------------------------------------------------------------

    def _record(self, call: Call) -> None:
        self.calls.append(call)

    def _raise_scripted(self, method: str) -> None:
        now = self.clock.now()
        for entry in list(self._errors):
            if entry.method not in (None, method) or now < entry.at - _EPS:
                continue
            if entry.times is not None:
                entry.times -= 1
                if entry.times <= 0:
                    self._errors.remove(entry)
            raise entry.error

    def calls_to(self, method: str) -> list[Call]:
        """Every recorded call of ``method``, oldest first."""
        return [c for c in self.calls if c.method == method]

    def calls_since(self, t: float, method: str | None = None) -> list[Call]:
        """Recorded calls at cell time ``t`` or later (of ``method`` only, when given)."""
        return [c for c in self.calls if c.t >= t - _EPS and (method is None or c.method == method)]

    def commands(self) -> list[Call]:
        """Recorded calls that asked the device to do something (not mere queries)."""
        return [c for c in self.calls if c.method not in self.QUERIES]

    def last_call(self, method: str | None = None) -> Call | None:
        """The newest recorded call (of ``method``), or None."""
        for c in reversed(self.calls):
            if method is None or c.method == method:
                return c
        return None

    def reset_calls(self) -> None:
        """Forget the recorded calls."""
        self.calls.clear()

    def _matching(self, method: str, args: tuple[Any, ...], kwargs: dict[str, Any], since: float | None) -> list[Call]:
        fn = getattr(type(self), method, None)
        if fn is None or not callable(fn):
            raise AssertionError(f"{self.name} ({type(self).__name__}) has no method '{method}'")
        try:
            expected = inspect.signature(fn).bind_partial(self, *args, **kwargs).arguments
        except TypeError as exc:
            raise AssertionError(f"{self.name}.{method}: cannot match arguments {args} {kwargs}: {exc}") from None
        expected = {k: v for k, v in expected.items() if k != "self"}
        found = []
        for c in self.calls_to(method):
            if since is not None and c.t < since - _EPS:
                continue
            if all(k in c.params and c.params[k] == v for k, v in expected.items()):
                found.append(c)
        return found

    def _record_text(self) -> str:
        commands = self.commands()
        if not commands:
            return "  (no commands recorded)"
        return "\n".join(f"  {c}" for c in commands[-20:])

    def assert_called(
        self, method: str, *args: Any, times: int | None = None, since: float | None = None, **kwargs: Any
    ) -> Call:
        """Assert that ``method`` was called with these arguments (a subset, matched by name).

        Arguments compare with ``==``, so ``pytest.approx(...)`` works for floats.

        Args:
            method: The method name, e.g. ``"jog"``.
            *args: Expected positional arguments (bound to the method's parameters).
            times: If given, the exact number of matching calls.
            since: Only count calls at this cell time or later.
            **kwargs: Expected arguments by name.

        Returns:
            The newest matching call.

        Raises:
            AssertionError: with the recorded commands, when nothing matches.
        """
        found = self._matching(method, args, dict(kwargs), since)
        if not found or (times is not None and len(found) != times):
            want = ", ".join([repr(a) for a in args] + [f"{k}={v!r}" for k, v in kwargs.items()])
            count = f" {times} time(s)" if times is not None else ""
            raise AssertionError(
                f"expected {self.name}.{method}({want}) to be called{count}"
                f"{'' if since is None else f' since t={since}'}, found {len(found)} matching; recorded:\n"
                + self._record_text()
            )
        return found[-1]

    def assert_not_called(self, method: str, *args: Any, since: float | None = None, **kwargs: Any) -> None:
        """Assert that no call of ``method`` matches these arguments (any call, when none are given)."""
        found = self._matching(method, args, dict(kwargs), since)
        if found:
            listing = "\n".join(f"  {c}" for c in found)
            raise AssertionError(f"expected no call of {self.name}.{method}, found:\n{listing}")

    # -- scripted errors -----------------------------------------------------------------

    def script_error(
        self, error: BaseException, *, method: str | None = None, at: float | None = None, times: int | None = None
    ) -> None:
        """Make calls raise ``error``.

        Args:
            error: The exception to raise, e.g. ``DeviceTimeout("camera", "no answer")``.
            method: Only calls of this method (default: every recorded method but ``close``).
            at: From this cell time on (default: now).
            times: Raise this many times, then behave again (default: until :meth:`clear_errors`).
        """
        if method is not None and not callable(getattr(type(self), method, None)):
            raise ValueError(f"{self.name} ({type(self).__name__}) has no method '{method}'")
        if times is not None and times < 1:
            raise ValueError(f"times must be >= 1, got {times}")
        self._errors.append(_ScriptedError(error, method, self.clock.now() if at is None else at, times))

    def script_timeout(self, method: str | None = None, *, at: float | None = None, times: int | None = None) -> None:
        """Make calls raise a :class:`~pinsert.base.errors.DeviceTimeout` naming this device."""
        what = f"{method}()" if method else "the device"
        error = DeviceTimeout(self.name, f"no answer to {what} (scripted)")
        self.script_error(error, method=method, at=at, times=times)

    def clear_errors(self) -> None:
        """Forget every scripted error."""
        self._errors.clear()

    # -- lifecycle -----------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def describe(self) -> dict[str, Any]:
        """Name and backend of the fake."""
        return {"name": self.name, "backend": f"mock ({type(self).__name__})"}

    def close(self) -> None:
        """Release the fake (further calls raise DeviceFault). Safe to call twice."""
        if not self._closed:
            self.calls.append(Call(self.name, "close", (), {}, {}, self.clock.now()))
        self._closed = True


# --------------------------------------------------------------------------------------------
# Scripts of readings


_Source = Any


class _Script:
    """A scripted signal from a start time: a fixed value, a sequence, or a callable of time."""

    def __init__(self, source: _Source, start_index: int, single: Callable[[Any], bool]) -> None:
        self.start_index = start_index
        self.fn: Callable[[float], Any] | None = None
        self.seq: Sequence[Any] | None = None
        self.value: Any = None
        if callable(source):
            self.fn = source
        elif single(source):
            self.value = source
        else:
            seq = list(source)
            if not seq:
                raise ValueError("a scripted sequence must not be empty")
            self.seq = seq

    def at(self, index: int, t: float) -> Any:
        """The value of sample (or frame) number ``index`` taken at time ``t``."""
        if self.fn is not None:
            return self.fn(t)
        if self.seq is not None:
            i = min(max(index - self.start_index, 0), len(self.seq) - 1)
            return self.seq[i]
        return self.value


class _Timeline:
    """Scripts in force from given sample numbers on (the newest applies)."""

    def __init__(self, default: _Script) -> None:
        self._scripts: list[_Script] = [default]

    def add(self, script: _Script) -> None:
        self._scripts = [s for s in self._scripts if s.start_index < script.start_index] + [script]

    def at(self, index: int, t: float) -> Any:
        for s in reversed(self._scripts):
            if index >= s.start_index:
                return s.at(index, t)
        return self._scripts[0].at(index, t)


# --------------------------------------------------------------------------------------------
# Axes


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
        """Stop after the stop latency (a no-op once at rest)."""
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
        if any(c.kind == "stop" for c in self._queue) and (in_motion or pending_motion):
            return MotionState.STOPPING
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


# --------------------------------------------------------------------------------------------
# Robot, wrist, platform


def _axis(name: str, clock: Clock, spec: Mapping[str, Any] | None, **defaults: Any) -> MockAxis:
    return MockAxis(name, clock, **{**defaults, **dict(spec or {})})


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


class MockPlatform(MockDevice, Platform):
    """A fake rotating platform with two through-beams at scripted interruption angles.

    Beam ``i`` counts as interrupted when the platform's angle passes ``phi_i`` (given with
    :meth:`script_beams`, in the platform's own angle reading); :meth:`beams_blocked` is true
    within ``beam_width / 2`` of it.

    Args:
        name: Device name (the axis is ``<name>.axis``).
        clock: The cell's clock.
        axis: Options of the rotary :class:`MockAxis` (default 90 deg/s, -360..360 deg).
        radius: Rim radius of the beams, mm.
        beam_width: Angular width (deg) over which a beam reads blocked.
        latency: Command and stop latency of the axis.
    """

    QUERIES = frozenset({"beam_events", "beams_blocked", "radius"})

    def __init__(
        self,
        name: str = "platform",
        clock: Clock | None = None,
        *,
        axis: Mapping[str, Any] | None = None,
        radius: float = 5.0,
        beam_width: float = 1.0,
        latency: float = 0.005,
    ) -> None:
        clock = clock or SimClock()
        super().__init__(name, clock)
        lat = {"command_latency": latency, "stop_latency": latency}
        self.axis: MockAxis = _axis(
            f"{name}.axis", clock, axis, max_speed=90.0, limits=(-360.0, 360.0), unit="deg", **lat
        )
        self._radius = float(radius)
        self.beam_width = float(beam_width)
        self._phi: tuple[float | None, float | None] = (None, None)
        self._armed_from = self.axis.position()
        self._swept = (self._armed_from, self._armed_from)
        self.axis.watch(self._on_travel)

    def _on_travel(self, p0: float, p1: float) -> None:
        lo, hi = self._swept
        self._swept = (min(lo, p0, p1), max(hi, p0, p1))

    def script_beams(self, phi1: float | None, phi2: float | None) -> None:
        """Set the platform angles (deg) at which beam 1 and beam 2 are interrupted (None: never)."""
        self._phi = (phi1, phi2)

    @property
    def radius(self) -> float:
        """Rim radius of the beams, mm."""
        return self._radius

    @recorded
    def arm_beams(self) -> None:
        """Forget recorded interruptions; record anew from the current angle."""
        p = self.axis.position()
        self._armed_from = p
        self._swept = (p, p)

    @recorded
    def beam_events(self) -> BeamEvents:
        """The scripted angles that the platform passed since :meth:`arm_beams`."""
        now = self.axis.position()
        lo, hi = self._swept
        seen = [phi if phi is not None and lo - _EPS <= phi <= hi + _EPS else None for phi in self._phi]
        return BeamEvents(self._armed_from, now, seen[0], seen[1])

    @recorded
    def beams_blocked(self) -> tuple[bool, bool]:
        """Whether each beam is interrupted at the current angle."""
        p = self.axis.position()
        half = self.beam_width / 2
        b1, b2 = (phi is not None and abs(p - phi) <= half for phi in self._phi)
        return (b1, b2)

    @recorded
    def zero(self) -> None:
        """Declare the current angle zero; refused (DeviceFault) while the platform moves."""
        if self.axis.state() is not MotionState.IDLE:
            raise DeviceFault(self.name, "zero() needs the platform at rest")
        self.axis.rezero()
        self._armed_from = 0.0
        self._swept = (0.0, 0.0)

    def close(self) -> None:
        """Close the platform and its axis."""
        self.axis.close()
        super().close()


# --------------------------------------------------------------------------------------------
# Gripper, lights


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


class MockLight(MockDevice, Light):
    """A fake light; a level outside 0..1 is refused with DeviceFault."""

    QUERIES = frozenset({"is_on", "level"})

    def __init__(
        self, name: str = "light", clock: Clock | None = None, *, on: bool = False, level: float = 1.0
    ) -> None:
        super().__init__(name, clock or SimClock())
        self._on = bool(on)
        self._level = float(level)

    @recorded
    def set(self, on: bool, level: float | None = None) -> None:
        """Switch on or off; ``level`` (0..1) when given."""
        if level is not None:
            if not (math.isfinite(level) and 0.0 <= level <= 1.0):
                raise DeviceFault(self.name, f"level must be within 0..1, got {level}")
            self._level = float(level)
        self._on = bool(on)

    @recorded
    def is_on(self) -> bool:
        """Whether it is on."""
        return self._on

    @recorded
    def level(self) -> float:
        """The level it is set to."""
        return self._level


# --------------------------------------------------------------------------------------------
# Force sensors


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.floating | np.integer) and not isinstance(x, bool)


class MockForceSensor(MockDevice, ForceSensor):
    """A fake fingertip force sensor sampling a scripted force at its sample rate.

    Sample ``k`` is taken at ``k / sample_rate`` (cell time). ``latest()`` returns the newest
    sample taken by now; it raises DeviceTimeout when that sample is older than ``max_age``
    (samples stopped, see :meth:`script_silence`).

    Args:
        name: Device name, e.g. ``force1``.
        clock: The cell's clock.
        sample_rate: Samples per second.
        max_age: Oldest acceptable age of the latest sample, s.
        buffer_seconds: How much history the sensor keeps.
    """

    QUERIES = frozenset({"latest", "history"})

    def __init__(
        self,
        name: str = "force",
        clock: Clock | None = None,
        *,
        sample_rate: float = 1000.0,
        max_age: float = 0.05,
        buffer_seconds: float = 2.0,
    ) -> None:
        super().__init__(name, clock or SimClock())
        if sample_rate <= 0:
            raise ValueError(f"{name}: sample_rate must be > 0")
        self._rate = float(sample_rate)
        self.max_age = float(max_age)
        self.buffer_seconds = float(buffer_seconds)
        self._timeline = _Timeline(_Script(0.0, 0, _is_number))
        self._offset = 0.0
        self._silent_from: int | None = None

    @property
    def sample_rate(self) -> float:
        """Samples per second."""
        return self._rate

    def _index_at(self, t: float) -> int:
        return max(0, math.floor(t * self._rate + 1e-6))

    def script(self, source: float | Sequence[float] | Callable[[float], float]) -> None:
        """Script the force (N) from now on.

        Args:
            source: A fixed force; a sequence (one element per sample from the next sample on,
                the last held); or a callable of the sample's cell time returning the force.
        """
        if not (callable(source) or _is_number(source)):
            values = list(cast(Sequence[float], source))
            if not all(_is_number(v) for v in values):
                raise ValueError(f"{self.name}: a scripted force sequence must hold numbers, got {values!r}")
        start = math.ceil(self.clock.now() * self._rate - 1e-6)
        self._timeline.add(_Script(source, start, _is_number))

    def script_silence(self, *, at: float | None = None) -> None:
        """Stop producing samples from cell time ``at`` (default now); None later undoes it with :meth:`resume`."""
        self._silent_from = self._index_at(self.clock.now() if at is None else at)

    def resume(self) -> None:
        """Produce samples again after :meth:`script_silence`."""
        self._silent_from = None

    def _raw(self, k: int) -> float:
        t = k / self._rate
        value = self._timeline.at(k, t)
        if not _is_number(value) or not math.isfinite(float(value)):
            raise ValueError(f"{self.name}: scripted force at t={t:.4f} is {value!r}, not a finite number")
        return float(value)

    def _newest_index(self) -> int:
        k = self._index_at(self.clock.now())
        if self._silent_from is not None:
            k = min(k, self._silent_from)
        return k

    @recorded
    def latest(self) -> ForceSample:
        """The newest sample; DeviceTimeout when it is older than ``max_age``."""
        k = self._newest_index()
        t = k / self._rate
        age = self.clock.now() - t
        if age > self.max_age + _EPS:
            raise DeviceTimeout(
                self.name, f"newest force sample is {age * 1000:.0f} ms old (limit {self.max_age * 1000:.0f} ms)"
            )
        return ForceSample(t, self._raw(k) - self._offset)

    @recorded
    def history(self, seconds: float) -> npt.NDArray[np.float64]:
        """Samples of the last ``seconds`` (at most ``buffer_seconds``), an ``(n, 2)`` array, oldest first."""
        k_end = self._newest_index()
        span = min(max(seconds, 0.0), self.buffer_seconds)
        t_from = self.clock.now() - span
        k_from = max(0, math.ceil(t_from * self._rate - 1e-6))
        ks = range(k_from, k_end + 1)
        out = np.empty((len(ks), 2), dtype=np.float64)
        for i, k in enumerate(ks):
            out[i, 0] = k / self._rate
            out[i, 1] = self._raw(k) - self._offset
        return out

    @recorded
    def tare(self) -> None:
        """Take the current reading as zero (raises DeviceTimeout as latest() does)."""
        k = self._newest_index()
        if self.clock.now() - k / self._rate > self.max_age + _EPS:
            raise DeviceTimeout(self.name, "cannot tare: no fresh sample")
        self._offset = self._raw(k)


# --------------------------------------------------------------------------------------------
# Camera


class MockCamera(MockDevice, Camera):
    """A fake camera serving scripted images at its frame rate.

    Frame ``n`` is exposed at ``n / frame_rate`` and becomes available one frame period
    later (read-out); ``latest()`` returns the newest available frame and raises
    DeviceTimeout while there is none yet, or when the newest is older than ``max_age``
    (frames stopped or dropped, see :meth:`script_silence`, :meth:`script_drop`).

    Args:
        name: Device name.
        clock: The cell's clock.
        resolution: ``(width, height)``.
        frame_rate: Frames per second.
        max_age: Oldest acceptable age of a frame once available, s (default 3 frame periods).
    """

    QUERIES = frozenset({"latest", "exposure"})

    def __init__(
        self,
        name: str = "camera",
        clock: Clock | None = None,
        *,
        resolution: tuple[int, int] = (320, 244),
        frame_rate: float = 30.0,
        max_age: float | None = None,
    ) -> None:
        super().__init__(name, clock or SimClock())
        if frame_rate <= 0 or resolution[0] <= 0 or resolution[1] <= 0:
            raise ValueError(f"{name}: frame_rate and resolution must be > 0")
        self._resolution = (int(resolution[0]), int(resolution[1]))
        self._fps = float(frame_rate)
        self.max_age = 3.0 / self._fps if max_age is None else float(max_age)
        black = np.zeros((self._resolution[1], self._resolution[0]), dtype=np.uint8)
        self._timeline = _Timeline(_Script(black, 0, self._is_image))
        self._frames: dict[int, Frame] = {}
        self._dropped: set[int] = set()
        self._silent_from: int | None = None
        self._exposure = 1.0
        self._gain = 1.0

    @property
    def frame_rate(self) -> float:
        """Frames per second."""
        return self._fps

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self._resolution

    @staticmethod
    def _is_image(x: Any) -> bool:
        return isinstance(x, np.ndarray) and x.ndim == 2

    def blank(self, value: int = 0) -> npt.NDArray[np.uint8]:
        """A uniform image of this camera's resolution (a convenience for scripting)."""
        return np.full((self._resolution[1], self._resolution[0]), value, dtype=np.uint8)

    def _check_image(self, image: Any, what: str) -> npt.NDArray[np.uint8]:
        w, h = self._resolution
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (h, w):
            got = type(image).__name__
            if isinstance(image, np.ndarray):
                got = f"{image.dtype} array of shape {image.shape}"
            raise ValueError(f"{self.name}: {what} must be a uint8 array of shape ({h}, {w}) (rows, cols), got {got}")
        return image

    def script(
        self,
        source: npt.NDArray[np.uint8] | Sequence[npt.NDArray[np.uint8]] | Callable[[float], npt.NDArray[np.uint8]],
    ) -> None:
        """Script the images from the next frame exposed on.

        Args:
            source: One image (rows, cols, uint8); a sequence of images (a 3-D array or a
                list), one per frame, the last held; or a callable of the exposure time
                returning an image.
        """
        if not callable(source):
            if self._is_image(source):
                self._check_image(source, "a scripted image")
            else:
                for i, img in enumerate(source):
                    self._check_image(img, f"scripted image {i}")
        start = math.ceil(self.clock.now() * self._fps - 1e-6)
        self._timeline.add(_Script(source, start, self._is_image))
        self._frames = {n: f for n, f in self._frames.items() if n < start}

    def script_drop(self, numbers: Sequence[int]) -> None:
        """Drop these frame numbers (never delivered; latest() keeps the previous one)."""
        self._dropped.update(int(n) for n in numbers)

    def script_silence(self, *, at: float | None = None) -> None:
        """Deliver no frame exposed after cell time ``at`` (default now)."""
        t = self.clock.now() if at is None else at
        self._silent_from = math.floor(t * self._fps + 1e-6)

    def resume(self) -> None:
        """Deliver frames again after :meth:`script_silence`."""
        self._silent_from = None

    def _frame(self, n: int) -> Frame:
        frame = self._frames.get(n)
        if frame is None:
            t = n / self._fps
            image = self._check_image(self._timeline.at(n, t), f"the scripted image of frame {n} (t={t:.4f})")
            image = image.copy()
            image.flags.writeable = False
            frame = Frame(image, t, n)
            if len(self._frames) > 64:
                self._frames.pop(min(self._frames))
            self._frames[n] = frame
        return frame

    @recorded
    def latest(self) -> Frame:
        """The newest available frame; DeviceTimeout when none is, or it is too old."""
        now = self.clock.now()
        n = math.floor(now * self._fps + 1e-6) - 1
        if self._silent_from is not None:
            n = min(n, self._silent_from)
        while n >= 0 and n in self._dropped:
            n -= 1
        if n < 0:
            raise DeviceTimeout(self.name, f"no frame available yet at t={now:.4f}")
        available = (n + 1) / self._fps
        if now - available > self.max_age + _EPS:
            raise DeviceTimeout(
                self.name,
                f"newest frame ({n}) is {(now - available) * 1000:.0f} ms old (limit {self.max_age * 1000:.0f} ms)",
            )
        return self._frame(n)

    @recorded
    def set_exposure(self, exposure: float) -> None:
        """Relative exposure, clamped to 0.01..10."""
        if not math.isfinite(exposure) or exposure <= 0:
            raise DeviceFault(self.name, f"exposure must be > 0, got {exposure}")
        self._exposure = min(10.0, max(0.01, float(exposure)))

    @recorded
    def exposure(self) -> float:
        """The relative exposure in use."""
        return self._exposure

    @recorded
    def set_gain(self, gain: float) -> None:
        """Relative gain, clamped to 0.1..10."""
        if not math.isfinite(gain) or gain <= 0:
            raise DeviceFault(self.name, f"gain must be > 0, got {gain}")
        self._gain = min(10.0, max(0.1, float(gain)))

    @property
    def gain(self) -> float:
        """The relative gain in use (not part of the interface)."""
        return self._gain


# --------------------------------------------------------------------------------------------
# Stations


class MockStations(MockDevice, Stations):
    """Fake stations: the fixture is LOADING for ``load_time``, the feeder presents a pin after ``feed_time``.

    Args:
        name: Device name.
        clock: The cell's clock.
        poses: The taught station poses.
        load_time: Seconds to place a connector.
        feed_time: Seconds to present a pin.
    """

    QUERIES = frozenset({"poses", "fixture_state", "pin_ready"})

    def __init__(
        self,
        name: str = "stations",
        clock: Clock | None = None,
        *,
        poses: StationPoses = DEFAULT_POSES,
        load_time: float = 0.5,
        feed_time: float = 0.2,
    ) -> None:
        super().__init__(name, clock or SimClock())
        self._poses = poses
        self.load_time = float(load_time)
        self.feed_time = float(feed_time)
        self._loaded_at: float | None = None
        self.connector: str | None = None
        self._pin_at: float | None = None
        self.pin_type: str | None = None
        self._connector_missing = False
        self._feeder_empty = False

    @recorded
    def poses(self) -> StationPoses:
        """The taught positions of the stations."""
        return self._poses

    @recorded
    def load_connector(self, connector: str) -> None:
        """Start placing a connector of type ``connector``."""
        self.connector = connector
        self._loaded_at = self.clock.now() + self.load_time

    @recorded
    def fixture_state(self) -> FixtureState:
        """EMPTY, LOADING, LOADED (EMPTY after loading when scripted missing)."""
        if self._loaded_at is None:
            return FixtureState.EMPTY
        if self.clock.now() < self._loaded_at - _EPS:
            return FixtureState.LOADING
        return FixtureState.EMPTY if self._connector_missing else FixtureState.LOADED

    @recorded
    def present_pin(self, pin_type: str) -> None:
        """Ask the feeder for a pin of ``pin_type``."""
        self.pin_type = pin_type
        self._pin_at = self.clock.now() + self.feed_time

    @recorded
    def pin_ready(self) -> bool:
        """Whether a presented pin waits at the feeder (never, when scripted empty)."""
        if self._feeder_empty or self._pin_at is None:
            return False
        return self.clock.now() >= self._pin_at - _EPS

    def take_pin(self) -> None:
        """Test helper: the pin was picked up (pin_ready() turns False)."""
        self._pin_at = None

    def script_connector_missing(self, missing: bool = True) -> None:
        """Loading ends with an EMPTY fixture (the connector never arrived)."""
        self._connector_missing = missing

    def script_feeder_empty(self, empty: bool = True) -> None:
        """The feeder never presents a pin."""
        self._feeder_empty = empty


# --------------------------------------------------------------------------------------------
# The cell


@dataclass
class MockCell(Cell):
    """A :class:`~pinsert.hal.interfaces.Cell` of fakes sharing one clock, with test helpers."""

    clock: Any
    robot: MockRobot
    wrist: MockWrist
    platform: MockPlatform
    gripper: MockGripper
    forces: Sequence[MockForceSensor]
    front_light: MockLight
    back_light: MockLight
    camera: MockCamera
    stations: MockStations
    options: dict[str, Any] = field(default_factory=dict)

    def advance(self, seconds: float) -> None:
        """Advance the cell's :class:`~pinsert.base.clock.SimClock` by ``seconds``."""
        if not isinstance(self.clock, SimClock):
            raise TypeError("advance() needs a SimClock")
        self.clock.advance(seconds)

    def axes(self) -> dict[str, MockAxis]:
        """Every axis by name (``robot.y``, ``wrist.x``, ``platform.axis``, ...)."""
        out = {a.name: a for a in self.robot.axes}
        out[self.wrist.x.name] = self.wrist.x
        out[self.wrist.z.name] = self.wrist.z
        out[self.platform.axis.name] = self.platform.axis
        return out

    def fakes(self) -> Iterator[MockDevice]:
        """Every fake of the cell, axes included."""
        yield from (d for d in self.devices().values() if isinstance(d, MockDevice))
        yield from self.axes().values()

    def all_calls(self, since: float | None = None) -> list[Call]:
        """Every recorded call of every fake, in time order (commands only, no queries)."""
        calls = [c for d in self.fakes() for c in d.commands() if since is None or c.t >= since - _EPS]
        return sorted(calls, key=lambda c: (c.t, c.seq))

    def assert_no_motion(self, since: float | None = None) -> None:
        """Assert that no axis was asked to move (since ``since``)."""
        moves = [c for c in self.all_calls(since) if c.method in ("move_to", "jog")]
        if moves:
            raise AssertionError("expected no motion, found:\n" + "\n".join(f"  {c}" for c in moves))

    def assert_all_stopped(self) -> None:
        """Assert that every axis is at rest now."""
        moving = {n: a.state().name for n, a in self.axes().items() if a.state() is not MotionState.IDLE}
        if moving:
            raise AssertionError(f"expected every axis at rest at t={self.clock.now():.4f}, not: {moving}")


def make_mock_cell(
    clock: Clock | None = None,
    *,
    name: str = "mock",
    options: Mapping[str, Any] | None = None,
    poses: StationPoses = DEFAULT_POSES,
    latency: float = 0.005,
) -> MockCell:
    """Build a cell of fakes with the default numbers of the brief.

    Args:
        clock: The clock every fake shares (default: a new SimClock at 0).
        name: The cell's name.
        options: The cell's free-form options (default ``force_limit_n: 10``, ``tick_hz: 1000``).
        poses: Taught station poses.
        latency: Command and stop latency of every axis, s.

    Returns:
        A :class:`MockCell`; close it (or use it as a context manager) after the test.
    """
    clock = clock if clock is not None else SimClock()
    opts: dict[str, Any] = {"force_limit_n": 10.0, "tick_hz": 1000.0, "stations": poses}
    opts.update(options or {})
    return MockCell(
        name=name,
        clock=clock,
        robot=MockRobot("robot", clock, latency=latency),
        wrist=MockWrist("wrist", clock, latency=latency),
        platform=MockPlatform("platform", clock, latency=latency),
        gripper=MockGripper("gripper", clock),
        forces=(MockForceSensor("force1", clock), MockForceSensor("force2", clock)),
        front_light=MockLight("front_light", clock),
        back_light=MockLight("back_light", clock),
        camera=MockCamera("camera", clock),
        stations=MockStations("stations", clock, poses=poses),
        options=opts,
    )

