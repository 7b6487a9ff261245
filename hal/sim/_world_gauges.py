"""The fingertip gauges' sample streams (noise drawn in fixed blocks, faults applied)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["ForceChannel"]


class _NoiseStream:
    """Standard normals drawn in fixed blocks, so the sequence never depends on chunking."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.block = np.empty(0)
        self.pos = 0

    def one(self) -> float:
        if self.pos >= self.block.size:
            self.block = self.rng.standard_normal(4096)
            self.pos = 0
        v = float(self.block[self.pos])
        self.pos += 1
        return v

    def take(self, n: int) -> npt.NDArray[np.float64]:
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self.pos >= self.block.size:
                self.block = self.rng.standard_normal(4096)
                self.pos = 0
            k = min(n - filled, self.block.size - self.pos)
            out[filled : filled + k] = self.block[self.pos : self.pos + k]
            self.pos += k
            filled += k
        return out


class ForceChannel:
    """One fingertip gauge's sample stream: a ring buffer of ``(t, raw reading)``.

    Args:
        capacity: Samples kept.
        noise: Standard deviation of the reading noise, N.
        offset: The gauge's fixed offset, N.
        rng: Its own generator (noise).
    """

    def __init__(self, capacity: int, noise: float, offset: float, rng: np.random.Generator) -> None:
        self.t = np.zeros(capacity)
        self.f = np.zeros(capacity)
        self.count = 0
        self.noise = noise
        self.offset = offset
        self.rng = rng
        self.tare_value = 0.0
        self.stuck: float | None = None
        self.extra_noise = 0.0
        self.silent = False
        self._block = np.empty(0)
        self._pos = 0
        self._extra = _NoiseStream(np.random.default_rng(int(rng.integers(2**62))))

    def _normals(self, n: int) -> npt.NDArray[np.float64]:
        # Drawn in fixed blocks so that the noise does not depend on how time is chunked.
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self._pos >= self._block.size:
                self._block = self.rng.standard_normal(4096)
                self._pos = 0
            take = min(n - filled, self._block.size - self._pos)
            out[filled : filled + take] = self._block[self._pos : self._pos + take]
            self._pos += take
            filled += take
        return out

    def push(self, times: npt.NDArray[np.float64], half_force: npt.NDArray[np.float64]) -> None:
        """Record samples of the true force on this gauge."""
        n = times.size
        if n == 0:
            return
        noise = self._normals(n) * self.noise
        if self.extra_noise > 0:
            noise = noise + self._extra.take(n) * self.extra_noise
        raw = half_force + self.offset + noise
        if self.stuck is not None:
            raw = np.full(n, self.stuck)
        if self.silent:
            return
        cap = self.t.size
        if n >= cap:
            times, raw = times[-cap:], raw[-cap:]
            n = cap
        i = self.count % cap
        first = min(n, cap - i)
        self.t[i : i + first] = times[:first]
        self.f[i : i + first] = raw[:first]
        if first < n:
            self.t[: n - first] = times[first:]
            self.f[: n - first] = raw[first:]
        self.count += n

    def _normal(self) -> float:
        if self._pos >= self._block.size:
            self._block = self.rng.standard_normal(4096)
            self._pos = 0
        v = float(self._block[self._pos])
        self._pos += 1
        return v

    def push_one(self, t: float, half_force: float) -> None:
        """Record one sample (the runner's 1 kHz tick: no arrays)."""
        noise = self._normal() * self.noise
        if self.extra_noise > 0:
            noise += self._extra.one() * self.extra_noise
        raw = half_force + self.offset + noise if self.stuck is None else self.stuck
        if self.silent:
            return
        i = self.count % self.t.size
        self.t[i] = t
        self.f[i] = raw
        self.count += 1

    def last_raw(self) -> tuple[float, float] | None:
        """The newest ``(t, raw)``, or None."""
        if self.count == 0:
            return None
        i = (self.count - 1) % self.t.size
        return float(self.t[i]), float(self.f[i])

    def recent(self, since: float) -> npt.NDArray[np.float64]:
        """``(n, 2)`` of ``(t, reading - tare)`` with ``t > since``, oldest first."""
        cap = self.t.size
        n = min(self.count, cap)
        if n == 0:
            return np.zeros((0, 2))
        end = self.count % cap
        idx = (np.arange(end - n, end)) % cap
        t = self.t[idx]
        keep = t > since
        return np.stack([t[keep], self.f[idx][keep] - self.tare_value], axis=1)
