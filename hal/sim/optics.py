"""The simulated camera's optics: an exact pinhole model, and the report's linearised one.

The camera is fixed and never calibrated; only the simulator knows this model. Conventions
(binding, see ``DEVELOPERS.md``):

- The principal ray looks along ``f = (0, -sin Q, cos Q)`` (``Q`` = elevation below the
  horizontal) at the *target* point (the nominal connector face centre) from distance ``p``.
  The lens centre is ``C = target - p f``.
- Camera right ``r = +xw``, camera up ``u = (0, cos Q, sin Q)``.
- For a point ``P`` with ``d = P - C``:
  ``col = cx + (q / pitch) (d.r) / (d.f)`` and ``row = cy - (q / pitch) (d.u) / (d.f)``,
  with ``(cx, cy) = ((W - 1) / 2, (H - 1) / 2)``; pixel centres sit at integer coordinates.

The image distance ``q`` is the focal length plus the extender; the object distance ``p``
follows from the thin-lens law ``1/f = 1/p + 1/q`` (the camera is focused on the target)
unless given explicitly. With the brief's numbers (75 mm + 10 mm) ``q = 85 mm`` and
``p = 637.5 mm``, so ``m = q / p = 0.1333``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

CONFIG_KEYS = (
    "focal_length",
    "extender",
    "distance",
    "elevation",
    "resolution",
    "pixel_pitch",
    "target",
    "frame_rate",
)
"""Keys a camera configuration section may hold (all optional; the brief's defaults)."""


def as_locdict(d: Mapping[str, Any], source: str = "<camera config>") -> yamlio.LocDict:
    """Wrap a plain mapping as a :class:`~pinsert.base.yamlio.LocDict` (no line numbers).

    A :class:`~pinsert.base.yamlio.LocDict` read from YAML is returned unchanged, so errors keep
    their file:line.
    """
    if isinstance(d, yamlio.LocDict):
        return d
    if not isinstance(d, Mapping):
        raise ConfigError(f"the camera configuration must be a mapping, got {yamlio.kind(d)}", Location(source))
    out = yamlio.LocDict(d)
    out.loc = Location(source)
    out.key_locs = {}
    out.value_locs = {}
    return out


@dataclass(frozen=True)
class CameraModel:
    """The fixed camera: exact pinhole geometry and sensor format.

    Attributes:
        focal_length: Lens focal length, mm.
        extender: Extension tube length, mm (image distance ``q = focal_length + extender``).
        elevation_deg: Principal ray's angle below the horizontal ``Q``, degrees.
        width: Image width, pixels.
        height: Image height, pixels.
        pixel_pitch: Pixel size on the sensor, mm (square pixels).
        target: The point the principal ray passes through at distance ``p`` (the nominal
            connector face centre), world mm.
        distance: Object distance ``p``, mm; ``None`` derives it from the thin-lens law.
        frame_rate: Frames per second.
    """

    focal_length: float = 75.0
    extender: float = 10.0
    elevation_deg: float = 30.0
    width: int = 320
    height: int = 244
    pixel_pitch: float = 0.012
    target: tuple[float, float, float] = (0.0, 12.0, 0.0)
    distance: float | None = None
    frame_rate: float = 30.0

    def __post_init__(self) -> None:
        if self.focal_length <= 0 or self.extender <= 0:
            raise ConfigError(
                f"camera focal_length and extender must be > 0 mm, got {self.focal_length}, {self.extender}"
            )
        if self.distance is not None and self.distance <= self.q:
            raise ConfigError(f"camera distance must exceed q = {self.q} mm, got {self.distance}")
        if not 0.0 <= self.elevation_deg < 90.0:
            raise ConfigError(f"camera elevation must be in [0, 90) degrees, got {self.elevation_deg}")
        if self.width < 2 or self.height < 2:
            raise ConfigError(f"camera resolution must be at least 2x2, got {self.width}x{self.height}")
        if self.pixel_pitch <= 0:
            raise ConfigError(f"camera pixel_pitch must be > 0 mm, got {self.pixel_pitch}")
        if self.frame_rate <= 0:
            raise ConfigError(f"camera frame_rate must be > 0, got {self.frame_rate}")

    # ------------------------------------------------------------------ derived numbers
    @property
    def q(self) -> float:
        """Image distance (lens centre to sensor), mm."""
        return self.focal_length + self.extender

    @property
    def p(self) -> float:
        """Object distance (lens centre to target along the principal ray), mm."""
        if self.distance is not None:
            return self.distance
        return self.focal_length * self.q / (self.q - self.focal_length)

    @property
    def m(self) -> float:
        """Magnification at the target, ``q / p``."""
        return self.q / self.p

    @property
    def focal_px(self) -> float:
        """Image distance in pixels, ``q / pitch``."""
        return self.q / self.pixel_pitch

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(cx, cy)``: the image centre in pixel coordinates."""
        return ((self.width - 1) / 2.0, (self.height - 1) / 2.0)

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return (self.width, self.height)

    @cached_property
    def forward(self) -> FloatArray:
        """Unit principal-ray direction ``f``."""
        qr = math.radians(self.elevation_deg)
        return _frozen(np.array([0.0, -math.sin(qr), math.cos(qr)]))

    @cached_property
    def right(self) -> FloatArray:
        """Unit camera right ``r`` (= +xw)."""
        return _frozen(np.array([1.0, 0.0, 0.0]))

    @cached_property
    def up(self) -> FloatArray:
        """Unit camera up ``u``."""
        qr = math.radians(self.elevation_deg)
        return _frozen(np.array([0.0, math.cos(qr), math.sin(qr)]))

    @cached_property
    def centre(self) -> FloatArray:
        """Lens centre ``C`` in world coordinates, mm."""
        return _frozen(np.asarray(self.target, dtype=float) - self.p * self.forward)

    @cached_property
    def rotation(self) -> FloatArray:
        """World-to-camera rotation: rows ``r``, ``u``, ``f``."""
        return _frozen(np.stack([self.right, self.up, self.forward]))

    # ------------------------------------------------------------------ projections
    def to_camera(self, points: npt.ArrayLike) -> FloatArray:
        """World points ``(N, 3)`` to camera coordinates ``(d.r, d.u, d.f)``, ``(N, 3)``."""
        pts = _points(points)
        return (pts - self.centre) @ self.rotation.T

    def depth(self, points: npt.ArrayLike) -> FloatArray:
        """Distance along the principal ray ``d.f`` of world points ``(N, 3)``, mm, ``(N,)``."""
        return self.to_camera(points)[:, 2]

    def project(self, points: npt.ArrayLike) -> FloatArray:
        """Exact pinhole projection of world points ``(N, 3)`` to pixels ``(N, 2)`` = (col, row).

        Points at or behind the lens plane project to NaN.
        """
        cam = self.to_camera(points)
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(z > 1e-9, self.focal_px / z, np.nan)
        cx, cy = self.principal_point
        return np.stack([cx + k * cam[:, 0], cy - k * cam[:, 1]], axis=1)

    def project_linear(self, points: npt.ArrayLike) -> FloatArray:
        """The report's linearised model about ``z = p``: scale ``m / pitch`` everywhere.

        ``col = cx + (m / pitch) (d.r)``, ``row = cy - (m / pitch) (d.u)``: perspective is
        ignored, so the image scale does not change with depth. For error studies only.
        """
        cam = self.to_camera(points)
        k = self.m / self.pixel_pitch
        cx, cy = self.principal_point
        return np.stack([cx + k * cam[:, 0], cy - k * cam[:, 1]], axis=1)

    def ray(self, pixels: npt.ArrayLike) -> FloatArray:
        """Unit world directions ``(N, 3)`` of the rays through pixel coordinates ``(N, 2)``.

        The ray through pixel ``(col, row)`` starts at :attr:`centre`.
        """
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        cx, cy = self.principal_point
        x = (px[:, 0] - cx) / self.focal_px
        y = -(px[:, 1] - cy) / self.focal_px
        d = x[:, None] * self.right + y[:, None] * self.up + self.forward
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixels_per_mm(self, depth: float | None = None) -> float:
        """Image scale for a length across the line of sight at ``depth`` (default ``p``)."""
        return self.focal_px / (self.p if depth is None else depth)

    # ------------------------------------------------------------------ configuration
    @classmethod
    def from_config(cls, config: Mapping[str, Any] | None = None) -> CameraModel:
        """Build from a camera section (``LocDict`` from YAML, or a plain dict).

        Keys (all optional): ``focal_length`` (mm, 75), ``extender`` (mm, 10), ``distance``
        (mm, from the thin-lens law), ``elevation`` (deg, 30), ``resolution`` ([W, H],
        [320, 244]), ``pixel_pitch`` (mm, 0.012), ``target`` ([x, y, z] mm, [0, 12, 0]),
        ``frame_rate`` (1/s, 30).

        Raises:
            ConfigError: unknown key, wrong type or out-of-range value, with its location.
        """
        d = as_locdict(config or {})
        yamlio.check_keys(d, CONFIG_KEYS, "the camera section")
        res = yamlio.get_vector(d, "resolution", 2, (320, 244))
        if any(r != int(r) for r in res):
            raise ConfigError(f"'resolution' must be two whole numbers [W, H], got {list(res)}", d.where("resolution"))
        distance = d.get("distance")
        try:
            return cls(
                focal_length=yamlio.get(d, "focal_length", float, 75.0),
                extender=yamlio.get(d, "extender", float, 10.0),
                elevation_deg=yamlio.get(d, "elevation", float, 30.0),
                width=int(res[0]),
                height=int(res[1]),
                pixel_pitch=yamlio.get(d, "pixel_pitch", float, 0.012),
                target=yamlio.get_vector(d, "target", 3, (0.0, 12.0, 0.0)),  # type: ignore[arg-type]
                distance=None if distance is None else yamlio.get(d, "distance", float),
                frame_rate=yamlio.get(d, "frame_rate", float, 30.0),
            )
        except ConfigError as exc:
            if exc.location is None:
                raise ConfigError(exc.message, d.where()) from None
            raise


def _frozen(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def _points(points: npt.ArrayLike) -> FloatArray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1:
        pts = pts.reshape(1, -1)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    return pts
