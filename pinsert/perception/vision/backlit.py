"""The back-lit frame: the connector's face, its holes and registration mark, their numbering.

:func:`analyse_backlit` runs four stages: the face (the dark region in the bright back-lit
surroundings), the bright blobs inside it, the candidates for holes and for the mark, and
the numbering (:mod:`._numbering`: layout hypotheses, then a homography fitted and refined).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.perception.connector import ConnectorLayout
from pinsert.perception.geometry import apply_homography, lit_opening_offset
from pinsert.perception.vision._common import (
    FloatArray,
    Image,
    Point,
    VisionError,
    Window,
    _check_image,
    _median,
    _noise_sigma,
    _percentile_u8,
    _roi,
)
from pinsert.perception.vision._numbering import _layout_triplets, _refine, _score_hypotheses

BoolArray = npt.NDArray[np.bool_]
MIN_HOLES = 5
"""Fewest matched holes of a proven numbering: a homography has 8 degrees of freedom, so 4
holes fit it exactly whatever their numbering; a fifth is the first check."""
MAX_RESIDUAL_PX = 1.0
"""Largest RMS residual of a proven fit, px (the hole centroids are good to about 0.1 px; under
a weak back light and blur, p99 about 0.7 px in the simulated cell)."""
_Match = tuple[FloatArray, dict[int, int], float, Point | None]
"""A numbering: homography, layout index -> blob index, rotation (deg), mark centroid."""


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
        layout: The layout analysed (``None`` when not ``ok``). The hole images are those of
            the lit openings, below the face: :func:`opening_offset_px` says how far.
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
    layout: ConnectorLayout | None = None


def opening_offset_px(layout: ConnectorLayout, down_px_per_mm: float, forward_px_per_mm: float) -> float:
    """How far below its face-plane centre a back-lit hole's light is seen, px (image rows).

    The light comes through the hole's opening, below the face (``layout.opening_depth``), and
    the hole's top hides part of it (:func:`pinsert.perception.geometry.lit_opening_offset`).
    No calibration: the two image gains are those the cell measures itself at the LED teach
    (image rows per mm of a downward move and of a move toward the camera); their ratio is the
    run of a line of sight per unit of its drop.
    """
    if not (down_px_per_mm > 0 and forward_px_per_mm > 0):
        return 0.0
    mm = lit_opening_offset(layout.hole_diameter, layout.chamfer, layout.opening_depth, layout.opening_diameter,
                            down_px_per_mm / forward_px_per_mm)
    return mm * forward_px_per_mm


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


_FAINT = 0.15
"""A blob whose peak is below this fraction of the blobs' median peak is not a hole."""


@dataclass(frozen=True)
class _Face:
    """The face's dark region: its bounding box (frame coordinates), mask and width."""

    window: Window
    inside: BoolArray
    width: int


def _find_face(img: Image, off_x: int, off_y: int, aspect: float = 1.0) -> _Face | str:
    """The face: the largest dark region of the frame (Otsu threshold), or why there is none.

    When that region covers most of the frame's edge it is not the face alone but the face
    merged with a dim back panel around it (the front-lit connector side is then the
    brightest thing in view): the face is looked for inside it (:func:`_face_in_dim_panel`);
    if none stands out (a panel as dark as the face), the holes are searched for in the whole
    region. ``aspect``: the largest height-to-width ratio of the face's image (the layout's
    longer side over its shorter: a face seen from above is not foreshortened across the view).
    """
    thr, _ = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    dark = (img < thr).astype(np.uint8)
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return "no connector: no dark face in the back-lit frame"
    face = max(contours, key=cv2.contourArea)
    if cv2.contourArea(face) < 400:
        return "no connector: the dark region is too small for a face"
    filled = np.zeros_like(dark)
    cv2.drawContours(filled, [face], -1, 1, thickness=-1)
    if _edge_fraction(filled) > 0.5:
        inner = _face_in_dim_panel(img, filled > 0, aspect)
        if inner is not None:
            face, filled = inner
        # else the face is as dark as the panel: the holes are searched for in both
    fx, fy, fw, fh = cv2.boundingRect(face)
    window = Window(float(fx + off_x), float(fy + off_y), float(fx + fw - 1 + off_x), float(fy + fh - 1 + off_y))
    return _Face(window, filled > 0, fw)


def _edge_fraction(mask: npt.NDArray[np.uint8]) -> float:
    """The fraction of the frame's edge pixels that ``mask`` covers."""
    edge = np.concatenate([mask[0], mask[-1], mask[1:-1, 0], mask[1:-1, -1]])
    return float(np.count_nonzero(edge)) / edge.size


def _face_in_dim_panel(
    img: Image, region: BoolArray, aspect: float
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.uint8]] | None:
    """The face inside a dark region that also holds the back panel around it.

    The region's levels (smoothed against the sensor noise) are split again by Otsu; the face
    is the largest convex region of either part that does not touch the frame's edge and is
    not taller than the layout allows (the connector side's shaded edges are). Its convex
    hull is the face's mask: a registration slot or a hole at the rim, lit by the back light
    or by the front light on the connector's side, leaves a notch in the region but not in the
    face.
    """
    smooth = cv2.GaussianBlur(img, (0, 0), 1.5)
    vals = smooth[region].reshape(1, -1)
    if vals.size < 400:
        return None
    t2, _ = cv2.threshold(vals, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    best: tuple[float, npt.NDArray[np.int32]] | None = None
    for size in (3, 11, 21):  # an opening cuts the side's shaded edges away from the face
        opening = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        for part in (region & (smooth >= t2), region & (smooth < t2)):
            mask = cv2.morphologyEx(part.astype(np.uint8), cv2.MORPH_OPEN, opening)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            for c in contours:
                area = cv2.contourArea(c)
                if area < 400 or (best is not None and area <= best[0]):
                    continue
                hull = cv2.convexHull(c)
                x, y, w, h = cv2.boundingRect(hull)
                off_edge = x > 0 and y > 0 and x + w < img.shape[1] and y + h < img.shape[0]
                if off_edge and h <= aspect * w and area >= 0.9 * cv2.contourArea(hull):
                    best = (area, np.asarray(hull, np.int32))
        if best is not None:
            break
    if best is None:
        return None
    filled = np.zeros(img.shape, np.uint8)
    cv2.drawContours(filled, [best[1]], -1, 1, thickness=-1)
    # grown back by what the opening took from the rim (where the registration slot is)
    grown = np.asarray(cv2.dilate(filled, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))), np.uint8)
    return best[1], grown


def _bright_blobs(img: Image, face: _Face) -> list[_Blob]:
    """Bright blobs inside the face: holes, the mark, fragments of partly covered holes.

    A horizontal top-hat (wider than the mark) takes away the face's own level and gradient.
    """
    inside = face.inside
    k = max(15, face.width // 8) | 1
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
    if len(blobs) >= 3:
        # Far fainter than the typical blob: not a hole but the face's lit rim or a reflection
        # (a large dark region with small lit openings puts the threshold near the noise).
        floor = _FAINT * _median([b.peak for b in blobs])
        blobs = [b for b in blobs if b.peak >= floor]
    return blobs


@dataclass
class _Candidates:
    """The blobs sorted into hole candidates (``hp``, indices ``hole_idx``) and a mark candidate."""

    blobs: list[_Blob]
    all_pts: FloatArray
    rel: FloatArray
    mark_idx: list[int]
    hole_idx: npt.NDArray[np.intp]
    hp: FloatArray
    nn: FloatArray
    tol: float
    clean: list[int] = field(default_factory=list)
    anchors: list[int] = field(default_factory=list)


def _candidates(blobs: list[_Blob], layout: ConnectorLayout) -> _Candidates | str:
    """Hole and mark candidates among the blobs, the matching tolerance and the anchors."""
    pts = np.array([[b.x, b.y] for b in blobs])
    masses = np.array([b.mass for b in blobs])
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
        return f"too few bright holes in the face ({hole_idx.size})"
    hp = pts[hole_idx]
    nn = np.linalg.norm(hp[:, None] - hp[None], axis=-1)
    np.fill_diagonal(nn, np.inf)
    tol = 0.35 * _median(nn.min(axis=1))
    # Anchors: clean blobs (no wire at their edge, normal size), most central first.
    rel_h = rel[hole_idx]
    clean = [j for j in range(len(hp)) if not blobs[int(hole_idx[j])].dark_edge and 0.6 < rel_h[j] < 1.6]
    centre_h = np.median(hp, axis=0)
    anchors = sorted(clean, key=lambda j: float(np.hypot(*(hp[j] - centre_h))))
    return _Candidates(blobs, pts, rel, mark_idx, hole_idx, hp, nn, tol, clean, anchors)


class _Numbering:
    """Matches the layout to the hole candidates: by hypotheses, or from a prior homography."""

    def __init__(self, cand: _Candidates, layout: ConnectorLayout, shape: tuple[int, int], off: tuple[int, int]):
        self.c = cand
        self.off = off
        lay_uv = np.array([[h.u, h.v] for h in layout.holes])
        self.lay_uv = lay_uv
        self.lay_h = np.c_[lay_uv, np.ones(len(lay_uv))]
        self.n_holes = len(layout.numbers)
        self.mark_uv = np.array(layout.mark, dtype=float)
        self.src = _layout_triplets(tuple((float(u), float(v)) for u, v in lay_uv))
        hp = cand.hp
        marker = np.full(shape, 255, np.uint8)
        hh, ww = shape
        rows = np.clip(np.round(hp[:, 1]).astype(int), 0, hh - 1)
        marker[rows, np.clip(np.round(hp[:, 0]).astype(int), 0, ww - 1)] = 0
        self.dist = np.asarray(cv2.distanceTransform(marker, cv2.DIST_L2, cv2.DIST_MASK_PRECISE), dtype=np.float32)
        masses = np.array([b.mass for b in cand.blobs])
        self.masses_h = masses[cand.hole_idx]
        self.dark_edges = [cand.blobs[i].dark_edge for i in cand.hole_idx]

    def attempt(self, mark_pt: FloatArray | None) -> _Match | str:
        """The best hypothesis over up to four anchors, refined."""
        c = self.c
        best_score = -np.inf
        current: FloatArray | None = None
        rotation = math.nan
        for j0 in c.anchors[:4]:
            hyp = _score_hypotheses(c.hp, c.nn, j0, self.src, self.lay_h, self.dist, c.tol, self.mark_uv, mark_pt)
            if hyp is None:
                continue
            sc, pr, rt = hyp
            if sc > best_score:
                best_score, current, rotation = sc, pr, rt
            if sc >= 4.0 * 0.8 * len(c.clean) - 3.0:
                break
        if current is None:
            return "cannot match the bright blobs to the layout"
        return self.refined(current, rotation)

    def refined(self, start: FloatArray, rotation: float) -> _Match | str:
        """Fit and re-match from predicted hole images ``start``; look for the mark where the fit puts it."""
        c = self.c
        hmat, matched = _refine(start, c.hp, self.masses_h, self.dark_edges, self.lay_uv, self.lay_h, c.tol)
        if hmat is None or len(matched) < 4:
            return f"too few holes matched to the layout ({len(matched)} of {self.n_holes})"
        # The mark: an unmatched blob, bigger than a hole, where the homography puts the mark.
        pm_img = apply_homography(hmat, self.mark_uv)[0]
        holes_img = apply_homography(hmat, self.lay_uv)
        used = {int(c.hole_idx[j]) for j in matched.values()}
        mark: Point | None = None
        best_d = max(4.0, 0.5 * c.tol)
        for i in range(len(c.blobs)):
            if i in used or c.rel[i] < 1.3:
                continue
            dmk = float(np.hypot(*(c.all_pts[i] - pm_img)))
            # nearer the image of a hole than of the mark: a hole (of a wrong numbering), not the mark
            if dmk < best_d and dmk < float(np.hypot(*(holes_img - c.all_pts[i]).T).min()):
                best_d = dmk
                mark = (float(c.all_pts[i, 0] + self.off[0]), float(c.all_pts[i, 1] + self.off[1]))
        return hmat, matched, rotation, mark

    def best(self, prior: npt.ArrayLike | None) -> _Match | str:
        """From the prior if it holds, else by hypotheses (with the mark candidate, then without)."""
        c = self.c
        off_x, off_y = self.off
        mark_pt = c.all_pts[c.mark_idx[0]] if c.mark_idx else None
        result: _Match | str = "no prior"
        if prior is not None:
            start = np.asarray(prior, dtype=float)
            if off_x or off_y:
                start = np.array([[1.0, 0.0, -off_x], [0.0, 1.0, -off_y], [0.0, 0.0, 1.0]]) @ start
            result = self.refined(apply_homography(start, self.lay_uv), math.nan)
        if isinstance(result, str) or result[3] is None:
            result = _better(result, self.attempt(mark_pt))
        if mark_pt is not None and (isinstance(result, str) or result[3] is None):
            # The mark candidate was not confirmed by the fit: hypotheses near the nominal
            # rotation instead (the mark must still be seen where that fit puts it).
            result = _better(result, self.attempt(None))
        return result


def _better(a: _Match | str, b: _Match | str) -> _Match | str:
    """The numbering with more evidence: the mark seen where its fit puts it, then more holes."""
    if isinstance(b, str):
        return b if isinstance(a, str) else a
    if isinstance(a, str):
        return b
    return b if (b[3] is not None, len(b[1])) >= (a[3] is not None, len(a[1])) else a


def analyse_backlit(
    image: Image,
    layout: ConnectorLayout,
    *,
    expected: Window | None = None,
    prior: npt.ArrayLike | None = None,
    min_holes: int = MIN_HOLES,
    max_residual_px: float = MAX_RESIDUAL_PX,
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
        min_holes: Fewest holes matched for a numbering to count as proven; more than 4 (4
            points fit a homography exactly, whatever their numbering).
        max_residual_px: Largest RMS distance of the matched holes from the fit, px.

    Returns:
        The analysis. ``ok`` only when the numbering is proven: the registration mark seen
        where the fit puts it (a rotated numbering of a symmetric layout fits the holes as
        well as the right one; only the mark tells them apart), at least ``min_holes`` holes
        matched and their residual within ``max_residual_px``. Otherwise ``ok`` is False,
        ``reason`` says why, and there is no homography (``mark``, ``residual_px`` and
        ``window`` are kept for the log).
    """
    if min_holes < 5:
        raise VisionError(f"min_holes must be more than 4 (4 holes fit any numbering exactly), got {min_holes}")
    img = _check_image(image)
    off_x = off_y = 0
    if expected is not None:
        img, off_x, off_y = _roi(img, expected.grown(10))
    lo, hi = _percentile_u8(img[::2, ::2], (1.0, 99.5))
    if hi < 20 or hi - lo < 12:
        return HoleAnalysis(False, f"dark or flat frame (grey levels {lo:.0f}..{hi:.0f})")
    face = _find_face(img, off_x, off_y, max(layout.size) / min(layout.size))
    if isinstance(face, str):
        return HoleAnalysis(False, face)
    blobs = _bright_blobs(img, face)
    if len(blobs) < 3:
        return HoleAnalysis(False, f"too few bright holes in the face ({len(blobs)})", window=face.window)
    cand = _candidates(blobs, layout)
    if isinstance(cand, str):
        return HoleAnalysis(False, cand, window=face.window)
    numbering = _Numbering(cand, layout, img.shape, (off_x, off_y))
    result = numbering.best(prior)
    if isinstance(result, str):
        return HoleAnalysis(False, result, window=face.window)
    analysis = _analysis(result, cand.hp, numbering.lay_uv, layout, (off_x, off_y))
    why = _unproven(analysis, min_holes, max_residual_px) or _unexplained(cand, result, numbering.lay_uv, layout)
    if why:
        return HoleAnalysis(False, f"numbering not proven: {why}", window=analysis.window, mark=analysis.mark,
                            residual_px=analysis.residual_px, rotation_deg=analysis.rotation_deg)
    return analysis


def _unexplained(cand: _Candidates, result: _Match, lay_uv: FloatArray, layout: ConnectorLayout) -> str:
    """Why the fit does not explain the blobs: clean, hole-sized blobs on the face far from every hole it predicts.

    A wrong numbering of a few blobs can fit them well; the holes it leaves over show it. (A
    hole behind a wire is dark, or a fragment next to its predicted image: both explained.
    Blobs the fit puts off the face, or within a hole's width of its rim, are not holes:
    the rim's lit edge, the panel seen past a wire.)
    """
    hmat, matched = result[0], result[1]
    pred = apply_homography(hmat, lay_uv)
    used = set(matched.values())
    far = [j for j in cand.clean if j not in used
           and float(np.hypot(*(pred - cand.hp[j]).T).min()) > cand.tol]
    if far:
        uv = apply_homography(np.linalg.inv(hmat), cand.hp[far])
        margin = layout.hole_diameter
        if layout.shape == "circle":
            on_face = np.hypot(uv[:, 0], uv[:, 1]) < layout.size[0] / 2.0 - margin
        else:
            half_u, half_v = layout.size[0] / 2.0 - margin, layout.size[1] / 2.0 - margin
            on_face = (np.abs(uv[:, 0]) < half_u) & (np.abs(uv[:, 1]) < half_v)
        far = [j for j, inside in zip(far, on_face, strict=True) if inside]
    if len(far) > max(1, len(matched) // 4):
        return f"{len(far)} hole-like blobs lie away from every hole the fit of {len(matched)} predicts"
    return ""


def _unproven(a: HoleAnalysis, min_holes: int, max_residual_px: float) -> str:
    """Why a numbering is not proven (empty when it is)."""
    if len(a.found) < min_holes:
        return f"{len(a.found)} holes matched, fewer than {min_holes} (4 holes fit any numbering exactly)"
    if not a.residual_px <= max_residual_px:
        return f"the fit's residual {a.residual_px:.2f} px exceeds {max_residual_px:.2f} px"
    if a.mark is None:
        return "the registration mark is not seen where the fit puts it"
    return ""


def _analysis(
    result: _Match, pts: FloatArray, lay_uv: FloatArray, layout: ConnectorLayout, off: tuple[int, int]
) -> HoleAnalysis:
    """The analysis of a numbering, in frame coordinates."""
    hmat, matched, rotation, mark = result
    off_x, off_y = off
    numbers = layout.numbers
    if off_x or off_y:
        hmat = np.array([[1.0, 0.0, off_x], [0.0, 1.0, off_y], [0.0, 0.0, 1.0]]) @ hmat
    predicted_all = apply_homography(hmat, lay_uv)
    found = {numbers[k]: (float(pts[j, 0] + off_x), float(pts[j, 1] + off_y)) for k, j in sorted(matched.items())}
    res = np.array([np.hypot(*(np.array(found[numbers[k]]) - predicted_all[k])) for k in matched])
    missing = tuple(numbers[k] for k in range(len(numbers)) if k not in matched)
    window = _face_window(hmat, layout)
    return HoleAnalysis(
        ok=True,
        window=window,
        found=found,
        missing=missing,
        mark=mark,
        homography=hmat,
        predicted={numbers[k]: (float(p[0]), float(p[1])) for k, p in enumerate(predicted_all)},
        residual_px=float(np.sqrt((res**2).mean())),
        rotation_deg=rotation,
        layout=layout,
    )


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

