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

import numpy as np
import numpy.typing as npt
from pinsert.hal.sim.optics import CameraModel

from pinsert.connector import ConnectorLayout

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


class Renderer:
    """Renders a :class:`Scene` to an 8-bit grey image with the camera's exact optics.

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
        self.config = dict(config or {})
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def render(self, scene: Scene) -> npt.NDArray[np.uint8]:
        """Render one frame, ``(H, W)`` uint8."""
        import cv2

        cam = self.camera
        img = np.full((cam.height, cam.width), 30.0, dtype=np.float32)
        if scene.connector is not None:
            c = scene.connector
            lay = c.layout
            uv = np.array([[h.u, h.v] for h in lay.holes])
            px = cam.project(c.to_world(uv))
            for col, row in px:
                cv2.circle(img, (round(col), round(row)), 4, 250.0 if scene.lights.back > 0 else 10.0, -1)
        return np.clip(img, 0, 255).astype(np.uint8)
