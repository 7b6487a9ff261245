"""Fakes of the sensing devices: the fingertip platform with its beams, and the force sensors."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from pinsert.base.clock import Clock, SimClock
from pinsert.base.errors import DeviceFault, DeviceTimeout
from pinsert.hal.interfaces import (
    BeamEvents,
    ForceSample,
    ForceSensor,
    MotionState,
    Platform,
)
from pinsert.hal.mock.axes import MockAxis, _axis
from pinsert.hal.mock.recording import _EPS, MockDevice, _Script, _Timeline, recorded

__all__ = ["MockForceSensor", "MockPlatform"]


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


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.floating | np.integer) and not isinstance(x, bool)


class MockForceSensor(MockDevice, ForceSensor):
    """A fake fingertip force sensor sampling a scripted force at its sample rate.

    Sample ``k`` is taken at ``k / sample_rate`` (cell time), from the first sample period
    after the sensor was opened on: as on the simulated cell, there is no sample at the time
    the sensor opens (``latest()`` raises DeviceTimeout until the clock has moved one sample
    period). ``latest()`` returns the newest sample taken by now; it raises DeviceTimeout
    when there is none yet, or when it is older than ``max_age`` (samples stopped, see
    :meth:`script_silence`). ``history(s)`` holds the samples taken after ``now - s``;
    ``tare()`` takes the mean of the last 10 ms as zero, and does nothing when there are no
    samples in them.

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
        self._first = math.floor(self.clock.now() * self._rate + 1e-6) + 1
        """The first sample's number: one sample period after the sensor opened."""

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
        """The newest sample; DeviceTimeout when there is none yet or it is older than ``max_age``."""
        k = self._newest_index()
        if k < self._first:
            raise DeviceTimeout(self.name, f"no force sample yet at t={self.clock.now():.4f}")
        t = k / self._rate
        age = self.clock.now() - t
        if age > self.max_age + _EPS:
            raise DeviceTimeout(
                self.name, f"newest force sample is {age * 1000:.0f} ms old (limit {self.max_age * 1000:.0f} ms)"
            )
        return ForceSample(t, self._raw(k) - self._offset)

    @recorded
    def history(self, seconds: float) -> npt.NDArray[np.float64]:
        """Samples taken after ``now - seconds`` (at most ``buffer_seconds``), an ``(n, 2)`` array, oldest first."""
        return self._history(seconds)

    def _history(self, seconds: float) -> npt.NDArray[np.float64]:
        k_end = self._newest_index()
        span = min(max(seconds, 0.0), self.buffer_seconds)
        t_from = self.clock.now() - span
        k_from = max(self._first, math.floor(t_from * self._rate + 1e-6) + 1)
        ks = range(k_from, k_end + 1)
        out = np.empty((len(ks), 2), dtype=np.float64)
        for i, k in enumerate(ks):
            out[i, 0] = k / self._rate
            out[i, 1] = self._raw(k) - self._offset
        return out

    @recorded
    def tare(self) -> None:
        """Take the mean reading of the last 10 ms as zero (nothing happens without samples in them)."""
        recent = self._history(0.01)
        if len(recent):
            self._offset += float(np.mean(recent[:, 1]))
