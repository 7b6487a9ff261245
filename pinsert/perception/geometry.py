"""Geometry of the procedure as pure functions: grasp from the beams, face homography, strip rule.

Nothing here knows a camera parameter. The grasp follows the convention of ``DEVELOPERS.md``
("Pin pose in the grasp, and the beams"); the image geometry uses only pixels and the
connector's layout (datasheet millimetres), through the homography of the face plane.

The strip rule (BRIEF, procedure steps 7-9): strip 1 sits ``offset`` px above the reference
point's image; once the tip enters it, the tip is at a height ``h`` above the face. The report
then places strip 2 the same ``offset`` px above the target hole's image, assuming that a
horizontal move keeps the tip-to-surface image offset constant. Under perspective it does not:
the image of a vertical segment of height ``h`` standing on the face at a point of depth ``w``
(distance along the principal ray) is ``~ h / w`` long. For a plane, the homography's third
row gives the depth of every face point up to one common factor, so the ratio of depths of
two face points, and hence the ratio of their offsets, comes from the fitted homography
alone: :func:`strip_offset`. See ``docs/vision.md`` for the error study.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import PinsertError

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "GeometryError",
    "Grasp",
    "StripTarget",
    "apply_homography",
    "beams_from_grasp",
    "depth_ratio",
    "estimate_focal_px",
    "fit_homography",
    "grasp_from_beams",
    "lit_opening_offset",
    "local_scale",
    "strip_offset",
    "strip_target",
    "vertical_angle",
    "vertical_ratio",
]


class GeometryError(PinsertError, ValueError):
    """Numbers that describe no valid geometry (missing beam angle, degenerate points...)."""


@dataclass(frozen=True)
class Grasp:
    """How the pin lies in the fingers.

    Attributes:
        theta_deg: Grasp angle ``theta`` in degrees (DEVELOPERS.md convention).
        offset_mm: Signed offset ``c`` of the pin's line from the platform centre, mm.
    """

    theta_deg: float
    offset_mm: float


def _finite(value: object, name: str) -> float:
    if value is None:
        raise GeometryError(f"{name} is missing (the beam was never interrupted?)")
    try:
        f = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GeometryError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(f):
        raise GeometryError(f"{name} must be a finite number, got {f}")
    return f


def grasp_from_beams(
    phi1_deg: float | None, phi2_deg: float | None, radius_mm: float, *, max_theta_deg: float = 90.0
) -> Grasp:
    """Recover the pin's grasp angle and offset from the two beam-interruption angles.

    The platform turns counter-clockwise from 0 to at most 180 degrees; beam 1 (rim point
    ``(0, R)``) is interrupted at ``phi1``, beam 2 (``(0, -R)``) at ``phi2``. Then
    ``theta = 90 - (phi1 + phi2) / 2`` and ``c = -R sin((phi2 - phi1) / 2)``.

    Args:
        phi1_deg: Platform angle at which beam 1 was interrupted, degrees in [0, 180].
        phi2_deg: Platform angle at which beam 2 was interrupted, degrees in [0, 180].
        radius_mm: Platform radius ``R`` (the beams' distance from its centre), mm > 0.
        max_theta_deg: Largest plausible ``|theta|``; a larger result is refused as
            inconsistent (for example, the two angles swapped or from different pins).

    Returns:
        The grasp.

    Raises:
        GeometryError: an angle is missing, not finite or outside [0, 180]; ``R <= 0``;
            ``|phi2 - phi1| >= 180`` (that would need ``|c| >= R``: the pin cannot cross both
            beams); or ``|theta| > max_theta_deg``.
    """
    p1 = _finite(phi1_deg, "beam 1 angle phi1")
    p2 = _finite(phi2_deg, "beam 2 angle phi2")
    r = _finite(radius_mm, "platform radius")
    if r <= 0:
        raise GeometryError(f"platform radius must be > 0 mm, got {r}")
    for name, p in (("phi1", p1), ("phi2", p2)):
        if not 0.0 <= p <= 180.0:
            raise GeometryError(f"{name} = {p} deg is outside the platform's sweep [0, 180] deg")
    half = (p2 - p1) / 2.0
    if abs(half) >= 90.0:
        raise GeometryError(
            f"beam angles phi1 = {p1}, phi2 = {p2} deg are 180 deg or more apart: that needs an offset |c| >= R"
        )
    theta = 90.0 - (p1 + p2) / 2.0
    if abs(theta) > max_theta_deg:
        raise GeometryError(
            f"beam angles phi1 = {p1}, phi2 = {p2} deg give a grasp angle of {theta:.2f} deg, "
            f"outside +-{max_theta_deg} deg: inconsistent beam order or readings"
        )
    c = -r * math.sin(math.radians(half))
    return Grasp(theta_deg=theta, offset_mm=c)


def beams_from_grasp(theta_deg: float, offset_mm: float, radius_mm: float) -> tuple[float, float]:
    """Forward model of :func:`grasp_from_beams`: the platform angles that interrupt the beams.

    ``phi1 = 180 - theta - acos(c / R)`` and ``phi2 = acos(c / R) - theta``.

    Raises:
        GeometryError: ``|c| >= R``, or an angle falls outside the [0, 180] sweep (the pose
            is not measurable: ``|c| > R cos(theta)``).
    """
    r = _finite(radius_mm, "platform radius")
    if r <= 0:
        raise GeometryError(f"platform radius must be > 0 mm, got {r}")
    if abs(offset_mm) >= r:
        raise GeometryError(f"offset |c| = {abs(offset_mm)} mm must be below the platform radius {r} mm")
    a = math.degrees(math.acos(offset_mm / r))
    # Rounding at the ends of the sweep (a reading of exactly 0 or 180 deg) is not an error.
    phi1 = min(max(180.0 - theta_deg - a, 0.0), 180.0) if -1e-9 <= 180.0 - theta_deg - a <= 180.0 + 1e-9 else (
        180.0 - theta_deg - a
    )
    phi2 = min(max(a - theta_deg, 0.0), 180.0) if -1e-9 <= a - theta_deg <= 180.0 + 1e-9 else a - theta_deg
    for name, p in (("phi1", phi1), ("phi2", phi2)):
        if not 0.0 <= p <= 180.0:
            raise GeometryError(
                f"grasp theta = {theta_deg} deg, c = {offset_mm} mm puts {name} = {p:.3f} deg outside [0, 180]"
            )
    return (phi1, phi2)


def vertical_angle(grasp: Grasp) -> float:
    """Platform angle (degrees) that turns the pin vertical, tip down: ``90 - theta``."""
    return 90.0 - grasp.theta_deg


# ---------------------------------------------------------------------------------------- homography


def _as_points(pts: npt.ArrayLike, name: str) -> FloatArray:
    a = np.asarray(pts, dtype=float)
    if a.ndim == 1 and a.size == 2:
        a = a.reshape(1, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise GeometryError(f"{name} must be N x 2 points, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GeometryError(f"{name} contains non-finite coordinates")
    return a


def _normaliser(p: FloatArray) -> FloatArray:
    c = p.mean(axis=0)
    d = float(np.sqrt(((p - c) ** 2).sum(axis=1)).mean())
    s = math.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def fit_homography(src_pts: npt.ArrayLike, dst_pts: npt.ArrayLike) -> FloatArray:
    """Least-squares homography mapping ``src_pts`` to ``dst_pts`` (normalised DLT).

    Args:
        src_pts: N x 2 points (for the face: layout ``(u, v)`` mm), N >= 4.
        dst_pts: N x 2 corresponding points (image ``(x, y)`` px).

    Returns:
        3 x 3 matrix ``H`` with ``dst ~ H @ (u, v, 1)``, scaled so that ``H[2, 2] = 1`` when
        possible.

    Raises:
        GeometryError: fewer than 4 pairs, mismatched lengths, or degenerate (collinear)
            points.
    """
    s = _as_points(src_pts, "src_pts")
    d = _as_points(dst_pts, "dst_pts")
    if len(s) != len(d):
        raise GeometryError(f"src_pts and dst_pts differ in length: {len(s)} vs {len(d)}")
    if len(s) < 4:
        raise GeometryError(f"a homography needs at least 4 point pairs, got {len(s)}")
    ts, td = _normaliser(s), _normaliser(d)
    ones = np.ones((len(s), 1))
    sh = np.hstack([s, ones]) @ ts.T
    dh = np.hstack([d, ones]) @ td.T
    n = len(s)
    a = np.zeros((2 * n, 9))
    x, y = sh[:, 0], sh[:, 1]
    u, v = dh[:, 0], dh[:, 1]
    xy1 = np.column_stack([x, y, np.ones(n)])
    a[0::2, 0:3] = xy1
    a[0::2, 6:9] = -u[:, None] * xy1
    a[1::2, 3:6] = xy1
    a[1::2, 6:9] = -v[:, None] * xy1
    _, sv, vt = np.linalg.svd(a)
    if sv[-2] < 1e-9 * sv[0]:
        raise GeometryError("the points are degenerate (collinear or repeated): no unique homography")
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(td) @ hn @ ts
    if abs(h[2, 2]) > 1e-12:
        h = h / h[2, 2]
    return h


def apply_homography(h: npt.ArrayLike, pts: npt.ArrayLike) -> FloatArray:
    """Map N x 2 points through ``h``; returns N x 2 (a single point gives 1 x 2)."""
    hm = np.asarray(h, dtype=float)
    p = _as_points(pts, "pts")
    q = p @ hm[:, :2].T + hm[:, 2]
    return q[:, :2] / q[:, 2:3]


def _w(h: FloatArray, uv: Sequence[float] | FloatArray) -> float:
    return float(h[2, 0] * uv[0] + h[2, 1] * uv[1] + h[2, 2])


def local_scale(h: npt.ArrayLike, uv: Sequence[float] | FloatArray) -> float:
    """Image pixels per layout millimetre at ``uv``: ``sqrt |det J|`` of the homography.

    For ``H = [h_ij]`` and ``w = h_31 u + h_32 v + h_33``, ``det J = det H / w^3``.
    """
    hm = np.asarray(h, dtype=float)
    w = _w(hm, uv)
    if abs(w) < 1e-300:
        raise GeometryError(f"point {tuple(uv)} maps to infinity under the homography")
    return math.sqrt(abs(float(np.linalg.det(hm)) / w**3))


def depth_ratio(h: npt.ArrayLike, uv_a: Sequence[float] | FloatArray, uv_b: Sequence[float] | FloatArray) -> float:
    """Ratio of the camera depths of two face points, ``depth(a) / depth(b)``, from ``H`` alone.

    For a plane seen by a pinhole camera, ``H ~ K [r1 r2 t]`` and the third homogeneous
    coordinate of ``H (u, v, 1)`` is the point's depth along the principal ray (times one
    common factor), whatever the camera's intrinsics. Equivalently
    ``(local_scale(b) / local_scale(a)) ** (2/3)``.
    """
    hm = np.asarray(h, dtype=float)
    wb = _w(hm, uv_b)
    if abs(wb) < 1e-300:
        raise GeometryError(f"point {tuple(uv_b)} maps to infinity under the homography")
    return _w(hm, uv_a) / wb


def strip_offset(
    h: npt.ArrayLike,
    reference_uv: Sequence[float] | FloatArray,
    hole_uv: Sequence[float] | FloatArray,
    offset_at_reference_px: float = 30.0,
) -> float:
    """Where to place strip 2 above a hole: the perspective-corrected tip-to-surface offset.

    A tip at height ``h`` above the face appears ``~ k h / depth`` above its foot's image.
    Strip 1 was placed ``offset_at_reference_px`` above the reference point, so the tip's
    height gives that offset at the reference's depth; at the hole it is scaled by
    ``depth(reference) / depth(hole)``, which the face homography gives without calibration
    (:func:`depth_ratio`).

    Args:
        h: Face homography, layout mm -> image px.
        reference_uv: Layout position of the reference touch (``layout.reference_touch``).
        hole_uv: Layout position of the target hole.
        offset_at_reference_px: Strip 1's offset above the reference image, px.

    Returns:
        Strip 2's offset above the hole's image, px (the report's rule would return
        ``offset_at_reference_px`` unchanged).
    """
    return float(offset_at_reference_px) * depth_ratio(h, reference_uv, hole_uv)


# ---------------------------------------------------------------------------------------- strip rule, full


@dataclass(frozen=True)
class StripTarget:
    """Where the tip's image should be, relative to a hole's image, once it is above the hole.

    Attributes:
        offset_px: How far above the hole's image the tip appears (strip 2's offset), px.
        x_shift_px: How far right of the hole's image x the pin's image x is, px (perspective
            moves a raised point's image away from the principal point's column).
        focal_px: The focal length the face homography implies, px (``nan`` when it could
            not be estimated and only the depth ratio was used).
        vanishing_row: Image row of the vertical's vanishing point (``nan`` if unused), px.
    """

    offset_px: float
    x_shift_px: float
    focal_px: float
    vanishing_row: float


def estimate_focal_px(h: npt.ArrayLike, principal_point: Sequence[float]) -> float:
    """The focal length in pixels implied by a plane's homography (Zhang's two constraints).

    With ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`` (square pixels, principal point at
    ``principal_point`` - the image centre, not a calibrated number), ``K^-1 H`` has
    orthogonal first two columns of equal length; both conditions are solved together in
    least squares for ``1 / f^2``. The cell measures ``f`` itself from the layout; the
    estimate is poor for a nearly fronto-parallel face.

    Returns:
        ``f`` in pixels, or ``nan`` when the homography carries no usable perspective.
    """
    hm = np.asarray(h, dtype=float)
    t = np.array([[1.0, 0.0, -principal_point[0]], [0.0, 1.0, -principal_point[1]], [0.0, 0.0, 1.0]])
    a = t @ hm
    a1 = a[0, 0] * a[0, 1] + a[1, 0] * a[1, 1]
    b1 = a[2, 0] * a[2, 1]
    a2 = a[0, 0] ** 2 + a[1, 0] ** 2 - a[0, 1] ** 2 - a[1, 1] ** 2
    b2 = a[2, 0] ** 2 - a[2, 1] ** 2
    den = a1 * a1 + a2 * a2
    if den <= 0:
        return math.nan
    x = -(a1 * b1 + a2 * b2) / den
    if not x > 0:
        return math.nan
    return 1.0 / math.sqrt(x)


def strip_target(
    h: npt.ArrayLike,
    reference_uv: Sequence[float] | FloatArray,
    hole_uv: Sequence[float] | FloatArray,
    offset_at_reference_px: float = 30.0,
    *,
    principal_point: Sequence[float] | None = None,
) -> StripTarget:
    """Perspective-correct strip 2: offset above the hole's image and the x shift of the pin.

    Without ``principal_point`` this is the first-order correction of :func:`strip_offset`
    (depth ratio from ``H``; no x shift). With it (pass the image centre), the focal length is
    estimated from ``H`` (:func:`estimate_focal_px`), ``H`` is decomposed into the face's pose
    into the face's orientation, which gives the image row of the vertical's vanishing point
    ``v`` (on the principal column: the camera has no roll). A point raised above a face
    point moves in the image along the line from ``v`` through the point's image, by an
    amount proportional to ``1 / depth``: the offset at the hole is the reference's, scaled
    by the depth ratio and by the ratio of distances to ``v``; its x component is the x shift.
    Exact to first order in ``tip height / depth`` (about 0.25 % of the offset in the default
    cell) for a pinhole camera and a horizontal face. If ``f`` cannot be estimated, the first-order answer is
    returned (``focal_px`` = ``nan``).

    Args:
        h: Face homography, layout mm -> image px.
        reference_uv: Layout position of the reference touch.
        hole_uv: Layout position of the target hole.
        offset_at_reference_px: Strip 1's offset above the reference point's image, px.
        principal_point: ``(cx, cy)``, the image centre ``((W - 1) / 2, (H - 1) / 2)``.

    Returns:
        The strip target.
    """
    hm = np.asarray(h, dtype=float)
    first = float(offset_at_reference_px) * depth_ratio(hm, reference_uv, hole_uv)
    if principal_point is None:
        return StripTarget(first, 0.0, math.nan, math.nan)
    f = estimate_focal_px(hm, principal_point)
    if not math.isfinite(f):
        log.warning("strip_target: no focal length from the homography; using the depth-ratio correction only")
        return StripTarget(first, 0.0, math.nan, math.nan)
    cx, cy = float(principal_point[0]), float(principal_point[1])
    kinv = np.array([[1.0 / f, 0.0, -cx / f], [0.0, 1.0 / f, -cy / f], [0.0, 0.0, 1.0]])
    m = kinv @ hm
    up = -np.cross(m[:, 0], m[:, 1])  # layout u x v points down (u right, v away from the camera)
    if abs(up[2]) < 1e-15:
        return StripTarget(first, 0.0, f, math.nan)
    # The vertical's vanishing point; the camera has no roll (image x is parallel to xw), so it
    # lies on the principal column and only its row is taken from the estimated pose.
    v_row = cy + f * up[1] / up[2]
    ref_img = apply_homography(hm, [reference_uv[0], reference_uv[1]])[0]
    hole_img = apply_homography(hm, [hole_uv[0], hole_uv[1]])[0]
    # A point raised above a face point X moves along the line from the vanishing point v
    # through X's image, by k (image - v) with k proportional to 1 / depth (to first order).
    k_ref = float(offset_at_reference_px) / (v_row - ref_img[1])
    k_hole = k_ref * depth_ratio(hm, reference_uv, hole_uv)
    return StripTarget(
        offset_px=float(k_hole * (v_row - hole_img[1])),
        x_shift_px=float(k_hole * (hole_img[0] - cx)),
        focal_px=f,
        vanishing_row=float(v_row),
    )


def vertical_ratio(h: npt.ArrayLike, uv: Sequence[float] | FloatArray, principal_point: Sequence[float]) -> float:
    """Image length of a short vertical segment at a face point over that of an equal segment across the view.

    For the default cell about ``cos 30 deg = 0.87``. From the face homography alone (focal
    length estimated with :func:`estimate_focal_px`, principal point at the image centre):
    the face normal's direction in the camera frame gives the angle between the vertical and
    the line of sight at ``uv``. Used to find the contact point of the round LED
    (:meth:`pinsert.perception.vision.LedBlob.contact`).

    Returns:
        The ratio, or ``nan`` when the focal length cannot be estimated.
    """
    hm = np.asarray(h, dtype=float)
    f = estimate_focal_px(hm, principal_point)
    if not math.isfinite(f):
        return math.nan
    cx, cy = float(principal_point[0]), float(principal_point[1])
    kinv = np.array([[1.0 / f, 0.0, -cx / f], [0.0, 1.0 / f, -cy / f], [0.0, 0.0, 1.0]])
    m = kinv @ hm
    up = -np.cross(m[:, 0], m[:, 1])
    up /= np.linalg.norm(up)
    p = m @ np.array([uv[0], uv[1], 1.0])
    ray = p / np.linalg.norm(p)
    return float(math.sqrt(max(0.0, 1.0 - float(up @ ray) ** 2)))


# ---------------------------------------------------------------------------------------- hole optics

CUT = 0.2
"""The hole centroid's weights start at this fraction of the blob's peak (as in
:func:`pinsert.perception.vision.analyse_backlit`)."""


def lit_opening_offset(
    hole_diameter: float,
    chamfer: float,
    opening_depth: float,
    opening_diameter: float,
    sight: float,
    *,
    cut: float = CUT,
) -> float:
    """Where a back-lit hole's light is seen, from its face-plane centre: mm along the face toward the camera.

    The back light comes through the hole's narrowest opening, ``opening_depth`` below the face.
    Seen from above at an angle, a point that deep lies on the line of sight of a face point
    ``sight * opening_depth`` nearer the camera, and the hole's top (``hole_diameter / 2 +
    chamfer`` wide: the chamfer's outer edge) hides the part of the opening beyond it. Traced
    back onto the face along the lines of sight, the lit opening is the intersection of two
    discs: the top, and the opening shifted toward the camera. The other lines of sight
    through the bore's mouth (the chamfer's bottom) end on the bore's far wall, which glows
    with the light through the opening (a disc's view factor from the wall point), and those
    through the rest of the top on the chamfer (no back light). The result is the centroid of
    that light, with the weights above ``cut`` of its peak (as the hole centroids are taken).

    ``sight`` is the horizontal run of a line of sight per unit of its drop (the cotangent of
    the view's elevation). The cell measures it itself, as the ratio of two image gains of the
    LED teach: image rows per mm down over image rows per mm toward the camera. The offset in
    px is then the result times the latter gain.

    Raises:
        GeometryError: non-finite or negative sizes.
    """
    vals = [_finite(x, n) for x, n in ((hole_diameter, "hole_diameter"), (chamfer, "chamfer"),
                                        (opening_depth, "opening_depth"), (opening_diameter, "opening_diameter"),
                                        (sight, "sight"))]
    if min(vals) < 0 or hole_diameter <= 0 or sight <= 0:
        raise GeometryError(f"hole sizes and the sight ratio must be positive, got {vals}")
    rh, ro, depth = hole_diameter / 2.0, opening_diameter / 2.0, max(opening_depth, chamfer)
    r_top = rh + chamfer
    g = np.linspace(-r_top, r_top, 161)
    xx, yy = np.meshgrid(g, g)  # yy: toward the camera
    top = xx * xx + yy * yy <= r_top * r_top
    w = (top & (xx * xx + (yy - sight * depth) ** 2 <= ro * ro)).astype(np.float64)
    mouth = top & (xx * xx + (yy - sight * chamfer) ** 2 <= rh * rh) & (w == 0)
    if depth > chamfer and np.any(mouth):
        # the far wall: y - sight * t = -sqrt(rh^2 - x^2), at depth t below the face
        t = np.clip((yy[mouth] + np.sqrt(np.maximum(rh * rh - xx[mouth] ** 2, 0.0))) / sight, chamfer, depth)
        h = depth - t
        w[mouth] = 0.5 * (1.0 - h / np.sqrt(h * h + (2.0 * ro) ** 2))
    w = np.clip(w - cut * float(w.max()), 0.0, None)
    total = float(w.sum())
    return float((w * yy).sum() / total) if total > 0 else 0.0
