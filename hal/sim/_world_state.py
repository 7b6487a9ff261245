"""The simulated world's records: grasp, pins left in holes, placed connector, frame snapshot."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pinsert.hal.sim.physics import InsertionProfile
from pinsert.hal.sim.render import ConnectorState, Lights
from pinsert.perception.connector import ConnectorLayout

__all__ = ["Grasp", "InsertedPin", "PlacedConnector", "Snapshot"]


@dataclass
class Grasp:
    """What the fingers hold, the truth about how it lies, and its contact state."""

    kind: str
    """``"pin"`` (production pin) or ``"led"`` (the LED pin)."""
    pin_type: str
    theta: float
    c: float
    length: float
    diameter: float
    finish: str
    phi_ref: float
    """Platform angle (axis units) at which the pin was grasped."""
    peak: float = 4.5
    drop: float = 0.6
    friction: float = 1.0
    captured_hole: int | None = None
    entry_error: float | None = None
    depth: float = 0.0
    latched: bool = False
    pressing: bool = False
    slipped: float = 0.0
    """How far the pin has been pushed back into the grasp (mm)."""
    profile: InsertionProfile | None = None
    bend_n: float = 0.0
    """A bent pin: its tip off the body's axis along the normal ``n`` of the grasp plane, mm."""
    bend_x: float = 0.0
    """A bent pin: its tip off the body's axis along ``xw``, mm."""
    bend_section: float = 0.0
    """A bent pin: the length of its bent tip section along the body's axis, mm (0: straight)."""


@dataclass(frozen=True)
class InsertedPin:
    """A pin left in a hole (its wire now rises from it)."""

    hole: int
    pin_type: str
    depth: float
    seated: bool
    entry_error: float | None
    t: float


@dataclass
class PlacedConnector:
    """The connector in the fixture: its layout and true pose."""

    layout: ConnectorLayout
    centre: npt.NDArray[np.float64]
    rotation_deg: float

    def state(self) -> ConnectorState:
        """As the renderer wants it."""
        return ConnectorState(self.layout, tuple(self.centre), self.rotation_deg)

    def holes_world(self) -> dict[int, npt.NDArray[np.float64]]:
        """Every hole's centre at the face, world mm."""
        st = self.state()
        return {h.number: st.hole_world(h.number) for h in self.layout.holes}

    def to_face(self, x: float, z: float) -> tuple[float, float]:
        """World ``(x, z)`` to face ``(u, v)``."""
        a = math.radians(self.rotation_deg)
        dx, dz = x - self.centre[0], z - self.centre[2]
        return dx * math.cos(a) + dz * math.sin(a), -dx * math.sin(a) + dz * math.cos(a)

    def covers(self, x: float, z: float) -> bool:
        """Whether world ``(x, z)`` lies over the connector's face."""
        u, v = self.to_face(x, z)
        w, d = self.layout.size
        if self.layout.shape == "circle":
            return u * u + v * v <= (w / 2) ** 2
        return abs(u) <= w / 2 and abs(v) <= d / 2


@dataclass(frozen=True)
class Snapshot:
    """The world at one frame's exposure time (what the camera saw, and the truth behind it)."""

    number: int
    t: float
    platform_centre: tuple[float, float, float]
    psi: float | None
    grasp: Grasp | None
    tip: tuple[float, float, float] | None
    connector: PlacedConnector | None
    wires: tuple[int, ...]
    lights: Lights
    exposure: float
    gain: float
    black: bool
    dropped: bool
