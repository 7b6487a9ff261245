"""Ray casting of the static part of the scene: connector (face, holes, mark, body) and wires.

The static layer changes only when the connector's pose, its occluding wires or the front
light's direction change, so it is computed once, supersampled, and cached by the renderer.
Its result is linear in the light levels: per pixel, a coefficient for the front light, one
for the back light, the nearest depth and the fraction of the pixel covered by an object.
The renderer combines them with the levels, exposure and gain of each frame.

Every sample is a ray through the exact pinhole, anti-aliased by area sampling. A hole is
a lead-in chamfer (a 45 degree cone from the face down to the hole's diameter), a bore below
it, and the narrowest opening (a disc at ``opening_depth`` below the face, ``opening_radius``
wide) through which the back light comes: each ray that enters a hole is followed inside it
(:func:`_hole_interior`) to the wall or the opening it meets. The front light makes a crescent
on the chamfer's far wall; the bore walls glow with the back light the opening lets through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.hal.sim.optics import CameraModel

F64 = npt.NDArray[np.float64]

_BACKGROUND, _FACE, _SIDE, _WIRE, _HOLE, _CHAMFER, _MARK, _BORE_WALL = 0, 1, 2, 10, 1000, 2000, 3000, 4000
"""What a sample sees (``_WIRE + k``, ``_HOLE + k`` (the opening), ``_CHAMFER + k``,
``_BORE_WALL + k`` (the bore and the cavity's shoulder) for the k-th)."""
F32 = npt.NDArray[np.float32]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Materials:
    """Reflectances and light-path constants of the static scene (unit light levels).

    Attributes:
        ambient: Fraction of the front light that reaches every surface diffusely (room
            scatter); surfaces facing away from the light still get this much.
        face: Diffuse reflectance of the connector's plastic.
        body: Diffuse reflectance of the connector's sides.
        through: Radiance seen through a hole or the mark with the back light at level 1.
        hole_dark: Front-lit radiance of a hole's dark inside.
        panel: Radiance of the back light panel around the connector at level 1.
        background: Front-lit radiance of the surroundings (back light off).
        wire: Diffuse reflectance of the wires' insulation.
        wire_radius: Wire radius, mm.
        wire_height: How far a wire rises above the face, mm.
    """

    ambient: float = 0.5
    face: float = 0.26
    body: float = 0.22
    through: float = 0.95
    hole_dark: float = 0.015
    panel: float = 0.5
    background: float = 0.05
    wire: float = 0.06
    wire_radius: float = 0.8
    wire_height: float = 80.0


@dataclass(frozen=True)
class StaticGeometry:
    """What the static layer is made of (hashable: it is the cache key).

    Attributes:
        shape: ``"circle"`` or ``"rect"``.
        size: Face diameter twice, or ``(width_u, depth_v)``, mm.
        height: Body height below the face, mm.
        centre: Face centre, world mm.
        rotation_deg: Rotation about ``yw``.
        holes: ``(u, v)`` of every hole, mm.
        hole_radius: mm.
        chamfer: Lead-in chamfer width (and depth: 45 degrees), mm.
        opening_depth: Depth of the narrowest opening below the face, mm (>= ``chamfer``).
        opening_radius: Radius of that opening, mm (<= ``hole_radius``).
        mark: Mark centre ``(u, v)`` and size ``(du, dv)``, mm.
        wires: ``(u, v)`` of the holes with a wire in them.
        reflectance: Face reflectance.
        light: Unit vector toward the front light.
    """

    shape: str
    size: tuple[float, float]
    height: float
    centre: tuple[float, float, float]
    rotation_deg: float
    holes: tuple[tuple[float, float], ...]
    hole_radius: float
    chamfer: float
    opening_depth: float
    opening_radius: float
    mark: tuple[float, float, float, float]
    wires: tuple[tuple[float, float], ...]
    reflectance: float
    light: tuple[float, float, float]


@dataclass
class StaticLayer:
    """The cached static layer, per pixel (H, W).

    Attributes:
        front: Radiance per unit front light level (before gradient and exposure).
        back: Radiance per unit back light level.
        depth: Nearest object depth along the principal ray, mm (inf where none).
        cover: Fraction of the pixel covered by an object (connector or wire).
    """

    front: F32
    back: F32
    depth: F32
    cover: F32


def _axes(rotation_deg: float) -> tuple[F64, F64]:
    a = math.radians(rotation_deg)
    return (np.array([math.cos(a), 0.0, math.sin(a)]), np.array([-math.sin(a), 0.0, math.cos(a)]))


def _lambert(n_dot_l: F64, refl: float, ambient: float) -> F64:
    return refl * (np.maximum(n_dot_l, 0.0) + ambient)


class _Rays:
    """Rays through ``s`` x ``s`` sub-pixel samples of each of a set of pixels."""

    def __init__(self, cam: CameraModel, cols: npt.NDArray[np.intp], rows: npt.NDArray[np.intp], s: int) -> None:
        offs = (np.arange(s) + 0.5) / s - 0.5
        ox, oy = np.meshgrid(offs, offs)
        sx = (cols[:, None] + ox.reshape(1, -1)).reshape(-1)
        sy = (rows[:, None] + oy.reshape(1, -1)).reshape(-1)
        self.npix = cols.size
        self.s = s
        cx, cy = cam.principal_point
        a = (sx - cx) / cam.focal_px
        b = -(sy - cy) / cam.focal_px
        r, u, f = cam.right, cam.up, cam.forward
        self.d = np.stack([a * r[0] + b * u[0] + f[0], a * r[1] + b * u[1] + f[1], a * r[2] + b * u[2] + f[2]], 1)
        self.o = cam.centre
        self.sx = sx
        self.sy = sy
        n = self.d.shape[0]
        self.t = np.full(n, np.inf)
        self.front = np.zeros(n)
        self.back = np.zeros(n)
        self.ident = np.zeros(n, np.int32)  # what each sample sees (for finding edges)

    def pool(self) -> tuple[F32, F32, F32, F32]:
        """Average the samples back to pixels: front, back, nearest depth, cover."""
        k = self.s * self.s

        def avg(v: F64) -> F32:
            return v.reshape(self.npix, k).mean(axis=1).astype(np.float32)

        hit = np.isfinite(self.t)
        depth = self.t.reshape(self.npix, k).min(axis=1).astype(np.float32)
        return avg(self.front), avg(self.back), depth, avg(hit.astype(np.float64))


def _prism_hit(
    o: F64, d: F64, centre: F64, y0: float, y1: float, shape: str, half: tuple[float, float], axes: tuple[F64, F64]
) -> tuple[F64, BoolArray, F64]:
    """Entry distance, entry-through-top flag and entry normal of a vertical prism.

    The prism is the slab ``y0 <= y <= y1`` intersected with a vertical circular cylinder
    (``shape == "circle"``, radius ``half[0]``) or box (half sizes along ``axes``).
    Rays that miss get ``t = inf``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ty_a = (y1 - o[1]) / d[:, 1]
        ty_b = (y0 - o[1]) / d[:, 1]
        ty_in = np.minimum(ty_a, ty_b)
        ty_out = np.maximum(ty_a, ty_b)
        rel_o = o - centre
        normal = np.zeros_like(d)
        if shape == "circle":
            ox, oz = rel_o[0], rel_o[2]
            dx, dz = d[:, 0], d[:, 2]
            a = dx * dx + dz * dz
            b = 2.0 * (ox * dx + oz * dz)
            c = ox * ox + oz * oz - half[0] ** 2
            disc = b * b - 4.0 * a * c
            sq = np.sqrt(np.maximum(disc, 0.0))
            t_in = np.where(disc >= 0, (-b - sq) / (2.0 * a), np.inf)
            t_out = np.where(disc >= 0, (-b + sq) / (2.0 * a), -np.inf)
            px = ox + t_in * dx
            pz = oz + t_in * dz
            normal[:, 0] = px / half[0]
            normal[:, 2] = pz / half[0]
        else:
            au, av = axes
            t_in = np.full(d.shape[0], -np.inf)
            t_out = np.full(d.shape[0], np.inf)
            for ax, hs in ((au, half[0]), (av, half[1])):
                oo = float(rel_o @ ax)
                dd = d @ ax
                t1 = (-hs - oo) / dd
                t2 = (hs - oo) / dd
                lo = np.minimum(t1, t2)
                hi = np.maximum(t1, t2)
                better = lo > t_in
                normal[better] = -np.sign(dd[better])[:, None] * ax[None, :]
                t_in = np.where(better, lo, t_in)
                t_out = np.minimum(t_out, hi)
        top = ty_in >= t_in
        entry = np.maximum(ty_in, t_in)
        leave = np.minimum(ty_out, t_out)
        hit = (entry < leave) & (entry > 0)
        t = np.where(hit, entry, np.inf)
    normal[top] = (0.0, 1.0, 0.0)
    return t, top & hit, normal


def _image_bbox(cam: CameraModel, pts: F64, margin: float = 2.0) -> tuple[int, int, int, int] | None:
    """Pixel rectangle ``(x0, y0, x1, y1)`` (exclusive end) holding the projected points."""
    px = cam.project(pts)
    if not np.all(np.isfinite(px)):
        return None
    x0 = max(0, math.floor(px[:, 0].min() - margin))
    y0 = max(0, math.floor(px[:, 1].min() - margin))
    x1 = min(cam.width, math.ceil(px[:, 0].max() + margin) + 1)
    y1 = min(cam.height, math.ceil(px[:, 1].max() + margin) + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    return (x0, y0, x1, y1)


def _cast(rays: _Rays, g: StaticGeometry, mat: Materials, cam: CameraModel, features: bool = True) -> None:
    """Shade every ray of ``rays`` against the connector and the wires (nearest hit wins).

    With ``features`` false the holes and the mark are not looked at.
    """
    light = np.asarray(g.light)
    centre = np.asarray(g.centre)
    au, av = _axes(g.rotation_deg)
    d = rays.d
    o = rays.o
    # background: back light panel, dark surroundings under the front light
    rays.front[:] = mat.background
    rays.back[:] = mat.panel
    half = (g.size[0] / 2.0, g.size[1] / 2.0)
    t, top, normal = _prism_hit(o, d, centre, centre[1] - g.height, centre[1], g.shape, half, (au, av))
    hit = np.isfinite(t)
    rays.t = t
    if np.any(hit):
        side = hit & ~top
        rays.ident[side] = _SIDE
        rays.ident[top] = _FACE
        nl = normal[side] @ light
        rays.front[side] = _lambert(nl, mat.body, mat.ambient)
        rays.back[side] = 0.0
        idx = np.nonzero(top)[0]
        p = o + t[idx, None] * d[idx]
        rel = p - centre
        u = rel @ au
        v = rel @ av
        face_front = _lambert(np.full(idx.size, light[1]), g.reflectance, mat.ambient)
        back = np.zeros(idx.size)
        ident = np.full(idx.size, _FACE, np.int32)
        if features:
            ray_uv = (d[idx] @ au, d[idx] @ av, -d[idx, 1])
            _shade_holes(g, mat, light, (au, av), (u, v), ray_uv, (face_front, back, ident))
            mu, mv, mdu, mdv = g.mark
            slot = (np.abs(u - mu) <= mdu / 2.0) & (np.abs(v - mv) <= mdv / 2.0)
            face_front[slot] = mat.hole_dark
            back[slot] = mat.through
            ident[slot] = _MARK
        rays.front[idx] = face_front
        rays.back[idx] = back
        rays.ident[idx] = ident
    # wires: dark vertical cylinders rising from their holes
    for k, (wu, wv) in enumerate(g.wires):
        base = centre + wu * au + wv * av
        top_pt = base + np.array([0.0, mat.wire_height, 0.0])
        r = mat.wire_radius
        corners = np.array([base + np.array([sx, 0.0, sz]) for sx in (-r, r) for sz in (-r, r)]
                           + [top_pt + np.array([sx, 0.0, sz]) for sx in (-r, r) for sz in (-r, r)])
        box = _image_bbox(cam, corners, 1.0)
        if box is None:
            continue
        sel = np.nonzero((rays.sx >= box[0] - 1) & (rays.sx < box[2]) & (rays.sy >= box[1] - 1) & (rays.sy < box[3]))[0]
        if sel.size == 0:
            continue
        tw, _topw, nw = _prism_hit(o, d[sel], base, base[1], top_pt[1], "circle", (r, r), (au, av))
        nearer = tw < rays.t[sel]
        if not np.any(nearer):
            continue
        j = sel[nearer]
        rays.t[j] = tw[nearer]
        rays.front[j] = _lambert(nw[nearer] @ light, mat.wire, mat.ambient)
        rays.back[j] = 0.0
        rays.ident[j] = _WIRE + k


def _shade_holes(
    g: StaticGeometry,
    mat: Materials,
    light: F64,
    axes: tuple[F64, F64],
    uv: tuple[F64, F64],
    ray: tuple[F64, F64, F64],
    out: tuple[F64, F64, npt.NDArray[np.int32]],
) -> None:
    """Shade the face samples ``uv`` whose rays (``ray``: direction along u, v and down) enter a hole."""
    au, av = axes
    u, v = uv
    front, back, ident = out
    rh = g.hole_radius
    rc = rh + g.chamfer
    for k, (hu, hv) in enumerate(g.holes):
        du = u - hu
        dv = v - hv
        near = du * du + dv * dv < rc * rc
        if not np.any(near):
            continue
        kind, ha, hb, t = _hole_interior(du[near], dv[near], ray[0][near], ray[1][near], ray[2][near], g)
        f = np.full(kind.size, mat.hole_dark)
        b = np.zeros(kind.size)
        cone = kind == _CONE
        if np.any(cone):
            rho = np.maximum(np.hypot(ha[cone], hb[cone]), 1e-12)
            # chamfer cone (45 deg): normal points up and toward the hole's axis
            nrm = (-(ha[cone] / rho)[:, None] * au - (hb[cone] / rho)[:, None] * av + np.array([0.0, 1.0, 0.0]))
            nrm /= math.sqrt(2.0)
            f[cone] = _lambert(nrm @ light, g.reflectance, mat.ambient)
        wall = kind == _BORE
        if np.any(wall):
            # the bore wall glows with the back light through the opening below it: the view
            # factor of a disc of the opening's radius from a point at height h above its plane
            h = g.opening_depth - t[wall]
            b[wall] = mat.through * 0.5 * (1.0 - h / np.sqrt(h * h + (2.0 * g.opening_radius) ** 2))
        b[kind == _OPENING] = mat.through
        front[near] = f
        back[near] = b
        ident[near] = np.where(cone, _CHAMFER + k, np.where(kind == _OPENING, _HOLE + k, _BORE_WALL + k))


_CONE, _BORE, _OPENING, _SHOULDER = 0, 1, 2, 3
"""What a ray inside a hole meets first: the chamfer, the bore's wall, the opening, the
cavity's shoulder around a narrower opening."""


def _hole_interior(
    a0: F64, b0: F64, da: F64, db: F64, down: F64, g: StaticGeometry
) -> tuple[npt.NDArray[np.int8], F64, F64, F64]:
    """Follow rays that cross a hole's top (at ``(a0, b0)`` from its axis, mm) down inside it.

    The hole is the convex solid of a cone (radius ``hole_radius + chamfer`` at the face down
    to ``hole_radius`` at depth ``chamfer``) over a cylinder down to the opening's plane at
    ``opening_depth``. A ray that is inside it at that plane reached the plane without
    touching a wall (the solid is convex); otherwise it left through the cone or the bore,
    whichever comes first.

    Returns:
        What each ray meets (``_CONE``, ``_BORE``, ``_OPENING``, ``_SHOULDER``), where
        (``a``, ``b`` from the axis, mm) and at what depth below the face (mm).
    """
    rh, c, depth = g.hole_radius, g.chamfer, g.opening_depth
    r_top = rh + c
    pp = a0 * a0 + b0 * b0
    pd = a0 * da + b0 * db
    dd = da * da + db * db
    with np.errstate(divide="ignore", invalid="ignore"):
        s_open = depth / down
        qa, qb = a0 + s_open * da, b0 + s_open * db
        reach = qa * qa + qb * qb <= rh * rh
        # the cone: |p + s d| = r_top - down s (the positive root of A s^2 + B s + C, C < 0)
        a_c = dd - down * down
        b_c = 2.0 * (pd + r_top * down)
        disc = b_c * b_c - 4.0 * a_c * (pp - r_top * r_top)
        s_cone = np.where(np.abs(a_c) > 1e-12, (-b_c + np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a_c),
                          -(pp - r_top * r_top) / b_c)
        s_cone = np.where((disc >= 0) & (s_cone > 0), s_cone, np.inf)
        on_cone = ~reach & (s_cone * down <= c + 1e-9)
        # the bore: |p + s d| = rh, leaving it (the larger root)
        disc_b = pd * pd - dd * (pp - rh * rh)
        s_bore = (-pd + np.sqrt(np.maximum(disc_b, 0.0))) / np.maximum(dd, 1e-12)
    s = np.where(reach, s_open, np.where(on_cone, s_cone, s_bore))
    kind = np.where(reach, np.where(qa * qa + qb * qb <= g.opening_radius**2, _OPENING, _SHOULDER),
                    np.where(on_cone, _CONE, _BORE)).astype(np.int8)
    return kind, a0 + s * da, b0 + s * db, s * down


def _edges(ident: npt.NDArray[np.int32]) -> BoolArray:
    """Pixels whose centre sees something else than one of its 8 neighbours' centres."""
    h, w = ident.shape
    pad = np.pad(ident, 1, mode="edge")
    out = np.zeros((h, w), bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            if dy == 1 and dx == 1:
                continue
            out |= pad[dy : dy + h, dx : dx + w] != ident
    return out


def render_static(
    cam: CameraModel, g: StaticGeometry | None, mat: Materials, supersample: int = 8, fine: int = 12
) -> StaticLayer:
    """Ray-cast the static layer.

    One ray a pixel first; then every pixel whose centre sees something else than one of its
    neighbours (an edge passes through it) is cast again with ``supersample``^2 rays, or
    ``fine``^2 where the edge belongs to a hole, a chamfer or the mark. Smooth shading
    inside a surface needs no supersampling; every edge is area-sampled.
    """
    h, w = cam.height, cam.width
    if g is None:
        return StaticLayer(
            np.full((h, w), mat.background, np.float32),
            np.full((h, w), mat.panel, np.float32),
            np.full((h, w), np.inf, np.float32),
            np.zeros((h, w), np.float32),
        )
    rows, cols = np.mgrid[0:h, 0:w]
    rays = _Rays(cam, cols.reshape(-1), rows.reshape(-1), 1)
    _cast(rays, g, mat, cam)
    front, back, depth, cover = (v.reshape(h, w) for v in rays.pool())
    ident = rays.ident.reshape(h, w)
    edge = _edges(ident)
    near_feature = _edges(np.where(ident >= _HOLE, ident, 0).astype(np.int32)) | (ident >= _HOLE)
    for mask, s in ((edge & ~near_feature, supersample), (edge & near_feature, max(fine, supersample))):
        ey, ex = np.nonzero(mask)
        if ey.size == 0:
            continue
        sub = _Rays(cam, ex, ey, s)
        _cast(sub, g, mat, cam)
        f2, b2, d2, c2 = sub.pool()
        front[ey, ex] = f2
        back[ey, ex] = b2
        depth[ey, ex] = d2
        cover[ey, ex] = c2
    return StaticLayer(front, back, depth, cover)
