"""Renderer of the simulated camera: what the cell's camera sees, fast and physically faithful.

The simulated world builds a :class:`Scene` from its state each frame and calls
:meth:`Renderer.render`. Everything is in world millimetres (``yw`` up, ``xw`` right,
``zw`` away from the camera); the image is produced by the exact pinhole model of
:class:`~pinsert.hal.sim.optics.CameraModel`.

Connector frame convention (shared with the world and its oracle): a face point ``(u, v)``
of the layout is at ``centre + u U + v V`` with ``U = (cos a, 0, sin a)`` and
``V = (-sin a, 0, cos a)``, ``a`` = :attr:`ConnectorState.rotation_deg`; positive ``a`` turns
the connector counter-clockwise seen from above (``+u`` from ``+xw`` toward ``+zw``). Use
:meth:`ConnectorState.to_world` rather than repeating it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.hal.sim._render_pin import FINISHES, Patch, render_bent_pin, render_block, render_cylinder, render_led
from pinsert.hal.sim._render_static import Materials, StaticGeometry, StaticLayer, render_static
from pinsert.hal.sim.optics import CameraModel, as_locdict
from pinsert.perception.connector import ConnectorLayout

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]


def _vec(v: Any) -> FloatArray:
    """Coerce a Vec3, tuple or array to a float array of shape (3,)."""
    if hasattr(v, "as_tuple"):
        v = v.as_tuple()
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"expected a 3-vector, got shape {a.shape}")
    return a


@dataclass
class ConnectorState:
    """The connector as the camera sees it.

    Attributes:
        layout: Its type (face shape, holes, mark).
        centre: Face centre, world mm (a ``Vec3``, tuple or array).
        rotation_deg: Rotation about ``yw`` (counter-clockwise seen from above), degrees.
        reflectance: Diffuse reflectance of the face plastic (0..1).
    """

    layout: ConnectorLayout
    centre: Any = (0.0, 12.0, 0.0)
    rotation_deg: float = 0.0
    reflectance: float = 0.22

    @property
    def centre_array(self) -> FloatArray:
        """Face centre as an array (3,)."""
        return _vec(self.centre)

    @property
    def axes(self) -> tuple[FloatArray, FloatArray]:
        """World directions ``(U, V)`` of the layout's ``u`` and ``v`` axes."""
        a = math.radians(self.rotation_deg)
        return (np.array([math.cos(a), 0.0, math.sin(a)]), np.array([-math.sin(a), 0.0, math.cos(a)]))

    def to_world(self, uv: npt.ArrayLike) -> FloatArray:
        """Face points ``(N, 2)`` in layout mm to world points ``(N, 3)``."""
        p = np.asarray(uv, dtype=float).reshape(-1, 2)
        ax_u, ax_v = self.axes
        return self.centre_array + p[:, :1] * ax_u + p[:, 1:2] * ax_v

    def hole_world(self, number: int) -> FloatArray:
        """World position (3,) of a hole's centre at the face."""
        h = self.layout.hole(number)
        return self.to_world([h.u, h.v])[0]


@dataclass
class PinState:
    """A gripped pin (or the LED pin) as a straight cylinder.

    Attributes:
        tip: The pin's end point (the extreme point of its tip), world mm (3,).
        axis: Unit direction from the tip toward the fingers (3,); ``(0, 1, 0)`` hangs vertical.
        diameter: mm.
        length: Visible length from the tip to the fingertips, mm.
        finish: ``"silver"`` or ``"gold"``.
    """

    tip: Any
    axis: Any = (0.0, 1.0, 0.0)
    diameter: float = 0.64
    length: float = 25.0
    finish: str = "silver"
    bend: Any = (0.0, 0.0, 0.0)
    """A bent pin: the tip's offset from the body's straight end, world mm (3,); :attr:`tip` is the bent tip."""
    bend_section: float = 0.0
    """A bent pin: the length of its bent tip section along the body's axis, mm (0: straight)."""


@dataclass
class LedPinState(PinState):
    """The LED pin: wider, with a lit LED on its end facing the camera.

    The LED is a bright blob whose lowest point is the pin's end (:attr:`tip`).

    Attributes:
        led_on: Whether the LED is lit.
        led_level: LED brightness (1 nominal: saturates the sensor at nominal exposure).
        led_diameter: The LED blob's diameter, mm.
    """

    diameter: float = 1.5
    length: float = 30.0
    finish: str = "black"
    led_on: bool = True
    led_level: float = 1.0
    led_diameter: float = 1.6


@dataclass
class Fingertips:
    """The two fingertips holding the pin: dark-grey blocks either side of it along ``xw``.

    Attributes:
        centre: Centre of the grasp (the platform centre), world mm (3,).
        gap: Distance between the inner faces of the two blocks, mm.
        size: Each block's extent ``(x, y, z)``, mm.
        reflectance: Diffuse reflectance.
    """

    centre: Any
    gap: float = 1.0
    size: tuple[float, float, float] = (6.0, 10.0, 12.0)
    reflectance: float = 0.12


@dataclass
class Lights:
    """The cell's two lights.

    Attributes:
        front_on: Front light switched on.
        front_level: Front light level, 0..1.
        front_elevation_deg: Direction the front light comes from: elevation above horizontal.
        front_azimuth_deg: Azimuth of the light's position about ``yw``: 0 = on the camera's
            side (``-zw``), positive toward ``+xw``.
        back_on: Back light switched on.
        back_level: Back light level, 0..1.
    """

    front_on: bool = True
    front_level: float = 1.0
    front_elevation_deg: float = 10.0
    front_azimuth_deg: float = 0.0
    back_on: bool = False
    back_level: float = 1.0

    @property
    def front(self) -> float:
        """Effective front light level (0 when off)."""
        return float(self.front_level) if self.front_on else 0.0

    @property
    def back(self) -> float:
        """Effective back light level (0 when off)."""
        return float(self.back_level) if self.back_on else 0.0

    @property
    def front_direction(self) -> FloatArray:
        """Unit vector from the scene toward the front light."""
        el = math.radians(self.front_elevation_deg)
        az = math.radians(self.front_azimuth_deg)
        return np.array([math.cos(el) * math.sin(az), math.sin(el), -math.cos(el) * math.cos(az)])


@dataclass
class Scene:
    """Everything the camera sees in one frame.

    Attributes:
        connector: The connector in its fixture, or ``None`` (fixture empty).
        wires: Hole numbers with a pin already inserted: a dark wire rises from each.
        pin: The gripped production pin, if any.
        led_pin: The gripped LED pin, if any.
        fingertips: The fingertips, if they are in view.
        lights: Front and back light.
        exposure: Relative exposure (1 nominal).
        gain: Relative sensor gain (1 nominal).
        gradient: Illumination gradient ``(gx, gy)``: relative light change from the left to
            the right edge and from the top to the bottom edge (``0.5`` = +-25 % about the
            centre); ``None`` uses the renderer's configured gradient.
        frame_number: The frame's number (with :attr:`noise_seed`, fixes the noise).
        noise_seed: If set, the noise is a function of ``(noise_seed, frame_number)`` only;
            otherwise it is drawn from the renderer's generator.
    """

    connector: ConnectorState | None = None
    wires: Sequence[int] = field(default_factory=tuple)
    pin: PinState | None = None
    led_pin: LedPinState | None = None
    fingertips: Fingertips | None = None
    lights: Lights = field(default_factory=Lights)
    exposure: float = 1.0
    gain: float = 1.0
    gradient: tuple[float, float] | None = None
    frame_number: int = 0
    noise_seed: int | None = None


DEFAULTS: dict[str, Any] = {
    "supersample": 6,
    "hole_supersample": 12,
    "noise": True,
    "read_noise": 0.8,
    "shot_noise": 0.01,
    "black_level": 2.0,
    "full_scale": 255.0,
    "vignetting": 0.08,
    "gradient": [0.0, 0.0],
    "ambient": 0.5,
    "body_reflectance": 0.22,
    "through": 0.95,
    "hole_dark": 0.015,
    "panel": 0.5,
    "background": 0.05,
    "wire_reflectance": 0.06,
    "wire_diameter": 1.6,
    "wire_height": 80.0,
    "led_gain": 1.0,
    "led_halo": 0.15,
    "cache_size": 16,
    "blur": 0.0,
}
"""Rendering options and their defaults (the ``render`` section of the simulated camera).

- ``supersample``: rays per pixel side on the edges of the static layer (inside a surface
  one ray a pixel suffices); ``hole_supersample`` on the edges of holes, chamfers and the
  mark (so their grey levels carry sub-pixel positions).
- ``noise``: sensor noise on/off; ``read_noise`` (grey levels, sigma at gain 1);
  ``shot_noise`` (variance in grey levels per grey level of signal); ``black_level``
  (grey-level offset); ``full_scale`` (grey levels for radiance 1 at exposure and gain 1).
- ``vignetting``: fractional fall-off at the image corners; ``gradient``: default
  illumination gradient ``[gx, gy]`` (see :attr:`Scene.gradient`).
- Materials (radiance or reflectance for unit light level): ``ambient`` (share of the front
  light reaching every surface), ``body_reflectance``, ``through`` (holes under the back
  light), ``hole_dark``, ``panel`` (the back light panel around the connector),
  ``background`` (surroundings under the front light), ``wire_reflectance``,
  ``wire_diameter`` and ``wire_height`` (mm), ``led_gain``, ``led_halo``.
- ``blur``: defocus, the standard deviation of a Gaussian blur of the image on the sensor
  (px; 0: in focus), applied before the sensor noise.
"""


class Renderer:
    """Renders a :class:`Scene` to an 8-bit grey image with the camera's exact optics.

    The static layer (connector, holes, mark, wires) is ray-cast with supersampling and
    cached by what changes it (pose, wires, front light direction); its combination with the
    light levels, exposure, gain and gradient is cached too. Each frame then draws only the
    moving parts (pins, LED, fingertips) inside their boxes, adds sensor noise from a
    precomputed bank at a seeded offset, and quantises to 8 bits with clipping.

    Args:
        camera: The camera model.
        config: Rendering options (see :data:`DEFAULTS`); unknown keys are a ConfigError.
        rng: Random generator for sensor noise (default: seeded with 0).
    """

    def __init__(
        self,
        camera: CameraModel,
        config: Mapping[str, Any] | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.camera = camera
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.options = _parse_options(config)
        o = self.options
        self.materials = Materials(
            ambient=o["ambient"],
            body=o["body_reflectance"],
            through=o["through"],
            hole_dark=o["hole_dark"],
            panel=o["panel"],
            background=o["background"],
            wire=o["wire_reflectance"],
            wire_radius=o["wire_diameter"] / 2.0,
            wire_height=o["wire_height"],
        )
        h, w = camera.height, camera.width
        self._npix = h * w
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        self._xn = xx / np.float32(w - 1) - np.float32(0.5)
        self._yn = yy / np.float32(h - 1) - np.float32(0.5)
        r2 = (self._xn**2 + self._yn**2) / np.float32(0.5)
        self._vignette = (np.float32(1.0) - np.float32(o["vignetting"]) * r2).astype(np.float32)
        bank_rng = np.random.default_rng(0x5EED)
        self._bank = bank_rng.standard_normal(self._npix * 4 + w, dtype=np.float32)
        self._static: dict[Any, StaticLayer] = {}
        self._levels: dict[Any, npt.NDArray[np.float32]] = {}
        self._shading: dict[Any, npt.NDArray[np.float32]] = {}

    # ------------------------------------------------------------------ caches
    def _geometry(self, scene: Scene) -> StaticGeometry | None:
        c = scene.connector
        if c is None:
            return None
        lay = c.layout
        wires = []
        for n in sorted(set(scene.wires)):
            try:
                h = lay.hole(n)
            except KeyError:
                raise ValueError(f"scene has a wire in hole {n}, but connector {lay.name} has no such hole") from None
            wires.append((h.u, h.v))
        centre = c.centre_array
        return StaticGeometry(
            shape=lay.shape,
            size=(float(lay.size[0]), float(lay.size[1])),
            height=float(lay.height),
            centre=(float(centre[0]), float(centre[1]), float(centre[2])),
            rotation_deg=float(c.rotation_deg),
            holes=tuple((h.u, h.v) for h in lay.holes),
            hole_radius=lay.hole_diameter / 2.0,
            chamfer=float(lay.chamfer),
            opening_depth=float(max(lay.opening_depth, lay.chamfer)),
            opening_radius=float(min(lay.opening_diameter, lay.hole_diameter)) / 2.0,
            mark=(lay.mark[0], lay.mark[1], lay.mark_size[0], lay.mark_size[1]),
            wires=tuple(wires),
            reflectance=float(c.reflectance),
            light=(float(scene.lights.front_direction[0]), float(scene.lights.front_direction[1]),
                   float(scene.lights.front_direction[2])),
        )

    def static_layer(self, scene: Scene) -> StaticLayer:
        """The (cached) static layer of ``scene``: rebuilt only when its geometry or light direction change."""
        return self._static_layer(self._geometry(scene))

    def _static_layer(self, g: StaticGeometry | None) -> StaticLayer:
        layer = self._static.get(g)
        if layer is None:
            o = self.options
            layer = render_static(self.camera, g, self.materials, o["supersample"], o["hole_supersample"])
            self._remember(self._static, g, layer)
            log.debug("static layer rendered for %s", g)
        return layer

    def _shading_map(self, gradient: tuple[float, float]) -> npt.NDArray[np.float32]:
        gmap = self._shading.get(gradient)
        if gmap is None:
            gx, gy = gradient
            g = np.float32(1.0) + np.float32(gx) * self._xn + np.float32(gy) * self._yn
            gmap = (np.maximum(g, 0.0) * self._vignette).astype(np.float32)
            self._remember(self._shading, gradient, gmap)
        return gmap

    def _remember(self, cache: dict[Any, Any], key: Any, value: Any) -> None:
        if len(cache) >= self.options["cache_size"]:
            cache.pop(next(iter(cache)))
        cache[key] = value

    # ------------------------------------------------------------------ rendering
    def render(self, scene: Scene) -> npt.NDArray[np.uint8]:
        """Render one frame, ``(H, W)`` uint8; same scene and generator state give the same bytes."""
        o = self.options
        lights = scene.lights
        front, back = lights.front, lights.back
        gradient = scene.gradient if scene.gradient is not None else o["gradient"]
        gradient = (float(gradient[0]), float(gradient[1]))
        scale = float(o["full_scale"]) * float(scene.exposure) * float(scene.gain)
        geometry = self._geometry(scene)
        layer = self._static_layer(geometry)
        gmap = self._shading_map(gradient)
        lkey = (geometry, front, back, scale, gradient)
        base = self._levels.get(lkey)
        if base is None:
            base = ((np.float32(front) * layer.front + np.float32(back) * layer.back) * gmap * np.float32(scale))
            base = base.astype(np.float32)
            self._remember(self._levels, lkey, base)
        img = base.copy()
        for group in self._parts(scene, lights):
            for patch in group:
                self._composite(img, patch, layer, gmap, front, scale)
        return self._sensor(img, scene)

    def _parts(self, scene: Scene, lights: Lights) -> list[list[Patch]]:
        cam = self.camera
        light = lights.front_direction
        amb = float(self.options["ambient"])
        groups: list[tuple[float, list[Patch]]] = []
        f = scene.fingertips
        if f is not None:
            c = _vec(f.centre)
            off = f.gap / 2.0 + f.size[0] / 2.0
            for sign in (-1.0, 1.0):
                p = render_block(cam, c + np.array([sign * off, 0.0, 0.0]), f.size, f.reflectance, light, amb)
                if p is not None:
                    groups.append((float(np.mean(p.depth)), [p]))
        for pin in (scene.pin, scene.led_pin):
            if pin is None:
                continue
            finish = FINISHES.get(pin.finish)
            if finish is None:
                raise ValueError(f"pin finish must be one of {sorted(FINISHES)}, got {pin.finish!r}")
            tip, axis = _vec(pin.tip), _vec(pin.axis)
            parts: list[Patch] = []
            if pin.bend_section > 0.0 and np.any(_vec(pin.bend)):
                parts.extend(render_bent_pin(cam, tip, axis, _vec(pin.bend), pin.bend_section, pin.diameter / 2.0,
                                             pin.length, finish, light, amb))
            else:
                body = render_cylinder(cam, tip, axis, pin.diameter / 2.0, pin.length, finish, light, amb)
                if body is not None:
                    parts.append(body)
            if isinstance(pin, LedPinState):
                level = pin.led_level * self.options["led_gain"] if pin.led_on else 0.0
                led = render_led(cam, tip, axis, pin.led_diameter, level, self.options["led_halo"])
                if led is not None:
                    parts.append(led)
            if parts:
                groups.append((float(cam.depth(tip + 0.5 * pin.length * axis)[0]), parts))
        groups.sort(key=lambda g: -g[0])
        return [g[1] for g in groups]

    def _composite(
        self,
        img: npt.NDArray[np.float32],
        patch: Patch,
        layer: StaticLayer,
        gmap: npt.NDArray[np.float32],
        front: float,
        scale: float,
    ) -> None:
        x0, y0, x1, y1 = patch.box
        sl = (slice(y0, y1), slice(x0, x1))
        behind = patch.depth >= layer.depth[sl]
        vis = np.where(behind, patch.alpha * (np.float32(1.0) - layer.cover[sl]), patch.alpha)
        value = patch.front * np.float32(front * scale) * gmap[sl] + patch.emit * np.float32(scale) * self._vignette[sl]
        region = img[sl]
        region += vis * (value - region)
        if patch.glow is not None:
            region += patch.glow * np.float32(scale) * self._vignette[sl]

    def _sensor(self, img: npt.NDArray[np.float32], scene: Scene) -> npt.NDArray[np.uint8]:
        o = self.options
        h, w = self.camera.height, self.camera.width
        if o["blur"] > 0.0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), float(o["blur"]), borderType=cv2.BORDER_REPLICATE),
                             dtype=np.float32)
        if o["noise"]:
            if scene.noise_seed is not None:
                gen = np.random.default_rng((int(scene.noise_seed), int(scene.frame_number)))
            else:
                gen = self.rng
            off = int(gen.integers(0, self._bank.size - self._npix))
            gain = float(scene.gain)
            var = np.maximum(img, 0.0)
            var *= np.float32(o["shot_noise"] * gain)
            var += np.float32((o["read_noise"] * gain) ** 2)
            np.sqrt(var, out=var)
            var *= self._bank[off : off + self._npix].reshape(h, w)
            img += var
        img += np.float32(o["black_level"] + 0.5)
        np.clip(img, 0.0, 255.0, out=img)
        return img.astype(np.uint8)


def _parse_options(config: Mapping[str, Any] | None) -> dict[str, Any]:
    """Merge ``config`` over :data:`DEFAULTS`, checking keys and types (ConfigError with location)."""
    d = as_locdict(config or {}, "<render config>")
    yamlio.check_keys(d, DEFAULTS, "the render section")
    out = dict(DEFAULTS)
    for key, default in DEFAULTS.items():
        if key not in d:
            continue
        if isinstance(default, bool):
            out[key] = yamlio.get(d, key, bool)
        elif isinstance(default, int):
            value = yamlio.get(d, key, int)
            if value < 1:
                raise ConfigError(f"'{key}' must be a whole number >= 1, got {value}", d.where(key))
            out[key] = value
        elif isinstance(default, list):
            out[key] = list(yamlio.get_vector(d, key, len(default)))
        else:
            number = yamlio.get(d, key, float)
            if number < 0:
                raise ConfigError(f"'{key}' must be >= 0, got {number}", d.where(key))
            out[key] = number
    return out
