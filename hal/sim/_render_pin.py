"""Analytic rendering of the moving parts: pins (cylinders with a rounded tip), the LED, fingertips.

Each part is drawn only inside its image bounding box. A pin's image is the capsule around
its projected axis; its half-width follows the perspective (``1/z`` is affine along the
projected axis, so the width is interpolated exactly). Coverage is the area of the pixel
inside the edge (a 1-pixel ramp across the edge), so sub-pixel positions show in the grey
levels. Shading is per pixel: Lambert plus a Blinn-Phong highlight, with the surface
normal of the cylinder (or the tip's hemisphere) under the pixel, so the highlight stripe
moves with the pin's tilt and the front light's direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.hal.sim.optics import CameraModel

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class Finish:
    """Reflectance of a metal finish.

    Attributes:
        diffuse: Lambertian reflectance.
        specular: Peak specular reflectance of the highlight.
        shininess: Blinn-Phong exponent (larger: narrower highlight).
    """

    diffuse: float
    specular: float
    shininess: float


FINISHES: dict[str, Finish] = {
    "silver": Finish(0.30, 1.2, 16.0),
    "gold": Finish(0.15, 0.6, 16.0),
    "black": Finish(0.04, 0.08, 8.0),
}
"""The pin finishes: gold reflects about half as much as silver (and, in grey, is darker);
black is the LED pin's anodised body, so that only its LED is bright."""


@dataclass
class Patch:
    """A part's contribution inside its pixel box: radiance, coverage, depth.

    Attributes:
        box: ``(x0, y0, x1, y1)``, exclusive end.
        front: Radiance per unit front light level (H', W').
        emit: Radiance independent of the lights (the LED) (H', W').
        alpha: Coverage of each pixel, 0..1.
        depth: Depth of the part's visible surface along the principal ray, mm.
        glow: Light added around the part (the LED's halo), or ``None``.
    """

    box: tuple[int, int, int, int]
    front: F32
    emit: F32
    alpha: F32
    depth: F32
    glow: F32 | None = None


_SIGNS = np.array([(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _box(cam: CameraModel, pts: F64, margin: float) -> tuple[int, int, int, int] | None:
    x0 = max(0, math.floor(float(pts[:, 0].min()) - margin))
    y0 = max(0, math.floor(float(pts[:, 1].min()) - margin))
    x1 = min(cam.width, math.ceil(float(pts[:, 0].max()) + margin) + 1)
    y1 = min(cam.height, math.ceil(float(pts[:, 1].max()) + margin) + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    return (x0, y0, x1, y1)


def _unit(v: F64) -> F64:
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError("zero-length direction")
    return v / n


def render_cylinder(
    cam: CameraModel,
    tip: F64,
    axis: F64,
    radius: float,
    length: float,
    finish: Finish,
    light: F64,
    ambient: float,
) -> Patch | None:
    """A cylinder of ``radius`` from ``tip`` (its extreme point, hemispherical end) along ``axis``.

    Returns ``None`` when it is out of view or behind the camera.
    """
    a = _unit(axis)
    length = max(length, radius)
    p0w = tip + radius * a  # centre of the tip's hemisphere
    p1w = tip + length * a
    cam_pts = cam.to_camera(np.stack([p0w, p1w]))
    if np.any(cam_pts[:, 2] <= cam.q):
        return None
    ends = cam.project(np.stack([p0w, p1w]))
    z0, z1 = float(cam_pts[0, 2]), float(cam_pts[1, 2])
    w0 = radius * cam.focal_px / z0
    w1 = radius * cam.focal_px / z1
    box = _box(cam, ends, max(w0, w1) + 2.0)
    if box is None:
        return None
    x0, y0, x1, y1 = box
    xs = np.arange(x0, x1, dtype=np.float32)[None, :] - np.float32(ends[0, 0])
    ys = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(ends[0, 1])
    seg = ends[1] - ends[0]
    seg_len = float(math.hypot(seg[0], seg[1]))
    if seg_len < 1e-6:
        ux, uy = 0.0, 1.0
    else:
        ux, uy = float(seg[0] / seg_len), float(seg[1] / seg_len)
    along = xs * np.float32(ux) + ys * np.float32(uy)  # px from the cap centre along the axis image
    lat = xs * np.float32(-uy) + ys * np.float32(ux)  # signed px across it
    s = np.clip(along / np.float32(max(seg_len, 1e-6)), 0.0, 1.0)
    inv_z = np.float32(1.0 / z0) + s * np.float32(1.0 / z1 - 1.0 / z0)
    wpx = np.float32(radius * cam.focal_px) * inv_z
    cap = along < 0
    dist = np.where(cap, np.sqrt(along * along + lat * lat), np.abs(lat))
    alpha = np.clip(wpx + np.float32(0.5) - dist, 0.0, 1.0)
    alpha *= np.clip(np.float32(seg_len + 0.5) - along, 0.0, 1.0)  # flat far end
    # surface normal under each pixel, in world coordinates
    mid = 0.5 * (p0w + p1w)
    view = _unit(cam.centre - mid)  # toward the camera
    e2 = view - (view @ a) * a
    e2 = _unit(e2) if np.linalg.norm(e2) > 1e-9 else _unit(np.cross(a, cam.right))
    e1 = np.cross(a, e2)
    # orient e1 along the image direction of positive 'lat'
    e1_img = np.array([e1 @ cam.right, -(e1 @ cam.up)])
    if e1_img @ np.array([-uy, ux]) < 0:
        e1 = -e1
    half = np.array([0.5 * (light + view)])
    hvec = _unit(half[0])
    t = np.clip(lat / np.maximum(wpx, np.float32(1e-3)), -1.0, 1.0)
    t_al = np.clip(along / np.maximum(wpx, np.float32(1e-3)), -1.0, 0.0)  # only on the cap
    rad = np.maximum(np.float32(1.0) - t * t - t_al * t_al, 0.0)
    nz = np.sqrt(rad)
    # normal = t e1 + t_al a + nz e2: on the cap t_al < 0, so the normal turns toward the tip
    # (-a); on the body t_al = 0
    nl = t * np.float32(e1 @ light) + t_al * np.float32(a @ light) + nz * np.float32(e2 @ light)
    nh = t * np.float32(e1 @ hvec) + t_al * np.float32(a @ hvec) + nz * np.float32(e2 @ hvec)
    front = np.float32(finish.diffuse) * (np.maximum(nl, 0.0) + np.float32(ambient))
    front += np.float32(finish.specular) * np.power(np.maximum(nh, 0.0), np.float32(finish.shininess))
    depth = np.float32(1.0) / inv_z - np.float32(radius)
    return Patch(box, front.astype(np.float32), np.zeros_like(front, dtype=np.float32), alpha.astype(np.float32),
                 depth.astype(np.float32))


def render_bent_pin(
    cam: CameraModel,
    tip: F64,
    axis: F64,
    bend: F64,
    section: float,
    radius: float,
    length: float,
    finish: Finish,
    light: F64,
    ambient: float,
) -> list[Patch]:
    """A bent pin: its body along ``axis``, and a tip section kinked off it, ending at ``tip``.

    The body's straight end would be at ``tip - bend``; the kink lies ``section`` mm up the
    body from there, and the tip section runs straight from the kink to ``tip`` (the true tip,
    where the contact physics and the camera see it). Each part is a :func:`render_cylinder`:
    the tip section from the tip (its rounded end) on past the kink by a radius, the body
    drawn from its far end down (its rounded end, where the straight pin's flat end is, lies
    at the fingers) to a flat end at the kink, so that no rounded, darker end shows at the bend.
    """
    a = _unit(axis)
    straight = tip - bend
    kink = straight + section * a
    to_kink = kink - tip
    tip_len = float(np.linalg.norm(to_kink))
    parts = []
    tip_part = render_cylinder(cam, tip, to_kink, radius, tip_len + radius, finish, light, ambient)
    if tip_part is not None:
        parts.append(tip_part)
    if length > section:
        body = render_cylinder(cam, straight + length * a, -a, radius, length - section, finish, light, ambient)
        if body is not None:
            parts.append(body)
    return parts


def render_led(
    cam: CameraModel, tip: F64, axis: F64, diameter: float, level: float, halo: float, dome: float = 0.2
) -> Patch | None:
    """The LED: a bright disc whose lowest point is the pin's end, with a faint halo.

    With ``level`` 0 the LED is a dull dome of front-lit radiance ``dome``.
    """
    r = diameter / 2.0
    centre = tip + r * _unit(axis)
    cpt = cam.to_camera(centre)[0]
    if cpt[2] <= cam.q:
        return None
    c = cam.project(centre)[0]
    wpx = r * cam.focal_px / float(cpt[2])
    box = _box(cam, c[None, :], wpx + 4.0)
    if box is None:
        return None
    x0, y0, x1, y1 = box
    xs = np.arange(x0, x1, dtype=np.float32)[None, :] - np.float32(c[0])
    ys = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(c[1])
    dist = np.sqrt(xs * xs + ys * ys)
    alpha = np.clip(np.float32(wpx + 0.5) - dist, 0.0, 1.0)
    glow = np.float32(halo) * np.exp(-np.square(np.maximum(dist - np.float32(wpx), 0.0) / np.float32(1.2)))
    emit = np.full(alpha.shape, np.float32(2.0 * level), np.float32)
    # the halo is light, not matter: it adds; the disc itself is opaque
    depth = np.full(alpha.shape, np.float32(cpt[2] - r), np.float32)
    front = np.full(alpha.shape, np.float32(dome), np.float32)
    glow_img = (np.float32(level) * (1 - alpha) * glow).astype(np.float32) if level > 0 else None
    return Patch(box, front, emit, alpha.astype(np.float32), depth, glow_img)


def render_block(
    cam: CameraModel, centre: F64, size: tuple[float, float, float], refl: float, light: F64, ambient: float
) -> Patch | None:
    """An axis-aligned box: each visible face filled (anti-aliased) with its Lambert shade."""
    hx, hy, hz = (s / 2.0 for s in size)
    faces = [
        (np.array([0.0, 0.0, -1.0]), [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1)]),
        (np.array([0.0, 1.0, 0.0]), [(-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1)]),
        (np.array([0.0, -1.0, 0.0]), [(-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1)]),
        (np.array([-1.0, 0.0, 0.0]), [(-1, -1, -1), (-1, 1, -1), (-1, 1, 1), (-1, -1, 1)]),
        (np.array([1.0, 0.0, 0.0]), [(1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1)]),
    ]
    halves = np.array([hx, hy, hz])
    corners = centre + _SIGNS * halves
    cc = cam.to_camera(corners)
    if np.any(cc[:, 2] <= cam.q):
        return None
    box = _box(cam, cam.project(corners), 2.0)
    if box is None:
        return None
    x0, y0, x1, y1 = box
    front = np.zeros((y1 - y0, x1 - x0), np.float32)
    alpha = np.zeros_like(front)
    shift = 4
    scale = float(1 << shift)
    for normal, quad in faces:
        fc = centre + normal * np.array([hx, hy, hz])
        if normal @ (cam.centre - fc) <= 0:
            continue
        pts = centre + np.asarray(quad, dtype=float) * halves
        px = cam.project(pts) - np.array([x0, y0])
        mask = np.zeros(front.shape, np.uint8)
        cv2.fillConvexPoly(mask, np.round(px * scale).astype(np.int32), 255, cv2.LINE_AA, shift)
        m = mask.astype(np.float32) / 255.0
        shade = refl * (max(float(normal @ light), 0.0) + ambient)
        front = front * (1 - m) + m * np.float32(shade)
        alpha = np.maximum(alpha, m)
    with np.errstate(invalid="ignore", divide="ignore"):
        front = np.where(alpha > 0, front / np.maximum(alpha, 1e-6), 0.0).astype(np.float32)
    depth = np.full(front.shape, np.float32(cam.depth(centre)[0] - hz), np.float32)
    return Patch(box, front, np.zeros_like(front), alpha, depth)
