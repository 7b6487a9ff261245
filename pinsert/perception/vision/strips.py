"""The window strips: the servo's per-frame test of the pin's tip, and the pin's shoulder."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.perception.vision._common import (
    Image,
    VisionError,
    Window,
    _check_image,
    _median_few,
    _noise_sigma,
)

MARGIN_ABOVE = 3
"""Rows above a strip that :func:`measure_strip` reads (the pin must come from above)."""
MARGIN_BELOW = 3
"""Rows below a strip that :func:`measure_strip` reads (to see a tip just past the band)."""


@dataclass(frozen=True)
class Strip:
    """A window strip: a band of rows ``y <= row < y + height``, columns ``x0..x1``.

    ``y`` is the strip's **top edge** in continuous pixel coordinates (the pin's tip enters
    the strip when its row reaches ``y``; a pixel row ``r`` covers ``[r - 0.5, r + 0.5]``).

    Attributes:
        y: Top edge row.
        height: Band height, px (the report's 4).
        x0: First column.
        x1: Last column.
        side_px: Distance from a pixel to the two background samples of the bar test; pins
            up to about ``2 * side_px - 2`` px wide respond fully.
    """

    y: float
    height: float = 4.0
    x0: float = 0.0
    x1: float = math.inf
    side_px: int = 6

    def __post_init__(self) -> None:
        if not (math.isfinite(self.y) and self.height > 0 and self.x1 > self.x0 and self.side_px >= 2):
            raise VisionError(
                f"a strip needs a finite y, height > 0, x1 > x0 and side_px >= 2, got {self}"
            )

    @classmethod
    def around(cls, window: Window, y: float, *, height: float = 4.0, extra: float = 40.0) -> Strip:
        """A strip at top row ``y``, ``extra`` px wider than ``window`` (half on each side)."""
        return cls(y=y, height=height, x0=window.x0 - extra / 2.0, x1=window.x1 + extra / 2.0)

    @property
    def bottom(self) -> float:
        """``y + height``: the band's lower edge."""
        return self.y + self.height


@dataclass(frozen=True)
class StripReading:
    """What a strip sees in one frame.

    Attributes:
        present: A pin comes into the measured rows from above.
        tip_in: Its tip lies inside the band (``y <= tip_y < y + height``).
        entered: Its tip has reached the band's top edge (inside it or past it).
        tip_y: Sub-pixel row of the tip, when the tip is within the rows read (the band
            and ``MARGIN_ABOVE``/``MARGIN_BELOW`` rows around it).
        x_centroid: Pin's x centroid inside the band (or just above it), px.
        contrast: Pin's brightness above its local background, grey levels.
        noise: Estimated sensor noise, grey levels (the threshold is a multiple of it).
    """

    present: bool
    tip_in: bool = False
    entered: bool = False
    tip_y: float | None = None
    x_centroid: float | None = None
    contrast: float = 0.0
    noise: float = 0.0


_NO_PIN = StripReading(False)
_TOP_ROWS = 3
"""Rows above the band in which the pin must be seen coming from above (at most ``MARGIN_ABOVE``)."""
_PEAK_NOISE = 1.3 / math.sqrt(3.0 * _TOP_ROWS)
"""Noise of the top rows' bar response (3 rows x 3 columns of ``I - max(L, R)``) per sigma of a pixel."""
_CENTRE_NOISE = math.sqrt(1.0 / _TOP_ROWS + 1.0 / (3.0 * _TOP_ROWS))
"""Noise of the centre (a mean of the top rows) minus a side level (median of 3 such means) per sigma of a pixel."""


def measure_strip(image: Image, strip: Strip, *, background: float | None = None) -> StripReading:
    """Test one strip: is the pin's tip in it, where exactly, and the pin's x centroid.

    Reads only the band and a few rows around it. A pixel belongs to a bright bar when it
    exceeds both background samples ``side_px`` to its left and right (``I - max(L, R)``:
    zero for an edge or a gradient, the bar's contrast for a bar). The threshold adapts to
    the frame: a multiple of the noise measured in the same rows, and a fraction of the
    local background. The pin must come from above (present in the top rows, above the
    band), and be brighter than the local background level, not just than its two sides.
    The tip row is sub-pixel: the sum, down the pin's centre columns, of each row's bar
    strength over the full strength (the covered fraction of each row).

    Args:
        image: Front-lit grey frame.
        strip: The strip.
        background: Optional known background grey level near the pin (else measured).

    Returns:
        The reading; ``present`` False when no pin is in the measured rows.
    """
    h, w = image.shape
    k = strip.side_px
    r0 = max(math.floor(strip.y) - MARGIN_ABOVE, 0)
    r1 = min(math.ceil(strip.y + strip.height) + MARGIN_BELOW, h)
    c0 = max(math.floor(strip.x0) - k, 0)
    c1 = min(math.ceil(strip.x1) + k + 1 if math.isfinite(strip.x1) else w, w)
    if r1 - r0 < 4 or c1 - c0 < 2 * k + 3:
        return _NO_PIN
    a = image[r0:r1, c0:c1].astype(np.int16)
    found = _bar_at_top(image, a, strip, r0, c0, background)
    if isinstance(found, StripReading):
        return found
    xp, level, sigma = found
    return _tip_and_centroid(a, strip, r0, c0, xp, level, sigma)


def _bar_at_top(
    image: Image, a: npt.NDArray[np.int16], strip: Strip, r0: int, c0: int, background: float | None
) -> tuple[int, float, float] | StripReading:
    """The pin's column in the top rows read, its contrast and the noise; or a no-pin reading."""
    w = image.shape[1]
    k = strip.side_px
    mid = a[:, k:-k]
    left = a[:, : -2 * k]
    right = a[:, 2 * k :]
    nt = _TOP_ROWS
    top = (mid[:nt] - np.maximum(left[:nt], right[:nt])).sum(axis=0)
    # over three columns (the pin is wider): the noise of the peak falls by sqrt(3), the pin's
    # response hardly; the threshold below is six times the noise of what is compared with it
    top3 = top.astype(np.float64)
    if top3.size >= 3:
        top3[1:-1] = (top3[:-2] + top3[1:-1] + top3[2:]) / 3.0
    xp = int(top3.argmax())
    peak = float(top3[xp]) / nt
    sigma = _noise_sigma(a)
    # Each side's level: the median of samples k, k + 2 and k + 4 px out (those inside the
    # rows read), so that a narrow bright feature beside the pin (a hole's lit rim) is not
    # taken for its side.
    xa = c0 + k + xp
    col_mean = a[:nt].mean(axis=0)
    # each side's column levels: the median over every row read (a hole's lit crescent or its
    # dark inside beside the pin covers a few of them, not most)
    cols = [j for j in (xp, xp - 2, xp - 4, xp + 2 * k, xp + 2 * k + 2, xp + 2 * k + 4) if 0 <= j < a.shape[1]]
    col_med = dict(zip(cols, np.median(a[:, cols], axis=0).tolist(), strict=True))
    side_l = _median_few([col_med[j] for j in (xp, xp - 2, xp - 4) if j in col_med])
    side_r = _median_few([col_med[j] for j in (xp + 2 * k, xp + 2 * k + 2, xp + 2 * k + 4) if j in col_med])
    bg = min(side_l, side_r) if background is None else float(background)
    bg_hi = max(side_l, side_r) if background is None else float(background)
    # A pin is a specular bar, much brighter than the diffuse surfaces around it: brighter than
    # its brighter side by as much again. A wire's lit stripe on a dark background, a sliver of
    # face between a wire and the rim, or the gap between two wires are not.
    # the peak is a mean of 3 rows x 3 columns of (centre - brighter side): noise about 0.43 sigma
    thr = max(6.0 * _PEAK_NOISE * sigma, 0.4 * bg, 3.0)
    if peak < thr:
        return StripReading(False, noise=sigma)
    centre = float(col_mean[xp + k])
    level = centre - bg
    # (the comparison within twice its own noise: a dim gold pin is about twice as bright as the
    # lit face, and the noise alone must not decide)
    if centre - bg_hi < max(thr, bg_hi - 2.0 * _CENTRE_NOISE * sigma):
        return StripReading(False, noise=sigma)
    # A pin's tip hangs from a long body: the bar must continue well above the rows read
    # (a highlight on a chamfer, or a sliver of face between a wire and the rim, does not).
    above = [r for r in (r0 - 8, r0 - 16, r0 - 24) if r >= 0]
    if above and 3 + k <= xa < w - 3 - k:
        rows_a = image[above, xa - 3 - k : xa + 4 + k].astype(np.int16)
        resp_a = rows_a[:, k:-k] - np.maximum(rows_a[:, : -2 * k], rows_a[:, 2 * k :])
        if float(resp_a.max(axis=1).min()) < 0.5 * peak:
            return StripReading(False, noise=sigma)
    return xp, level, sigma


def _tip_and_centroid(
    a: npt.NDArray[np.int16], strip: Strip, r0: int, c0: int, xp: int, level: float, sigma: float
) -> StripReading:
    """The sub-pixel tip row down the pin's centre columns, and the x centroid in the band."""
    k = strip.side_px
    mid = a[:, k:-k]
    left = a[:, : -2 * k]
    right = a[:, 2 * k :]
    # Bar strength (twice, linear background from the two sides) around the pin's column.
    wlo, whi = max(xp - (k - 1), 0), min(xp + k, mid.shape[1])
    lin = 2 * mid[:, wlo:whi] - left[:, wlo:whi] - right[:, wlo:whi]
    c = xp - wlo
    s = lin[:, max(c - 1, 0) : c + 2].sum(axis=1).tolist()
    full = (s[0] + s[1] + s[2]) / 3.0 if s[2] > 0.5 * s[0] else 0.5 * (s[0] + s[1])
    if full <= 0 or s[2] < 0.3 * full:
        return StripReading(False, noise=sigma)
    n = len(s)
    run = n
    for i in range(n):
        if s[i] < 0.5 * full:
            run = i
            break
    tip_y: float | None
    if run >= n:
        tip_y = None
        entered = True
        tip_in = False
    else:
        acc = 0.0
        for i in range(min(run + 2, n)):
            acc += min(max(s[i] / full, 0.0), 1.0)
        tip_y = r0 - 0.5 + acc
        entered = tip_y >= strip.y
        tip_in = strip.y <= tip_y < strip.bottom
    # x centroid over the band's rows that the pin covers (or the rows just above it).
    b0 = max(math.ceil(strip.y - 0.5) - r0, 0)
    b1 = min(math.floor(strip.bottom - 0.5) - r0 + 1, run if tip_y is not None else n)
    if b1 <= b0:
        b0, b1 = 0, max(min(run, 2), 1)
    colw = np.clip(lin[b0:b1], 0, None).sum(axis=0)
    tot = float(colw.sum())
    xc = c0 + k + wlo + float(colw @ np.arange(colw.size)) / tot if tot > 0 else None
    return StripReading(
        present=True,
        tip_in=tip_in,
        entered=entered,
        tip_y=tip_y,
        x_centroid=xc,
        contrast=level,
        noise=sigma,
    )


def pin_shoulder(
    image: Image,
    x: float,
    tip_y: float,
    *,
    level: float = 0.6,
    body: tuple[float, float] = (12.0, 6.0),
    below: float = 4.0,
) -> float | None:
    """A point fixed on the pin near its tip, found without the background: the shoulder.

    The row, down the pin's centre line, where its brightness falls to ``level`` of the
    body's just above (the body's highlight rounding over onto the tip's cap). The centre
    line is three columns at ``x - 1, x, x + 1``, interpolated, so the samples move with
    the pin; the body's brightness is the median over the rows ``tip_y - body[0]`` to
    ``tip_y - body[1]``.

    Why: where a rounded tip meets a background of about its own brightness (a dim gold
    tip over the lit connector face), the tip's last rows are not visible, and any
    estimate of the silhouette's end (:func:`measure_strip`'s ``tip_y``) moves with what
    lies behind the tip. Within the pin the samples are pin only, and a ratio of two of
    them does not depend on the light's level, the finish's reflectance or the gradient
    across the frame. The shoulder is not the tip: it lies a pin-dependent distance above
    it, so a servo measures that distance once over a dark background and adds it
    (``skills.procedure``: strip 1, then strip 2).

    Args:
        image: Front-lit grey frame.
        x: The pin's centre column near the tip (sub-pixel), e.g. a strip's x centroid.
        tip_y: Approximate tip row (the silhouette's end), px.
        level: Fraction of the body's brightness that defines the shoulder.
        body: Rows above ``tip_y`` (from, to) whose median brightness is the body's.
        below: Rows below ``tip_y`` searched for the crossing.

    Returns:
        The shoulder's sub-pixel row, or ``None`` when the pin is not bright enough or no
        crossing is found.
    """
    img = _check_image(image)
    h, w = img.shape
    x0 = math.floor(x)
    fx = x - x0
    r0 = max(math.floor(tip_y - body[0]), 0)  # near the frame's top edge: fewer body rows
    r1 = math.ceil(tip_y + below) + 1
    b1 = math.floor(tip_y - body[1]) - r0 + 1
    if not (0.0 < level < 1.0) or x0 < 1 or x0 + 2 >= w or r1 > h or b1 < 3:
        return None
    a = img[r0:r1, x0 - 1 : x0 + 3].astype(np.float64)
    # three samples one column apart, centred on x: columns x0-1..x0+2 interpolated by fx
    v = ((1.0 - fx) * a[:, :3] + fx * a[:, 1:]).sum(axis=1)
    b0 = 0
    ref = float(np.median(v[b0:b1]))
    thr = level * ref
    sigma = _noise_sigma(img[r0 : r0 + b1, max(x0 - 8, 0) : x0 + 9].astype(np.int16))
    if ref - thr < 6.0 * sigma * math.sqrt(3.0):
        return None
    for i in range(b1, v.size):
        if v[i] < thr:
            prev = float(v[i - 1])
            if prev < thr:  # the body window itself already dims: not a shoulder
                return None
            return float(r0 + i - 1 + (prev - thr) / (prev - float(v[i])))
    return None

