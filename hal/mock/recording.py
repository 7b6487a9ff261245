"""What every fake shares: the record of calls, scripted errors, scripted signals.

A fake records each call (:class:`Call`) in :attr:`MockDevice.calls`; readings and frames are
scripted with a fixed value, a sequence (one element per sample or frame, the last one held) or
a callable of the cell time (:class:`_Script`, :class:`_Timeline`).
"""

from __future__ import annotations

import functools
import inspect
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

from pinsert.base.clock import Clock
from pinsert.base.errors import DeviceFault, DeviceTimeout
from pinsert.hal.interfaces import (
    Device,
)

__all__ = ["Call", "MockDevice", "recorded"]


F = TypeVar("F", bound=Callable[..., Any])
_SEQUENCE = itertools.count()
_EPS = 1e-9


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
        if self._closed and fn.__name__ == "stop":
            return None  # as on the simulated cell: stopping a closed device is safe, and does nothing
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
