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

from dataclasses import dataclass
from pathlib import Path

from pinsert.base import resources, yamlio
from pinsert.base.errors import ConfigError, Location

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


def load_connector(path: str | Path) -> ConnectorLayout:
    """Read a connector layout file (``configs/connectors/*.yaml``).

    Raises:
        ConfigError: with file, line and what was expected.
    """
    p = Path(path)
    d = yamlio.load_mapping(p)
    yamlio.check_keys(
        d,
        ["spec", "name", "shape", "size", "height", "holes", "hole_diameter", "chamfer", "mark",
         "mark_size", "reference_touch", "detent_depth", "description"],
        "a connector",
    )
    spec = yamlio.get(d, "spec", int)
    if spec != SPEC:
        raise ConfigError(f"unsupported connector spec {spec}; this pinsert reads spec {SPEC}", d.where("spec"))
    shape = yamlio.get(d, "shape", str)
    if shape not in ("circle", "rect"):
        raise ConfigError(f"'shape' must be 'circle' or 'rect', got '{shape}'", d.where("shape"))
    if shape == "circle":
        diameter = yamlio.get(d, "size", float, what="size (the face diameter)")
        size = (diameter, diameter)
    else:
        size = yamlio.get_vector(d, "size", 2)  # type: ignore[assignment]
    raw_holes = yamlio.get(d, "holes", yamlio.LocList)
    holes: list[Hole] = []
    seen: set[int] = set()
    for i, item in enumerate(raw_holes):
        where = raw_holes.where(i)
        if not isinstance(item, list) or len(item) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in item
        ):
            raise ConfigError(f"each hole must be [number, u, v] (mm), got {item!r}", where)
        number = item[0]
        if not isinstance(number, int) or number in seen:
            raise ConfigError(f"hole numbers must be unique integers, got {number!r} again", where)
        seen.add(number)
        holes.append(Hole(number, float(item[1]), float(item[2])))
    if len(holes) < 2:
        raise ConfigError("a connector needs at least 2 holes", d.where("holes"))
    holes.sort(key=lambda h: h.number)
    layout = ConnectorLayout(
        name=yamlio.get(d, "name", str, p.stem),
        shape=shape,
        size=size,
        height=yamlio.get(d, "height", float, 10.0),
        holes=tuple(holes),
        hole_diameter=yamlio.get(d, "hole_diameter", float),
        chamfer=yamlio.get(d, "chamfer", float, 0.2),
        mark=yamlio.get_vector(d, "mark", 2),  # type: ignore[arg-type]
        mark_size=yamlio.get_vector(d, "mark_size", 2, (1.5, 1.0)),  # type: ignore[arg-type]
        reference_touch=yamlio.get_vector(d, "reference_touch", 2),  # type: ignore[arg-type]
        detent_depth=yamlio.get(d, "detent_depth", float, 8.0),
    )
    back = max(h.v for h in layout.holes)
    if layout.reference_touch[1] <= back:
        raise ConfigError(
            f"'reference_touch' must lie behind every hole (v > {back}), got v = {layout.reference_touch[1]}",
            d.where("reference_touch"),
        )
    return layout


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
