"""Numbering the bright blobs of a back-lit face: layout hypotheses, their scores, the fit."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import numpy.typing as npt

from pinsert.perception.geometry import GeometryError, apply_homography, fit_homography
from pinsert.perception.vision._common import FloatArray, _median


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

