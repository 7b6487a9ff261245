"""Vision of the procedure as pure functions over 8-bit grey frames.

Everything here works in pixels (``x`` = column, ``y`` = row, pixel centres at integers) and
adapts its thresholds to the frame: no fixed grey level, no camera parameter, no
millimetres-per-pixel. The connector layout (datasheet mm) is used only through the
homography of the face plane that :func:`analyse_backlit` fits.

Functions:

- :func:`analyse_backlit`: connector window, hole centroids, registration mark, hole
  numbering, face homography and the predicted image of every hole.
- :func:`find_led`: the LED pin's LED blob and its lowest point (the reference point).
- :func:`measure_strip`: the servo test of one window strip (tip inside, tip row, x
  centroid); cheap enough to run on every frame.
- :func:`find_pin`: the pin anywhere in a region: tip, x centroid, lean.
- :func:`lighting_quality`: is the frame usable, and what exposure change would make it so.

See ``docs/vision.md``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.base.errors import PinsertError
from pinsert.perception.connector import ConnectorLayout
from pinsert.perception.geometry import GeometryError, apply_homography, fit_homography

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]

__all__ = [
    "HoleAnalysis",
    "LedBlob",
    "Lighting",
    "PinObservation",
    "Strip",
    "StripReading",
    "VisionError",
    "Window",
    "analyse_backlit",
    "find_led",
    "find_pin",
    "lighting_quality",
    "measure_strip",
    "pin_shoulder",
]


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


# ---------------------------------------------------------------------------------------- back-lit analysis


@dataclass(frozen=True)
class HoleAnalysis:
    """What a back-lit frame shows of the connector.

    Attributes:
        ok: Whether the analysis succeeded (``reason`` says why not).
        reason: Empty when ``ok``; otherwise what went wrong, for a log or a recovery.
        window: Bounding box of the connector face's image.
        found: Sub-pixel centroid ``(x, y)`` of every hole that was seen, by hole number.
        missing: Hole numbers expected but not seen (occluded by wires, dark): reported, not
            guessed; their positions are in ``predicted``.
        mark: Centroid of the registration mark, or ``None`` if it was not seen.
        homography: Layout ``(u, v)`` mm -> image px, 3 x 3 (``None`` when not ``ok``).
        predicted: Image position of every hole from the homography, by hole number.
        residual_px: RMS distance of found centroids from their predictions.
        rotation_deg: Rough rotation of the layout in the image, degrees (diagnostic).
    """

    ok: bool
    reason: str = ""
    window: Window | None = None
    found: dict[int, Point] = field(default_factory=dict)
    missing: tuple[int, ...] = ()
    mark: Point | None = None
    homography: FloatArray | None = None
    predicted: dict[int, Point] = field(default_factory=dict)
    residual_px: float = math.nan
    rotation_deg: float = math.nan


@dataclass(frozen=True)
class _Blob:
    x: float
    y: float
    mass: float
    peak: float
    dark_edge: bool


def _blob_centroid(
    img: Image, x0: int, y0: int, bw: int, bh: int, sigma: float = 0.0, margin: int = 2
) -> _Blob | None:
    """Background-subtracted intensity centroid of a bright blob in its grown bounding box."""
    h, w = img.shape
    c0, r0 = max(x0 - margin, 0), max(y0 - margin, 0)
    c1, r1 = min(x0 + bw + margin, w), min(y0 + bh + margin, h)
    a = img[r0:r1, c0:c1].astype(np.float64)
    if a.shape[0] < 3 or a.shape[1] < 3:
        return None
    border = np.concatenate([a[0], a[-1], a[1:-1, 0], a[1:-1, -1]])
    bg = _median(border)
    # Something much darker than the face at the blob's edge: a wire passing in front.
    dark_edge = int(np.count_nonzero((border < 0.6 * bg) & (border < bg - 4.0 * sigma))) >= 2
    peak = float(a.max()) - bg
    if peak <= 0:
        return None
    # Weights above a fifth of the blob's height: the faint chamfer crescent that the front
    # light puts on one side of a hole stays below it, and a symmetric blob stays unbiased
    # (0.15-0.2 gave the smallest errors in the simulated cell, 0.5 about twice as large).
    wts = a - (bg + 0.2 * peak)
    np.clip(wts, 0.0, None, out=wts)
    m = float(wts.sum())
    if m <= 0:
        return None
    cx = float(wts.sum(axis=0) @ np.arange(c0, c1)) / m
    cy = float(wts.sum(axis=1) @ np.arange(r0, r1)) / m
    area = float(np.clip((a - bg) / peak, 0.0, 1.0).sum())
    return _Blob(cx, cy, area, peak, dark_edge)


def _layout_moments(layout: ConnectorLayout) -> FloatArray:
    if layout.shape == "circle":
        r = layout.size[0] / 2.0
        return np.eye(2) * (r * r / 4.0)
    wu, dv = layout.size
    return np.diag([wu * wu / 12.0, dv * dv / 12.0])


def _sqrtm(c: FloatArray) -> FloatArray:
    vals, vecs = np.linalg.eigh(c)
    vals = np.clip(vals, 1e-12, None)
    return np.asarray((vecs * np.sqrt(vals)) @ vecs.T)


def analyse_backlit(
    image: Image,
    layout: ConnectorLayout,
    *,
    expected: Window | None = None,
    prior: npt.ArrayLike | None = None,
) -> HoleAnalysis:
    """Analyse a back-lit frame: connector window, holes, registration mark, numbering.

    The face is the dark region in the bright back-lit surroundings (Otsu threshold, wires
    removed by a horizontal opening); holes are the bright blobs inside it, located by
    background-subtracted intensity centroids. The layout is matched to the blobs by a
    search over the in-plane rotation (the face's image moments give the rest of a first
    affine guess), the registration mark (the largest bright blob that is not a hole)
    resolving the layout's symmetry; then a homography is fitted from the matched holes and
    the matching is repeated with it. Holes whose blob is much fainter than the others
    (partly covered by a wire) are reported missing and left out of the fit.

    Args:
        image: Back-lit grey frame.
        layout: The connector's layout.
        expected: Where the connector should be (searched with a margin), if known.
        prior: The face homography of an earlier analysis of the same connector (layout mm
            -> image px), e.g. from before wires were inserted. The blobs are then matched to
            its predictions first, which stays reliable when wires hide many holes; the
            search below is the fall-back.

    Returns:
        The analysis (``ok`` False with a ``reason`` when it cannot be done).
    """
    img = _check_image(image)
    off_x = off_y = 0
    if expected is not None:
        img, off_x, off_y = _roi(img, expected.grown(10))
    lo, hi = _percentile_u8(img[::2, ::2], (1.0, 99.5))
    if hi < 20 or hi - lo < 12:
        return HoleAnalysis(False, f"dark or flat frame (grey levels {lo:.0f}..{hi:.0f})")
    thr, _ = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    dark = (img < thr).astype(np.uint8)
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return HoleAnalysis(False, "no connector: no dark face in the back-lit frame")
    face = max(contours, key=cv2.contourArea)
    if cv2.contourArea(face) < 400:
        return HoleAnalysis(False, "no connector: the dark region is too small for a face")
    fx, fy, fw, fh = cv2.boundingRect(face)
    mask_window = Window(float(fx + off_x), float(fy + off_y), float(fx + fw - 1 + off_x), float(fy + fh - 1 + off_y))
    filled = np.zeros_like(dark)
    cv2.drawContours(filled, [face], -1, 1, thickness=-1)
    inside = filled > 0

    # Bright blobs inside the face: holes, the mark, fragments of partly covered holes. A
    # horizontal top-hat (wider than the mark) takes away the face's own level and gradient.
    k = max(15, fw // 8) | 1
    tophat = cv2.morphologyEx(img, cv2.MORPH_TOPHAT, np.ones((1, k), np.uint8))
    sigma = _noise_sigma(img.astype(np.int16))
    th_vals = np.asarray(tophat[inside], dtype=np.uint8)  # a top-hat of 8-bit data is 8-bit
    top = _percentile_u8(th_vals, (99.5,))[0] if th_vals.size else 0.0
    hole_thr = max(0.3 * top, 6.0 * sigma, 3.0)
    bright = ((tophat > hole_thr) & inside).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(bright, connectivity=8)
    blobs: list[_Blob] = []
    for i in range(1, n):
        x0, y0, bw, bh, area = (int(v) for v in stats[i])
        if area < 3:
            continue
        b = _blob_centroid(img, x0, y0, bw, bh, sigma)
        if b is not None:
            blobs.append(b)
    if len(blobs) < 3:
        return HoleAnalysis(False, f"too few bright holes in the face ({len(blobs)})", window=mask_window)
    pts = np.array([[b.x, b.y] for b in blobs])
    masses = np.array([b.mass for b in blobs])

    lay_uv = np.array([[h.u, h.v] for h in layout.holes])
    numbers = layout.numbers
    mark_uv = np.array(layout.mark, dtype=float)
    hole_area = math.pi * layout.hole_diameter**2 / 4.0
    mark_ratio = layout.mark_size[0] * layout.mark_size[1] / hole_area

    # Mark candidate: the blob whose size relative to the median blob is nearest the layout's
    # mark-to-hole area ratio; blobs far bigger than any feature (lit background seen through
    # a gap) are dropped.
    med = _median(masses)
    rel = masses / max(med, 1e-9)
    mark_idx: list[int] = []
    if mark_ratio > 1.4 and len(blobs) > 3:
        fit = np.abs(np.log(np.maximum(rel, 1e-9) / mark_ratio))
        cand = int(np.argmin(fit))
        if fit[cand] < math.log(1.6):
            mark_idx = [cand]
    limit = 1.6 * max(mark_ratio, 1.0)
    hole_idx = np.array([i for i in range(len(blobs)) if i not in mark_idx and rel[i] < limit])
    if hole_idx.size < 3:
        return HoleAnalysis(False, f"too few bright holes in the face ({hole_idx.size})", window=mask_window)
    hp = pts[hole_idx]
    if len(hp) < 3:
        return HoleAnalysis(False, f"too few bright holes in the face ({len(hp)})", window=mask_window)
    nn = np.linalg.norm(hp[:, None] - hp[None], axis=-1)
    np.fill_diagonal(nn, np.inf)
    tol = 0.35 * _median(nn.min(axis=1))
    # Hypotheses: three neighbouring blobs near the middle <-> a hole and two of its neighbours.
    src = _layout_triplets(tuple((float(u), float(v)) for u, v in lay_uv))
    lay_h = np.c_[lay_uv, np.ones(len(lay_uv))]
    marker = np.full(img.shape, 255, np.uint8)
    hh, ww = img.shape
    marker[np.clip(np.round(hp[:, 1]).astype(int), 0, hh - 1), np.clip(np.round(hp[:, 0]).astype(int), 0, ww - 1)] = 0
    dist = np.asarray(cv2.distanceTransform(marker, cv2.DIST_L2, cv2.DIST_MASK_PRECISE), dtype=np.float32)
    mark_pt = pts[mark_idx[0]] if mark_idx else None
    # Anchors: clean blobs (no wire at their edge, normal size), most central first.
    rel_h = rel[hole_idx]
    clean = [j for j in range(len(hp)) if not blobs[int(hole_idx[j])].dark_edge and 0.6 < rel_h[j] < 1.6]
    centre_h = np.median(hp, axis=0)
    anchors = sorted(clean, key=lambda j: float(np.hypot(*(hp[j] - centre_h))))
    masses_h = masses[hole_idx]
    dark_edges = [blobs[i].dark_edge for i in hole_idx]
    all_pts = np.array([[b.x, b.y] for b in blobs])

    def attempt(mark_pt: FloatArray | None) -> tuple[FloatArray, dict[int, int], float, Point | None] | str:
        best_score = -np.inf
        current: FloatArray | None = None
        rotation = math.nan
        for j0 in anchors[:4]:
            hyp = _score_hypotheses(hp, nn, j0, src, lay_h, dist, tol, mark_uv, mark_pt)
            if hyp is None:
                continue
            sc, pr, rt = hyp
            if sc > best_score:
                best_score, current, rotation = sc, pr, rt
            if sc >= 4.0 * 0.8 * len(clean) - 3.0:
                break
        if current is None:
            return "cannot match the bright blobs to the layout"
        return refined(current, rotation)

    def refined(
        start: FloatArray, rotation: float
    ) -> tuple[FloatArray, dict[int, int], float, Point | None] | str:
        hmat, matched = _refine(start, hp, masses_h, dark_edges, lay_uv, lay_h, tol)
        if hmat is None or len(matched) < 4:
            return f"too few holes matched to the layout ({len(matched)} of {len(numbers)})"
        # The mark: an unmatched blob, bigger than a hole, where the homography puts the mark.
        pm_img = apply_homography(hmat, mark_uv)[0]
        used = {int(hole_idx[j]) for j in matched.values()}
        mark: Point | None = None
        best_d = max(4.0, 0.5 * tol)
        for i in range(len(blobs)):
            if i in used or rel[i] < 1.3:
                continue
            dmk = float(np.hypot(*(all_pts[i] - pm_img)))
            if dmk < best_d:
                best_d = dmk
                mark = (float(all_pts[i, 0] + off_x), float(all_pts[i, 1] + off_y))
        return hmat, matched, rotation, mark

    mark_pt = pts[mark_idx[0]] if mark_idx else None
    result: tuple[FloatArray, dict[int, int], float, Point | None] | str = "no prior"
    if prior is not None:
        start = np.asarray(prior, dtype=float)
        if off_x or off_y:
            start = np.array([[1.0, 0.0, -off_x], [0.0, 1.0, -off_y], [0.0, 0.0, 1.0]]) @ start
        result = refined(apply_homography(start, lay_uv), math.nan)
    if isinstance(result, str):
        result = attempt(mark_pt)
    if mark_pt is not None and (isinstance(result, str) or result[3] is None):
        # The mark candidate was not confirmed by the fit: number the holes by the nominal rotation.
        alt = attempt(None)
        if not isinstance(alt, str) and (isinstance(result, str) or len(alt[1]) >= len(result[1])):
            result = alt
    if isinstance(result, str):
        return HoleAnalysis(False, result, window=mask_window)
    hmat, matched, rotation, mark = result
    pts = hp
    if off_x or off_y:
        hmat = np.array([[1.0, 0.0, off_x], [0.0, 1.0, off_y], [0.0, 0.0, 1.0]]) @ hmat
    predicted_all = apply_homography(hmat, lay_uv)
    found = {numbers[k]: (float(pts[j, 0] + off_x), float(pts[j, 1] + off_y)) for k, j in sorted(matched.items())}
    res = np.array([np.hypot(*(np.array(found[numbers[k]]) - predicted_all[k])) for k in matched])
    missing = tuple(numbers[k] for k in range(len(numbers)) if k not in matched)
    window = _face_window(hmat, layout)
    reason = "" if mark is not None else "registration mark not seen: numbering from the nominal rotation"
    return HoleAnalysis(
        ok=True,
        reason=reason,
        window=window,
        found=found,
        missing=missing,
        mark=mark,
        homography=hmat,
        predicted={numbers[k]: (float(p[0]), float(p[1])) for k, p in enumerate(predicted_all)},
        residual_px=float(np.sqrt((res**2).mean())),
        rotation_deg=rotation,
    )


@lru_cache(maxsize=32)
def _layout_triplets(lay_uv: tuple[tuple[float, float], ...]) -> FloatArray:
    """Every hole with two of its near neighbours, as ``[u v 1]`` rows (T, 3, 3); per layout, cached."""
    uv = np.array(lay_uv, dtype=float)
    lnn = np.linalg.norm(uv[:, None] - uv[None], axis=-1)
    np.fill_diagonal(lnn, np.inf)
    trip: list[tuple[int, int, int]] = []
    for k0 in range(len(uv)):
        ranked = np.argsort(lnn[k0])
        near = [int(v) for v in ranked[: min(12, len(uv) - 1)] if lnn[k0, v] <= 2.2 * lnn[k0, ranked[0]]]
        trip.extend((k0, k1, k2) for k1 in near for k2 in near if k1 != k2)
    tri = np.array(trip)
    src = np.concatenate([uv[tri], np.ones((len(tri), 3, 1))], axis=2)
    src = src[np.abs(np.linalg.det(src)) > 1e-9]
    src.flags.writeable = False
    return src


def _refine(
    current: FloatArray,
    pts: FloatArray,
    masses: FloatArray,
    dark_edges: list[bool],
    lay_uv: FloatArray,
    lay_h: FloatArray,
    tol: float,
) -> tuple[FloatArray | None, dict[int, int]]:
    """Match predicted holes to blobs, fit the homography, predict again; a few rounds."""
    hmat: FloatArray | None = None
    matched: dict[int, int] = {}
    excluded = {j for j in range(len(pts)) if dark_edges[j]}
    previous: tuple[dict[int, int], float] | None = None
    for _ in range(4):
        matched = {}
        used: set[int] = set()
        dd = np.linalg.norm(current[:, None, :] - pts[None, :, :], axis=-1)
        for k in np.argsort(dd.min(axis=1)):
            for jj in np.argsort(dd[k])[:3]:
                j = int(jj)
                if dd[k, j] < tol and j not in used and j not in excluded:
                    matched[int(k)] = j
                    used.add(j)
                    break
        # Partly covered holes: small compared with the others (image area of a layout area
        # element is det H / w^3).
        if hmat is not None and len(matched) >= 5:
            w3 = np.abs(lay_h @ hmat[2]) ** 3
            rel_m = {k: masses[j] * w3[k] for k, j in matched.items()}
            ref = _median(list(rel_m.values()))
            for k in [k for k, r in rel_m.items() if r < 0.8 * ref]:
                matched.pop(k, None)
        if len(matched) < 4:
            return None, matched
        if hmat is not None and previous == (matched, tol):
            break  # the same matches with the same tolerance: the same fit again
        previous = (dict(matched), tol)
        ks = sorted(matched)
        try:
            hmat = fit_homography(lay_uv[ks], pts[[matched[k] for k in ks]])
        except GeometryError:
            return None, matched
        current = apply_homography(hmat, lay_uv)
        tol = min(tol, max(1.5, 0.25 * tol))
    return hmat, matched


def _score_hypotheses(
    hp: FloatArray,
    nn: FloatArray,
    j0: int,
    src: FloatArray,
    lay_h: FloatArray,
    dist: npt.NDArray[np.float32],
    tol: float,
    mark_uv: FloatArray,
    mark_pt: FloatArray | None,
) -> tuple[float, FloatArray, float] | None:
    """Best layout hypothesis anchored at blob ``j0`` and two neighbours: (score, predicted, rotation)."""
    order = [int(v) for v in np.argsort(nn[j0]) if np.isfinite(nn[j0, v])]
    if not order:
        return None
    j1 = order[0]
    j2 = -1
    e1 = hp[j1] - hp[j0]
    for j in order[1:6]:
        e2 = hp[j] - hp[j0]
        if abs(e1[0] * e2[1] - e1[1] * e2[0]) > 0.4 * np.hypot(*e1) * np.hypot(*e2):
            j2 = j
            break
    if j2 < 0:
        return None
    dst = hp[[j0, j1, j2]]
    aff = np.linalg.solve(src, np.broadcast_to(dst, (len(src), 3, 2)))  # (T, 3, 2): [u v 1] @ aff
    lin_det = aff[:, 0, 0] * aff[:, 1, 1] - aff[:, 0, 1] * aff[:, 1, 0]
    pred = np.matmul(lay_h, aff)  # (T, N, 2)
    hh, ww = dist.shape
    xi = np.round(pred[..., 0]).astype(np.int64)
    yi = np.round(pred[..., 1]).astype(np.int64)
    inside_img = (xi >= 0) & (xi < ww) & (yi >= 0) & (yi < hh)
    d = np.where(inside_img, dist[np.clip(yi, 0, hh - 1), np.clip(xi, 0, ww - 1)], np.inf)  # (T, N)
    n_match = (d < tol).sum(axis=1)
    cost = np.where(d < tol, d, tol).sum(axis=1)
    score = n_match * 4.0 - cost / tol - np.where(lin_det < 0, 0.0, 1e4)  # the face is seen from above
    rot = np.degrees(np.arctan2(-aff[:, 0, 1], aff[:, 0, 0]))  # image direction of the layout's u axis
    if mark_pt is not None:
        pm = np.array([mark_uv[0], mark_uv[1], 1.0]) @ aff  # (T, 2)
        dm = np.linalg.norm(pm - mark_pt, axis=1)
        score -= np.minimum(dm / tol, 4.0) * 3.0
    else:
        score -= np.where(np.abs(rot) <= 25.0, 0.0, 1e3)
    best = int(np.argmax(score))
    return float(score[best]), pred[best], float(rot[best])


def _face_window(h: FloatArray, layout: ConnectorLayout) -> Window:
    if layout.shape == "circle":
        t = np.linspace(0.0, 2.0 * math.pi, 90, endpoint=False)
        r = layout.size[0] / 2.0
        outline = np.c_[r * np.cos(t), r * np.sin(t)]
    else:
        wu, dv = layout.size[0] / 2.0, layout.size[1] / 2.0
        outline = np.array([[-wu, -dv], [wu, -dv], [wu, dv], [-wu, dv]])
    p = apply_homography(h, outline)
    return Window(float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max()))


# ---------------------------------------------------------------------------------------- LED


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


# ---------------------------------------------------------------------------------------- strips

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
    mid = a[:, k:-k]
    left = a[:, : -2 * k]
    right = a[:, 2 * k :]
    top = (mid[:2] - np.maximum(left[:2], right[:2])).sum(axis=0)
    xp = int(top.argmax())
    peak = float(top[xp]) * 0.5
    sigma = _noise_sigma(a)
    # Each side's level: the median of samples k, k + 2 and k + 4 px out (on the two top rows;
    # those inside the rows read), so that a narrow bright feature beside the pin (a hole's
    # lit rim) is not taken for its side.
    xa = c0 + k + xp
    r_top = a[:2]
    side_l = _median_few([0.5 * (int(r_top[0, j]) + int(r_top[1, j])) for j in (xp, xp - 2, xp - 4) if j >= 0])
    side_r = _median_few([0.5 * (int(r_top[0, j]) + int(r_top[1, j]))
                          for j in (xp + 2 * k, xp + 2 * k + 2, xp + 2 * k + 4) if j < a.shape[1]])
    bg = min(side_l, side_r) if background is None else float(background)
    bg_hi = max(side_l, side_r) if background is None else float(background)
    # A pin is a specular bar, much brighter than the diffuse surfaces around it: brighter than
    # its brighter side by as much again. A wire's lit stripe on a dark background, a sliver of
    # face between a wire and the rim, or the gap between two wires are not.
    thr = max(6.0 * sigma, 0.4 * bg, 3.0)
    if peak < thr:
        return StripReading(False, noise=sigma)
    centre = 0.5 * (int(mid[0, xp]) + int(mid[1, xp]))
    level = centre - bg
    if centre - bg_hi < max(thr, bg_hi):
        return StripReading(False, noise=sigma)
    # A pin's tip hangs from a long body: the bar must continue well above the rows read
    # (a highlight on a chamfer, or a sliver of face between a wire and the rim, does not).
    above = [r for r in (r0 - 8, r0 - 16, r0 - 24) if r >= 0]
    if above and 3 + k <= xa < w - 3 - k:
        rows_a = image[above, xa - 3 - k : xa + 4 + k].astype(np.int16)
        resp_a = rows_a[:, k:-k] - np.maximum(rows_a[:, : -2 * k], rows_a[:, 2 * k :])
        if float(resp_a.max(axis=1).min()) < 0.5 * peak:
            return StripReading(False, noise=sigma)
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


# ---------------------------------------------------------------------------------------- pin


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
    # Longest run of rows whose column moves by at most 2 px from row to row. A run may bridge
    # a gap of a few rows: where a bright edge (the connector's rim) crosses a dim (gold) pin,
    # the bar test fails for a row or two, and the pin goes on below it.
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
    run = rows[best[0] : best[1]]
    if run.size < 8:
        return None
    # Sub-pixel centre of each row (linear background from the sides).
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
    yy = run.astype(np.float64)
    if run.size >= 3:
        slope, icpt = np.polyfit(yy, cx, 1)
    else:
        slope, icpt = 0.0, float(cx.mean())
    full = float(np.median(strength[: max(run.size - 3, 1)]))
    contrast = float(np.median(peaks[run]))
    # Tip: covered fraction of the last rows of the run and the two rows after it.
    last = int(run[-1])
    acc = 0.0
    r_start = max(last - 3, int(run[0]))
    for r in range(r_start, min(last + 3, sub.shape[0])):
        x = round(slope * r + icpt)
        lo, hi = max(x - (k - 1), 0), min(x + k, mid.shape[1])
        if hi <= lo:
            continue
        seg = mid[r, lo:hi].astype(np.float64) - 0.5 * (a[r, lo:hi].astype(np.float64) + a[r, lo + 2 * k : hi + 2 * k])
        acc += min(max(float(np.clip(seg, 0.0, None).sum()) / full, 0.0), 1.0) if full > 0 else 0.0
    tip_row = r_start - 0.5 + acc
    tip_x = slope * tip_row + icpt
    return PinObservation(
        tip=(float(tip_x + k + ox), float(tip_row + oy)),
        x_centroid=float(cx.mean() + k + ox),
        lean_deg=float(math.degrees(math.atan(slope))),
        contrast=contrast,
        width_px=float(np.median(width)),
        length_px=float(tip_row - run[0] + 0.5),
    )


# ---------------------------------------------------------------------------------------- lighting


@dataclass(frozen=True)
class Lighting:
    """How usable a frame's lighting is.

    Attributes:
        contrast: Feature contrast, grey levels (pin above background; for a back-lit frame,
            holes above the face).
        ok: Contrast high enough, not dark, not saturated.
        suggested_gain: Multiplicative exposure/light change: 1.0 when fine, below 1 when
            bright features clip, otherwise what brings the contrast to the target without
            saturating the brightest features (at most 8).
        saturated_fraction: Fraction of pixels at 255.
        dark: The frame is black (nothing above the sensor floor).
        level: Mean grey level.
    """

    contrast: float
    ok: bool
    suggested_gain: float
    saturated_fraction: float
    dark: bool
    level: float


def lighting_quality(
    image: Image,
    *,
    roi: Window | None = None,
    backlit: bool = False,
    target_contrast: float = 80.0,
    min_contrast: float = 25.0,
) -> Lighting:
    """Judge a frame's lighting and suggest an exposure or light change.

    Args:
        image: Grey frame.
        roi: Region to judge (default: the whole frame).
        backlit: Judge holes against the face (a back-lit frame) instead of pin against
            background.
        target_contrast: Contrast the suggested gain aims for, grey levels.
        min_contrast: Below this the frame is not ``ok``.

    Returns:
        The judgement.
    """
    img = _check_image(image)
    sub, _, _ = _roi(img, roi)
    sample = sub[::2, ::2]
    p50, p99, p999 = (float(v) for v in np.percentile(sample, (50, 99, 99.9)))
    sat = float((sub >= 255).mean())
    level = float(sample.mean())
    dark = p999 < 16.0
    if dark:
        contrast = 0.0
        bright = max(p999, 1.0)
    elif backlit:
        thr, _ = cv2.threshold(sub, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        face = sub[sub < thr]
        light = sub[sub >= thr]
        contrast = float(np.median(light)) - float(np.median(face)) if face.size and light.size else 0.0
        bright = float(np.percentile(light, 99)) if light.size else p99
    else:
        pin = find_pin(sub)
        if pin is not None:
            contrast = pin.contrast
            bright = max(p999, p50 + contrast)
        else:
            contrast = p999 - p50
            bright = p999
    ok = (not dark) and contrast >= min_contrast and sat < 0.02
    headroom = 250.0 / max(bright, 1.0)
    if sat >= 0.001 or bright >= 254.0:
        gain = 0.7  # bright features clip: less light
    elif ok:
        gain = 1.0
    elif contrast <= 0:
        gain = min(8.0, max(headroom, 1.0))
    else:
        gain = min(target_contrast / contrast, max(headroom, 1.0), 8.0)
    gain = float(max(gain, 0.125))
    return Lighting(contrast=contrast, ok=ok, suggested_gain=gain, saturated_fraction=sat, dark=dark, level=level)
