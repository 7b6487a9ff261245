"""The pin anywhere in a region of a front-lit frame: its tip, x centroid and lean."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.perception.vision._common import FloatArray, Image, Point, Window, _check_image, _noise_sigma, _roi


@dataclass(frozen=True)
class PinObservation:
    """The pin as seen in a front-lit frame.

    Attributes:
        tip: Sub-pixel ``(x, y)`` of the pin's tip (its lowest point along its axis).
        x_centroid: Mean x of the pin's centre line over the rows seen, px.
        lean_deg: Lean of the pin's image from the image vertical, degrees (positive: the
            tip is to the right of the top).
        contrast: Pin's brightness above the local background, grey levels.
        width_px: Pin's equivalent width (its brightness profile's area over its peak), px;
            smaller than the silhouette for a rounded, specular pin.
        length_px: Length of pin seen, px.
    """

    tip: Point
    x_centroid: float
    lean_deg: float
    contrast: float
    width_px: float
    length_px: float


_PIN_GAP_ROWS = 4
"""Rows of a pin that may fail the bar test (an edge crossing it) without splitting it in two."""


def find_pin(image: Image, *, roi: Window | None = None, side_px: int = 8) -> PinObservation | None:
    """Find the pin (a bright, roughly vertical bar) in a region; its tip, centroid and lean.

    Each row's bar response (``I - max(I(x - side), I(x + side))``) gives the pin's column;
    rows are kept where the response exceeds an adaptive threshold (noise and local
    background), the longest run of consistent rows is the pin, a line fitted through the
    rows' centroids gives the lean, and the tip is found sub-pixel along that line from the
    covered fraction of the rows at the pin's end.

    Returns:
        The pin, or ``None`` if there is none.
    """
    img = _check_image(image)
    sub, ox, oy = _roi(img, roi)
    k = side_px
    if sub.shape[1] < 2 * k + 3 or sub.shape[0] < 4:
        return None
    a = sub.astype(np.int16)
    mid = a[:, k:-k]
    resp = mid - np.maximum(a[:, : -2 * k], a[:, 2 * k :])
    sigma = _noise_sigma(a)
    bg = float(np.median(a[::2, ::2]))
    thr = max(6.0 * sigma, 0.08 * bg, 3.0)
    xs = resp.argmax(axis=1)
    ar = np.arange(resp.shape[0])
    peaks = resp[ar, xs]
    side_hi = np.maximum(a[ar, xs], a[ar, xs + 2 * k])
    # As in measure_strip: a pin is brighter than its brighter side by as much again.
    rows = np.nonzero((peaks > thr) & (peaks >= side_hi))[0]
    if rows.size < 8:
        return None
    run = _longest_run(rows, xs)
    if run.size < 8:
        return None
    cx, width, strength = _row_centres(a, run, xs, k)
    yy = run.astype(np.float64)
    if run.size >= 3:
        slope, icpt = np.polyfit(yy, cx, 1)
    else:
        slope, icpt = 0.0, float(cx.mean())
    full = float(np.median(strength[: max(run.size - 3, 1)]))
    contrast = float(np.median(peaks[run]))
    tip_row = _tip_row(a, run, k, float(slope), float(icpt), full)
    tip_x = slope * tip_row + icpt
    return PinObservation(
        tip=(float(tip_x + k + ox), float(tip_row + oy)),
        x_centroid=float(cx.mean() + k + ox),
        lean_deg=float(math.degrees(math.atan(slope))),
        contrast=contrast,
        width_px=float(np.median(width)),
        length_px=float(tip_row - run[0] + 0.5),
    )


def _longest_run(rows: npt.NDArray[np.intp], xs: npt.NDArray[np.intp]) -> npt.NDArray[np.intp]:
    """The longest run of rows whose column moves by at most 2 px from row to row.

    A run may bridge a gap of a few rows: where a bright edge (the connector's rim) crosses a
    dim (gold) pin, the bar test fails for a row or two, and the pin goes on below it.
    """
    best: tuple[int, int] = (0, 0)
    start = 0
    for i in range(1, rows.size + 1):
        if (
            i == rows.size
            or rows[i] > rows[i - 1] + 1 + _PIN_GAP_ROWS
            or abs(int(xs[rows[i]]) - int(xs[rows[i - 1]])) > 2
        ):
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = i
    return rows[best[0] : best[1]]


def _row_centres(
    a: npt.NDArray[np.int16], run: npt.NDArray[np.intp], xs: npt.NDArray[np.intp], k: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Sub-pixel centre, equivalent width and strength of each row (linear background from the sides)."""
    mid = a[:, k:-k]
    cx = np.empty(run.size)
    width = np.empty(run.size)
    strength = np.empty(run.size)
    for j, r in enumerate(run.tolist()):
        x = int(xs[r])
        lo, hi = max(x - (k - 1), 0), min(x + k, mid.shape[1])
        seg = mid[r, lo:hi].astype(np.float64) - 0.5 * (a[r, lo:hi].astype(np.float64) + a[r, lo + 2 * k : hi + 2 * k])
        seg = np.clip(seg, 0.0, None)
        tot = float(seg.sum())
        cx[j] = lo + float((seg * np.arange(seg.size)).sum()) / tot if tot > 0 else x
        pk = float(seg.max())
        strength[j] = tot
        width[j] = tot / pk if pk > 0 else 0.0
    return cx, width, strength


def _tip_row(a: npt.NDArray[np.int16], run: npt.NDArray[np.intp], k: int, slope: float, icpt: float,
             full: float) -> float:
    """Tip row: the covered fraction of the last rows of the run and the two rows after it."""
    mid = a[:, k:-k]
    last = int(run[-1])
    acc = 0.0
    r_start = max(last - 3, int(run[0]))
    for r in range(r_start, min(last + 3, a.shape[0])):
        x = round(slope * r + icpt)
        lo, hi = max(x - (k - 1), 0), min(x + k, mid.shape[1])
        if hi <= lo:
            continue
        seg = mid[r, lo:hi].astype(np.float64) - 0.5 * (a[r, lo:hi].astype(np.float64) + a[r, lo + 2 * k : hi + 2 * k])
        acc += min(max(float(np.clip(seg, 0.0, None).sum()) / full, 0.0), 1.0) if full > 0 else 0.0
    return r_start - 0.5 + acc
