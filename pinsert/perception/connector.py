"""Connector layouts as data: face, holes, registration mark, reference-touch point.

A layout is the connector's datasheet: hole positions in the connector's own frame, in
millimetres. That frame lies in the connector's face (the top surface), origin at the face
centre; ``u`` and ``v`` are its axes, which with the connector at zero rotation point along
``xw`` and ``zw`` (``+v`` away from the camera). The fixture's rotation about ``yw`` and its
position are uncertain; the layout is not.

The procedure never needs millimetres-per-pixel: it uses the layout only as the shape whose
image it fits (a homography of the face plane), so ratios of lengths in it are all it uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from pinsert.base import resources, yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import OPTIONAL, Integer, ListOf, Number, Raw, Schema, Section, String, Values, Vector

SPEC = 1
"""The connector file format version this code reads."""


@dataclass(frozen=True)
class Hole:
    """One hole: its number (as on the wiring list) and centre ``(u, v)`` in mm."""

    number: int
    u: float
    v: float


@dataclass(frozen=True)
class ConnectorLayout:
    """A connector type.

    Attributes:
        name: Type name (the file's stem unless given).
        shape: ``"circle"`` or ``"rect"``.
        size: Face diameter ``(d, d)`` for a circle, ``(width_u, depth_v)`` for a rect, mm.
        height: Body height below the face, mm (how far the face stands above the fixture).
        holes: The holes, in wiring-list order of their numbers.
        hole_diameter: Hole diameter, mm.
        chamfer: Lead-in chamfer (45 degrees) width, mm.
        mark: The registration mark's centre ``(u, v)``, mm (a notch at the rim).
        mark_size: The registration mark's width and depth ``(du, dv)``, mm.
        reference_touch: Where the LED pin touches the face for the self-taught reference,
            ``(u, v)`` in mm; behind every hole (largest ``v``) so that every hole is reached
            by moving forward.
        detent_depth: Depth below the face at which a pin's detent is felt, mm.
        opening_depth: Depth below the face of the hole's narrowest opening, mm: where the back
            light comes through (the chamfer's bottom by default, deeper for a contact cavity).
        opening_diameter: Diameter of that opening, mm (the hole's by default; a contact cavity
            narrows it).
    """

    name: str
    shape: str
    size: tuple[float, float]
    height: float
    holes: tuple[Hole, ...]
    hole_diameter: float
    chamfer: float
    mark: tuple[float, float]
    mark_size: tuple[float, float]
    reference_touch: tuple[float, float]
    detent_depth: float = 8.0
    opening_depth: float = math.nan
    opening_diameter: float = math.nan

    def __post_init__(self) -> None:
        if math.isnan(self.opening_depth):
            object.__setattr__(self, "opening_depth", self.chamfer)
        if math.isnan(self.opening_diameter):
            object.__setattr__(self, "opening_diameter", self.hole_diameter)

    def hole(self, number: int) -> Hole:
        """The hole with this number; KeyError if there is none."""
        for h in self.holes:
            if h.number == number:
                return h
        raise KeyError(f"connector {self.name} has no hole {number}")

    @property
    def numbers(self) -> tuple[int, ...]:
        """All hole numbers."""
        return tuple(h.number for h in self.holes)


def _check_connector(v: Values) -> None:
    if v.spec != SPEC:
        raise ConfigError(f"unsupported connector spec {v.spec}; this pinsert reads spec {SPEC}", v.where("spec"))
    seen: set[float] = set()
    for i, (number, _, _) in enumerate(v.holes):
        if number != int(number) or number in seen:
            again = " again" if number in seen else ""
            raise ConfigError(f"hole numbers must be unique integers, got {number:g}{again}",
                              v.source["holes"].where(i))
        seen.add(number)
    if v.opening_depth is not None and v.opening_depth < v.chamfer:
        raise ConfigError(f"'opening_depth' ({v.opening_depth:g} mm) must be at least the chamfer's depth "
                          f"({v.chamfer:g} mm): the opening is at the chamfer's bottom or below",
                          v.where("opening_depth"))
    if v.opening_diameter is not None and v.opening_diameter > v.hole_diameter:
        raise ConfigError(f"'opening_diameter' ({v.opening_diameter:g} mm) must not exceed the hole's "
                          f"({v.hole_diameter:g} mm)", v.where("opening_diameter"))
    if not v.holes:
        raise ConfigError("a connector needs at least one hole", v.where("holes"))
    back = max(h[2] for h in v.holes)
    if v.reference_touch[1] <= back:
        raise ConfigError(
            f"'reference_touch' must lie behind every hole (v > {back:g}), got v = {v.reference_touch[1]:g}",
            v.where("reference_touch"),
        )


CONNECTOR = Schema(
    "connector",
    Section(
        {
            "spec": Integer(doc=f"the connector file format version ({SPEC})"),
            "name": String(OPTIONAL, doc="the type's name (default: the file's stem)"),
            "description": String("", doc="one line about the connector"),
            "shape": String(choices=("circle", "rect"), doc="the face's shape"),
            "size": Raw(type_name="number or [w, d]", unit="mm",
                        doc="circle: the face diameter; rect: [width_u, depth_v]"),
            "height": Number(10.0, gt=0.0, max=1000.0, unit="mm", doc="body height below the face"),
            "holes": ListOf(Vector(3, item=Number(min=-1000.0, max=1000.0), unit="mm",
                                   doc="[number, u, v]: the wiring-list number and the centre"),
                            min_items=2, doc="the holes (at least 2)"),
            "hole_diameter": Number(gt=0.0, max=100.0, unit="mm", doc="hole diameter"),
            "chamfer": Number(0.2, min=0.0, max=100.0, unit="mm", doc="lead-in chamfer (45 degrees) width"),
            "mark": Vector(2, unit="mm", doc="the registration mark's centre (u, v)"),
            "mark_size": Vector(2, (1.5, 1.0), item=Number(gt=0.0, max=1000.0), unit="mm",
                                doc="the registration mark's width and depth (du, dv)"),
            "reference_touch": Vector(2, unit="mm", doc="where the LED pin touches the face (u, v), behind every hole"),
            "detent_depth": Number(8.0, gt=0.0, max=1000.0, unit="mm", doc="depth below the face of a pin's detent"),
            "opening_depth": Number(OPTIONAL, min=0.0, max=100.0, unit="mm",
                                    doc="depth below the face of the narrowest opening, where the back light comes "
                                        "through (default: the chamfer's depth)"),
            "opening_diameter": Number(OPTIONAL, gt=0.0, max=100.0, unit="mm",
                                       doc="diameter of that opening (default: the hole's)"),
        },
        title="a connector",
        check=_check_connector,
    ),
    doc="A connector layout (``configs/connectors/*.yaml``): the face, the holes in the connector's own frame "
        "(``u``, ``v`` in the face, origin at its centre), the registration mark and the reference-touch point. "
        "A job or tree names it by type (the file's stem, found on the search path) or by file.",
)
"""The connector layout file format."""

_DIAMETER = Number(gt=0.0, max=10000.0)
_RECT = Vector(2, item=Number(gt=0.0, max=10000.0))


def load_connector(path: str | Path) -> ConnectorLayout:
    """Read a connector layout file (``configs/connectors/*.yaml``) through :data:`CONNECTOR`.

    Raises:
        ConfigError: with file, line and what was expected.
    """
    p = Path(path)
    d = yamlio.load_mapping(p)
    v = CONNECTOR.read(d)
    if v.shape == "circle":
        diameter = _DIAMETER.read(v.size, v.where("size"), "size (the face diameter)")
        size = (diameter, diameter)
    else:
        size = _RECT.read(v.size, v.where("size"), "size")
    holes = sorted((Hole(int(n), u, w) for n, u, w in v.holes), key=lambda h: h.number)
    return ConnectorLayout(
        name=v.name or p.stem,
        shape=v.shape,
        size=size,
        height=v.height,
        holes=tuple(holes),
        hole_diameter=v.hole_diameter,
        chamfer=v.chamfer,
        mark=v.mark,
        mark_size=v.mark_size,
        reference_touch=v.reference_touch,
        detent_depth=v.detent_depth,
        opening_depth=math.nan if v.opening_depth is None else v.opening_depth,
        opening_diameter=math.nan if v.opening_diameter is None else v.opening_diameter,
    )


def find_connector(name_or_path: str | Path, location: Location | None = None) -> ConnectorLayout:
    """The layout of a connector type or file, found on pinsert's search path.

    This is the one lookup every part of pinsert uses (skills, jobs, the simulated cell): a
    layout file's path, or a type name found as ``configs/connectors/NAME.yaml`` in the project
    folder, then ``PINSERT_PATH``, then the installed defaults (:mod:`pinsert.base.resources`).

    Raises:
        ConfigError: nothing found (the folders searched and the known types are named), or the
            file is not a valid layout.
    """
    return load_connector(resources.find("connector", name_or_path, location))
