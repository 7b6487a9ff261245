"""The pin anywhere in a region of a front-lit frame: its tip, x centroid and lean."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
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


_SMOOTH_NOISE = 1.3 / 3.0
"""Noise of the bar response averaged over 3 x 3 px per sigma of a pixel (``I - max(L, R)`` has 1.3)."""
_PIN_GAP_ROWS = 4
"""Rows of a pin that may fail the bar test (an edge crossing it) without splitting it in two."""


def find_pin(image: Image, *, roi: Window | None = None, side_px: int = 8) -> PinObservation | None:
    """Find the pin (a bright, roughly vertical bar) in a region; its tip, centroid and lean.

    Each row's bar response (``I - max(I(x - side), I(x + side))``, averaged over 3 x 3 px)
    gives the pin's column; rows are kept where the response exceeds an adaptive threshold
    (six times its noise, and the local background), the longest run of consistent rows is
    the pin (runs of one pin joined across a few rows where a bright feature beside it broke
    the test: :func:`_longest_run`), a line fitted through the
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
    # The response over 3 x 3 px (a pin is wider and long): its noise is 1.3 / 3 of a pixel's,
    # and the threshold is six times that (a gold pin over the lit face under a noise of 4
    # grey levels responds with about 20).
    smooth = cv2.blur(resp.astype(np.float32), (3, 3), borderType=cv2.BORDER_REPLICATE)
    thr_s = max(6.0 * _SMOOTH_NOISE * sigma, 0.08 * bg, 3.0)
    xs = smooth.argmax(axis=1)
    ar = np.arange(resp.shape[0])
    peaks = resp[ar, xs]
    peaks_s = smooth[ar, xs]
    side_hi = np.maximum(a[ar, xs], a[ar, xs + 2 * k])
    # As in measure_strip: a pin is brighter than its brighter side by as much again (within
    # twice the noise: a dim gold pin over the lit face is about twice as bright as the face).
    rows = np.nonzero((peaks_s > thr_s) & (peaks_s >= side_hi - 2.0 * sigma))[0]
    if rows.size < 8:
        return None
    run = _longest_run(rows, xs, a, sigma, k)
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


def _runs(rows: npt.NDArray[np.intp], xs: npt.NDArray[np.intp]) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` (indices into ``rows``) whose column moves by at most 2 px from row to row.

    A run may bridge a gap of a few rows: where a bright edge (the connector's rim) crosses a
    dim (gold) pin, the bar test fails for a row or two, and the pin goes on below it.
    """
    runs: list[tuple[int, int]] = []
    start = 0
    for i in range(1, rows.size + 1):
        if (
            i == rows.size
            or rows[i] > rows[i - 1] + 1 + _PIN_GAP_ROWS
            or abs(int(xs[rows[i]]) - int(xs[rows[i - 1]])) > 2
        ):
            runs.append((start, i - 1))
            start = i
    return runs


_NEAR = 5
"""Distance of the near sides of :func:`_bridged`'s narrow bar test, px (about the pin's image width)."""
_MIN_JOINED_ROWS = 4
"""Fewest rows of a run that :func:`_longest_run` joins to the pin above it across a gap."""
_BRIDGE_ROWS = 12
"""Longest gap between two runs of the same pin that :func:`_longest_run` bridges, rows."""


def _bridged(a: npt.NDArray[np.int16], r_top: int, x_top: int, r_bot: int, x_bot: int, k: int,
             sigma: float) -> bool:
    """Whether the pin goes on through the rows between two runs: a narrow bar along the line joining them.

    In the gap a bright feature beside a dim pin (a hole's lit chamfer, 4-10 px to one side)
    fails the wide bar test; a bar :data:`_NEAR` px either side of the pin's line is still
    there (the mean over the gap of the centre minus its two near sides, above three times
    the noise of that mean).
    """
    n = r_bot - r_top - 1
    if n <= 0:
        return True
    acc = 0.0
    for j, r in enumerate(range(r_top + 1, r_bot)):
        x = k + round(x_top + (x_bot - x_top) * (j + 1) / (n + 1))
        if x - _NEAR < 0 or x + _NEAR >= a.shape[1]:
            return False
        acc += float(a[r, x]) - 0.5 * (float(a[r, x - _NEAR]) + float(a[r, x + _NEAR]))
    return acc / n > max(3.0 * 1.23 * sigma / np.sqrt(n), 2.0)


def _longest_run(rows: npt.NDArray[np.intp], xs: npt.NDArray[np.intp], a: npt.NDArray[np.int16] | None = None,
                 sigma: float = 0.0, k: int = 0) -> npt.NDArray[np.intp]:
    """The longest run of rows of one pin (:func:`_runs`), runs joined across gaps the pin bridges.

    Two runs one above the other, at most :data:`_BRIDGE_ROWS` apart, whose columns line up
    (2 px, and 1 px per 4 rows of gap), are one pin when a narrow bar joins them
    (:func:`_bridged`): a dim pin crossing a lit hole's crescent, or the face's far edge, is
    not cut in two there (its tip was the crossing's row).
    """
    runs = _runs(rows, xs)
    chains: list[list[int]] = []  # each a list of indices into rows, in order
    for first, last in runs:
        joined = False
        # a run joined below a gap is the pin going on: several rows long (a hole's lit crescent
        # below the tip is two or three rows, and joined to the pin it moved the tip 9-10 px down)
        if a is not None and last - first + 1 >= _MIN_JOINED_ROWS:
            for chain in chains:
                end = chain[-1]
                gap = int(rows[first]) - int(rows[end]) - 1
                if not (0 <= gap <= _BRIDGE_ROWS):
                    continue
                # columns compared over up to 5 rows each side (one noisy row moves a single one)
                x_end = float(np.median(xs[rows[chain[-5:]]]))
                x_first = float(np.median(xs[rows[first : min(first + 5, last + 1)]]))
                if abs(x_first - x_end) > 2 + gap // 4:
                    continue
                if _bridged(a, int(rows[end]), round(x_end), int(rows[first]), round(x_first), k, sigma):
                    chain.extend(range(first, last + 1))
                    joined = True
                    break
        if not joined:
            chains.append(list(range(first, last + 1)))
    best = max(chains, key=lambda c: int(rows[c[-1]]) - int(rows[c[0]]), default=[])
    return rows[np.array(best, dtype=np.intp)] if best else rows[:0]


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
