"""What every vision module shares: the error, image checks, windows, noise and robust levels."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import PinsertError

Image = npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]


class VisionError(PinsertError, ValueError):
    """An argument the vision functions cannot work with (not a grey image, empty region)."""


def _check_image(image: object) -> Image:
    if not isinstance(image, np.ndarray):
        raise VisionError(f"expected a grey image (2-D numpy uint8 array), got {type(image).__name__}")
    if image.ndim != 2 or image.size == 0:
        raise VisionError(f"expected a 2-D grey image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise VisionError(f"expected an 8-bit image (uint8), got {image.dtype}")
    return image


# ---------------------------------------------------------------------------------------- windows


@dataclass(frozen=True)
class Window:
    """An image rectangle ``[x0, x1] x [y0, y1]`` in pixel coordinates (inclusive, float)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        """``x1 - x0``."""
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        """``y1 - y0``."""
        return self.y1 - self.y0

    @property
    def centre(self) -> Point:
        """The window's centre."""
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)

    def contains(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies inside the window."""
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def grown(self, margin: float) -> Window:
        """The window enlarged by ``margin`` px on every side."""
        return Window(self.x0 - margin, self.y0 - margin, self.x1 + margin, self.y1 + margin)

    def clipped(self, width: int, height: int) -> tuple[int, int, int, int]:
        """Integer slice bounds ``(c0, r0, c1, r1)`` (exclusive ends) inside a ``width x height`` image."""
        c0 = max(0, math.floor(self.x0))
        r0 = max(0, math.floor(self.y0))
        c1 = min(width, math.ceil(self.x1) + 1)
        r1 = min(height, math.ceil(self.y1) + 1)
        return c0, r0, c1, r1


def _roi(image: Image, roi: Window | None) -> tuple[Image, int, int]:
    if roi is None:
        return image, 0, 0
    h, w = image.shape
    c0, r0, c1, r1 = roi.clipped(w, h)
    if c1 - c0 < 2 or r1 - r0 < 2:
        raise VisionError(f"region {roi} lies outside the {w}x{h} image")
    return image[r0:r1, c0:c1], c0, r0


# ---------------------------------------------------------------------------------------- noise


def _noise_sigma(a: npt.NDArray[np.int16]) -> float:
    """Sensor noise estimate from differences of vertically adjacent pixels.

    Vertical structures (the pin) cancel; horizontal edges inflate the estimate, which only
    makes detection more conservative.
    """
    if a.shape[0] < 2:
        return 0.0
    d = np.abs(a[1:, ::3] - a[:-1, ::3])
    return float(d.sum()) / (d.size * 1.128)


def _median(a: npt.ArrayLike) -> float:
    """``np.median`` of a small array, by one sort (without NumPy's generic-reduction overhead)."""
    b = np.sort(np.asarray(a, dtype=np.float64), axis=None)
    n = b.size
    return float(0.5 * (b[(n - 1) // 2] + b[n // 2]))


def _median_few(values: list[float]) -> float:
    """The median of a handful of numbers (plain Python: no array for three values)."""
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _percentile_u8(a: npt.NDArray[np.uint8], qs: tuple[float, ...]) -> list[float]:
    """``np.percentile(a, qs)`` (linear interpolation) for 8-bit data, from a histogram.

    The same values as NumPy's, without sorting: a 256-bin count and its cumulative sum.
    """
    counts = np.bincount(a.ravel(), minlength=256)
    cum = np.cumsum(counts)
    n = int(cum[-1])
    out = []
    for q in qs:
        pos = q / 100.0 * (n - 1)
        lo = math.floor(pos)
        v_lo = int(np.searchsorted(cum, lo + 1))
        v_hi = int(np.searchsorted(cum, min(lo + 2, n)))
        out.append(v_lo + (pos - lo) * (v_hi - v_lo))
    return out

