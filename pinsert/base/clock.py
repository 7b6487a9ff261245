"""Clocks the runner ticks against.

The wall clock serves hardware; the simulated clock serves the simulated cell. The runner
never sleeps on a simulated clock: it advances it, so a run goes as fast as the CPU allows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Source of time in seconds, and a way to wait until a time."""

    def now(self) -> float:
        """Return the current time in seconds."""
        ...

    def wait_until(self, t: float) -> None:
        """Return once :meth:`now` is at least ``t`` (sleeps or advances)."""
        ...

    @property
    def simulated(self) -> bool:
        """Whether this clock is simulated (waiting advances it instead of sleeping)."""
        ...


class WallClock:
    """Monotonic wall time; :meth:`wait_until` sleeps."""

    simulated = False

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        """Return seconds since this clock was made."""
        return time.monotonic() - self._t0

    def wait_until(self, t: float) -> None:
        """Sleep until ``t``."""
        delay = t - self.now()
        if delay > 0:
            time.sleep(delay)


class SimClock:
    """Simulated time that only moves when advanced.

    Listeners registered with :meth:`on_advance` are called with the new time each time the
    clock moves forward (the simulated cell steps its physics there).

    Args:
        start: The initial time in seconds.
    """

    simulated = True

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._listeners: list[Callable[[float], None]] = []

    def now(self) -> float:
        """Return the current simulated time."""
        return self._t

    def on_advance(self, listener: Callable[[float], None]) -> None:
        """Call ``listener(t)`` after every forward move of the clock."""
        self._listeners.append(listener)

    def advance(self, dt: float) -> None:
        """Move the clock forward by ``dt`` seconds (``dt`` >= 0)."""
        self.wait_until(self._t + dt)

    def wait_until(self, t: float) -> None:
        """Move the clock forward to ``t`` (never backwards) and notify listeners."""
        if t <= self._t:
            return
        self._t = float(t)
        for listener in self._listeners:
            listener(self._t)
