"""The device-health guard: a dead sensor, a lost camera or a lost port ends the job at once.

The force watchdog (:mod:`pinsert.hal.safety`) trusts the force it reads; this guard checks
that there is something to trust. Before every tick it looks at the devices the cell's safety
rests on and, when one of them is no longer a working device, stops **every** motion of the
cell in that same tick, latches (every later call stops again and raises again), and raises
:class:`DeviceLost`, whose text is the reason the run, the job and every wire left record.

What ends the job (see ``docs/procedure.md``, "Device faults"):

* a fingertip force sensor that is **stale** (its ``latest()`` times out: a silent gauge),
  **faulted** (its ``latest()`` raises any other device error: a fault flag), **frozen** (its
  readings vary far less than the noise it declares, or not at all: a stuck gauge),
  **noisy** (far more than its declared noise, by an estimate that ramps and steps do not
  move; or reading force while the other gauge reads nothing) or **implausible** (a reading
  that is not a number, or beyond the sensors' range ``safety.sensor_range_n``);
* a camera that is **gone**: no new frame, or nothing but black frames, for
  ``camera_gone_s`` (a dropped frame, or a gap shorter than that, is the tree's to recover
  from: the skills wait for the next frame or retry);
* a device link that is **lost**: a serial port that disappeared (the GRBL driver's
  controller reports ``connected = False``).

The HAL core imports no backend, so links are found by duck typing: a device, or one of its
axes (``x``, ``y``, ``z``, ``axis``), whose driver talks over a link exposes its controller
as ``ctl`` with ``connected`` (bool), ``port`` and ``fault`` (``GrblController`` does). A
force sensor declares its noise in ``describe()["noise_n"]`` (N, one standard deviation,
the least a live gauge shows); without it a frozen gauge is one that repeats one reading
exactly for the whole window, and noise is not judged; a declared noise of 0 turns both off.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pinsert.base.errors import ConfigError, DeviceNotFound, DeviceTimeout, HalError, SafetyStop

__all__ = ["DeviceHealthGuard", "DeviceLost", "HealthLimits", "robust_noise"]

log = logging.getLogger(__name__)


class DeviceLost(SafetyStop):
    """A device the cell's safety rests on is dead or gone; its text is the reason itself.

    Attributes:
        device: The device's role name (``force1``, ``camera``, ``robot``...).
        fault: What is wrong with it: ``stale``, ``faulted``, ``frozen``, ``noisy``,
            ``implausible``, ``gone`` or ``lost``.
        reason: The whole message (what the job and each wire record).
    """

    def __init__(self, device: str, fault: str, detail: str, t: float) -> None:
        self.fault = fault
        self.reason = f"device fault: {device} {fault} ({detail}) at {t:.3f} s; all motion stopped, the job ends"
        super().__init__(device, self.reason)

    def __str__(self) -> str:
        return self.reason


@dataclass(frozen=True)
class HealthLimits:
    """How the guard judges a device (cell seconds, newtons, multiples of the declared noise).

    Attributes:
        startup_s: A force sensor may have no sample yet for this long after the first check.
        window_s: The span of force samples judged for frozen and noisy (and at least
            ``min_samples`` of them).
        min_samples: Fewer samples in the window are not judged.
        check_period_s: The window is judged this often (every tick checks stale, faulted,
            implausible and lost links).
        frozen_fraction: Frozen when the estimated noise is below this fraction of the declared.
        noisy_factor: Noisy when the estimated noise is above this multiple of the declared.
        split_sigma: Noisy when one of two gauges reads nothing and the other reads more than
            this multiple of their combined declared noise (a contact loads both).
        camera_gone_s: A camera with no new frame (or only black frames) this long is gone.
        camera_check_s: The camera is looked at this often (a look may render a frame).
    """

    startup_s: float = 0.05
    window_s: float = 0.02
    min_samples: int = 10
    check_period_s: float = 0.005
    frozen_fraction: float = 0.1
    noisy_factor: float = 8.0
    split_sigma: float = 10.0
    camera_gone_s: float = 0.5
    camera_check_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("startup_s", "window_s", "check_period_s", "frozen_fraction", "noisy_factor", "split_sigma",
                     "camera_gone_s", "camera_check_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < math.inf):
                raise ConfigError(f"health limit '{name}' must be a finite number > 0, got {value!r}")
        if self.frozen_fraction >= 1 or self.noisy_factor <= 1:
            raise ConfigError(f"health limits need frozen_fraction < 1 < noisy_factor, got {self.frozen_fraction} "
                              f"and {self.noisy_factor}")
        if self.min_samples < 3:
            raise ConfigError(f"health limit 'min_samples' must be at least 3, got {self.min_samples}")


def robust_noise(readings: np.ndarray) -> float:
    """One standard deviation of white noise on ``readings``, robust to ramps and steps, N.

    The median absolute deviation of successive differences, scaled: a steady ramp (the force
    rising in contact) adds a constant to every difference and a step (a detent) changes one,
    so neither looks like noise; a gauge that repeats itself has none.
    """
    d = np.diff(np.asarray(readings, dtype=float))
    if d.size == 0:
        return math.nan
    mad = float(np.median(np.abs(d - np.median(d))))
    return 1.4826 * mad / math.sqrt(2.0)


def _links(device: Any) -> list[Any]:
    """The link controllers (``ctl`` with ``connected``) behind a device and its axes."""
    out = []
    for part in (device, *(getattr(device, a, None) for a in ("x", "y", "z", "axis"))):
        ctl = getattr(part, "ctl", None)
        if ctl is not None and isinstance(getattr(ctl, "connected", None), bool) and ctl not in out:
            out.append(ctl)
    return out


class DeviceHealthGuard:
    """Pre-tick handler: a dead force sensor, a gone camera or a lost link stops all motion and ends the run.

    Put it first among the pre-tick handlers (before the force watchdog): a rule that reads
    the force must not act on a reading this guard has not vouched for.

    Args:
        cell: The cell. The sensors' range is its ``safety.sensor_range_n`` (20 N without a
            safety section).
        limits: How devices are judged (default :class:`HealthLimits`).

    Attributes:
        tripped: The reason, once latched (None before).
        tripped_at: Cell time of the trip.
        device: The device that tripped it; ``fault``: what was wrong with it.
    """

    def __init__(self, cell: Any, limits: HealthLimits | None = None) -> None:
        self.cell = cell
        self.limits = limits or HealthLimits()
        safety = cell.options.get("safety")
        self.range_n = float(safety["sensor_range_n"]) if safety is not None else 20.0
        if not 0 < self.range_n < math.inf:
            raise ConfigError(f"the device-health guard needs a finite sensor range > 0 N, got {self.range_n}")
        self.noise = [self._declared_noise(f) for f in cell.forces]
        self.links: list[tuple[str, Any]] = []
        for role, dev in cell.devices().items():
            for ctl in _links(dev):
                if all(ctl is not c for _, c in self.links):
                    self.links.append((role, ctl))
        self.tripped: str | None = None
        self.tripped_at: float | None = None
        self.device: str | None = None
        self.fault: str | None = None
        self._error: DeviceLost | None = None
        self._first: float | None = None
        self._seen = [False] * len(cell.forces)
        self._next_window = -math.inf
        self._next_camera = -math.inf
        self._camera_bad_since: float | None = None

    @staticmethod
    def _declared_noise(sensor: Any) -> float | None:
        try:
            noise = sensor.describe().get("noise_n")
        except Exception:
            return None
        return float(noise) if isinstance(noise, int | float) and 0 <= noise < math.inf else None

    def __call__(self, *_: Any) -> None:
        """Check the devices once (before every tick).

        Raises:
            DeviceLost: a device is dead or gone (and on every later call, once latched).
        """
        if self._error is not None:
            self.cell.stop_all()
            raise self._error
        now = float(self.cell.clock.now())
        if self._first is None:
            self._first = now
        found = self._check_links() or self._check_forces(now) or self._check_camera(now)
        if found is not None:
            self._trip(now, *found)

    def _trip(self, now: float, device: str, fault: str, detail: str) -> None:
        self.cell.stop_all()
        self._error = DeviceLost(device, fault, detail, now)
        self.tripped, self.tripped_at, self.device, self.fault = self._error.reason, now, device, fault
        log.error("device-health guard: %s", self.tripped)
        raise self._error

    def _check_links(self) -> tuple[str, str, str] | None:
        for role, ctl in self.links:
            if not ctl.connected:
                why = getattr(ctl, "fault", None) or "disconnected"
                return role, "lost", f"serial port '{getattr(ctl, 'port', '?')}': {why}"
        return None

    def _check_forces(self, now: float) -> tuple[str, str, str] | None:
        total = 0.0
        readings: list[float] = []
        for i, sensor in enumerate(self.cell.forces):
            try:
                sample = sensor.latest()
            except DeviceNotFound as exc:
                return sensor.name, "lost", str(exc)
            except DeviceTimeout as exc:
                assert self._first is not None
                if not self._seen[i] and now - self._first < self.limits.startup_s:
                    continue  # the run has just started: no sample yet, and nothing moves either
                return sensor.name, "stale", str(exc)
            except HalError as exc:
                return sensor.name, "faulted", str(exc)
            self._seen[i] = True
            f = sample.force
            if not math.isfinite(f) or abs(f) > self.range_n:
                return sensor.name, "implausible", f"reads {f:.2f} N; its range is +-{self.range_n:g} N"
            total += f
            readings.append(f)
        if abs(total) > self.range_n:
            return "force sensors", "implausible", f"together read {total:.2f} N; their range is +-{self.range_n:g} N"
        odd = self._check_split(readings)
        if odd is not None:
            return odd
        if now >= self._next_window:
            self._next_window = now + self.limits.check_period_s
            return self._check_noise(now)
        return None

    def _check_split(self, readings: list[float]) -> tuple[str, str, str] | None:
        """Two gauges share the pin's load: one reading force while the other reads nothing is one gauge's noise.

        Judged only where both declare their noise, and only when the quiet one reads within
        ``3 sigma`` of zero and the loud one more than ``split_sigma`` of their combined noise
        from it (a contact loads both fingertips; the contact guard would blame a contact).
        """
        lim = self.limits
        if len(readings) != 2 or not self.noise[0] or not self.noise[1]:
            return None
        noise = (self.noise[0], self.noise[1])
        combined = math.hypot(*noise)
        loud = 0 if abs(readings[0]) > abs(readings[1]) else 1
        quiet = 1 - loud
        apart = abs(readings[loud] - readings[quiet])
        if abs(readings[quiet]) < 3 * noise[quiet] and apart > lim.split_sigma * combined:
            names = [f.name for f in self.cell.forces]
            return names[loud], "noisy", (f"reads {readings[loud]:.2f} N while {names[quiet]} reads "
                                          f"{readings[quiet]:.2f} N: more than {lim.split_sigma:g} times their "
                                          f"declared noise ({noise[loud]:g} N, {noise[quiet]:g} N) apart")
        return None

    def _check_noise(self, now: float) -> tuple[str, str, str] | None:
        lim = self.limits
        for i, sensor in enumerate(self.cell.forces):
            if not self._seen[i]:
                continue
            h = sensor.history(lim.window_s)
            if h.shape[0] < lim.min_samples:
                continue
            readings = h[:, 1]
            declared = self.noise[i]
            span = f"{h.shape[0]} readings in {lim.window_s * 1000:.0f} ms"
            if declared == 0.0:
                continue  # a gauge that declares no noise cannot be told from a frozen one
            if declared is None:
                if float(np.ptp(readings)) == 0.0:
                    return sensor.name, "frozen", f"{span} all read {readings[-1]:.3f} N"
                continue
            # frozen: the plain spread of successive differences (a ramp or a step only adds to it,
            # so motion cannot make a live gauge look frozen; a robust estimate of 20 samples could)
            spread = float(np.std(np.diff(readings))) / math.sqrt(2.0)
            if spread < lim.frozen_fraction * declared:
                return sensor.name, "frozen", (f"{span} vary by {spread:.4f} N; its declared noise is "
                                               f"{declared:g} N")
            sigma = robust_noise(readings)
            if sigma > lim.noisy_factor * declared:
                return sensor.name, "noisy", f"{span} vary by {sigma:.3f} N; its declared noise is {declared:g} N"
        return None

    def _check_camera(self, now: float) -> tuple[str, str, str] | None:
        if now < self._next_camera:
            return None
        self._next_camera = now + self.limits.camera_check_s
        camera = self.cell.camera
        name = getattr(camera, "name", "camera")
        try:
            frame = camera.latest()
            bad = "only black frames" if int(frame.image.max()) == 0 else None
        except DeviceNotFound as exc:
            return name, "gone", str(exc)
        except HalError as exc:
            bad = str(exc)
        if bad is None:
            self._camera_bad_since = None
            return None
        if self._camera_bad_since is None:
            self._camera_bad_since = now
        if now - self._camera_bad_since >= self.limits.camera_gone_s - 1e-9:
            return name, "gone", f"{bad} for {now - self._camera_bad_since:.2f} s"
        return None
