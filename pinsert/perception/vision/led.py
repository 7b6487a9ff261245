"""The LED pin's LED: the brightest compact blob, and its lowest point (the reference point)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pinsert.perception.vision._common import Image, Point, Window, _check_image, _noise_sigma, _roi


@dataclass(frozen=True)
class LedBlob:
    """The LED pin's LED.

    Attributes:
        centroid: Area centroid of the blob.
        bottom: Sub-pixel lowest point of the blob (the reference point): its lower edge at
            half height below the centroid.
        area: Blob area, px (coverage-weighted).
        peak: Brightest grey level in the blob.
        saturated: Whether the blob's core is saturated.
        radius_px: Distance from the centroid down to the lower edge, px.
    """

    centroid: Point
    bottom: Point
    area: float
    peak: float
    saturated: bool
    radius_px: float = math.nan

    def contact(self, vertical_ratio: float) -> Point:
        """Image of the LED's lowest *physical* point (where it touches the surface).

        A round LED of radius ``r`` centred ``r`` above its contact point has a silhouette of
        radius ``r_px`` but its contact point appears only ``vertical_ratio * r_px`` below the
        centre, ``vertical_ratio`` being the image length of a vertical segment over that of
        an equal segment across the line of sight there (``cos`` of the view's elevation; see
        :func:`pinsert.perception.geometry.vertical_ratio`, measured from the face homography).
        """
        return (self.centroid[0], self.centroid[1] + vertical_ratio * self.radius_px)


def find_led(image: Image, *, roi: Window | None = None) -> LedBlob | None:
    """Find the LED (the brightest compact blob) and its lowest point.

    The threshold sits halfway between the region's median (background) and its peak. The
    blob's coverage-weighted moments (weights ``(I - background) / (peak - background)``,
    clipped to [0, 1]) give its centroid.

    Returns:
        The LED, or ``None`` if no blob stands clearly above the background.

    The lowest point is where the three columns through the centroid fall to half the blob's
    height (background to peak), or, for a saturated LED, below the clipped core, interpolated
    between rows.
    """
    img = _check_image(image)
    sub, ox, oy = _roi(img, roi)
    bg = float(np.median(sub[::2, ::2]))
    peak = float(sub.max())
    a16 = sub.astype(np.int16)
    sigma = _noise_sigma(a16)
    if peak - bg < max(8.0 * sigma, 0.25 * max(bg, 8.0), 10.0):
        return None
    thr = bg + 0.5 * (peak - bg)
    mask = (sub >= thr).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    py, px = np.unravel_index(int(np.argmax(sub)), sub.shape)
    lab = int(labels[py, px]) or 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x0, y0, bw, bh, npx = (int(v) for v in stats[lab])
    # An LED is a compact, round blob, not a lit surface.
    if npx > 0.02 * sub.size or not (0.5 <= bw / max(bh, 1) <= 2.0) or npx < 0.5 * bw * bh:
        return None
    m = 2
    c0, r0 = max(x0 - m, 0), max(y0 - m, 0)
    c1, r1 = min(x0 + bw + m, sub.shape[1]), min(y0 + bh + m, sub.shape[0])
    a = sub[r0:r1, c0:c1].astype(np.float64)
    wts = np.clip((a - bg) / max(peak - bg, 1e-9), 0.0, 1.0)
    # Keep only the component (and its blurred rim), not neighbouring bright structures.
    near = cv2.dilate((labels[r0:r1, c0:c1] == lab).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    wts *= near
    area = float(wts.sum())
    if area <= 0:
        return None
    ys, xs = np.mgrid[r0:r1, c0:c1]
    cx = float((wts * xs).sum()) / area
    cy = float((wts * ys).sum()) / area
    # Lowest point: where the columns through the centroid fall below half the blob's height.
    # For a saturated LED the edge of the clipped core is where the disc covers about half a
    # pixel (the glow and the clipping widen the half-height contour instead).
    half = 0.98 * peak if peak >= 254 else bg + 0.5 * (peak - bg)
    xc = round(cx) - c0
    cols = a[:, max(xc - 1, 0) : xc + 2].mean(axis=1)
    start = min(max(round(cy) - r0, 0), cols.size - 1)
    last = start
    while last + 1 < cols.size and cols[last + 1] >= half:
        last += 1
    if last + 1 < cols.size and cols[last] > cols[last + 1]:
        by = r0 + last + (cols[last] - half) / (cols[last] - cols[last + 1])
    else:
        by = r0 + last + 0.5
    bx = cx
    return LedBlob(
        centroid=(cx + ox, cy + oy),
        bottom=(bx + ox, by + oy),
        area=area,
        peak=peak,
        saturated=peak >= 254,
        radius_px=float(by - cy),
    )

