"""Ground truth of a simulated cell, for tests, benchmarks and run reports only.

Skills must never import this module (``tests/test_no_truth_in_skills.py`` enforces it)::

    from pinsert.hal.sim.oracle import oracle_for

    with open_cell("configs/cells/sim.yaml", seed=3) as cell:
        truth = oracle_for(cell)
        truth.tip_position()          # world mm, or None when nothing is gripped
        truth.inject({"kind": "pin_drop"})
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pinsert.base.errors import PinsertError
from pinsert.hal.interfaces import Cell
from pinsert.hal.sim.faults import Fault
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.world import Grasp, InsertedPin, PlacedConnector, Snapshot, World

__all__ = ["FrameTruth", "GraspTruth", "Oracle", "oracle_for"]


@dataclass(frozen=True)
class GraspTruth:
    """How the gripped pin truly lies (DEVELOPERS.md convention).

    Attributes:
        kind: ``"pin"`` or ``"led"``.
        pin_type: The pin type name (``"led"`` for the LED pin).
        theta: Grasp angle, deg.
        c: Offset, mm.
        length: Protrusion L, mm.
        diameter: mm.
        finish: ``silver``, ``gold`` or ``led``.
        detent_peak: This pin's detent peak force, N.
        slipped: How far it was pushed back into the grasp, mm.
    """

    kind: str
    pin_type: str
    theta: float
    c: float
    length: float
    diameter: float
    finish: str
    detent_peak: float
    slipped: float


@dataclass(frozen=True)
class FrameTruth:
    """What was true when a frame was exposed.

    Attributes:
        number: The frame number.
        t: Exposure time, s.
        tip: The pin tip (world mm) or None.
        tip_image: The tip's exact image position ``(col, row)`` or None.
        holes_image: Each hole's exact image position.
        black: The frame was blacked out by a fault.
        dropped: The frame was dropped by a fault (never delivered).
    """

    number: int
    t: float
    tip: tuple[float, float, float] | None
    tip_image: tuple[float, float] | None
    holes_image: dict[int, tuple[float, float]]
    black: bool
    dropped: bool


def _grasp_truth(g: Grasp) -> GraspTruth:
    return GraspTruth(g.kind, g.pin_type, g.theta, g.c, g.length, g.diameter, g.finish, g.peak, g.slipped)


class Oracle:
    """Read-only truth about one simulated world, plus fault injection.

    Args:
        world: The world.
    """

    def __init__(self, world: World) -> None:
        self.world = world

    @property
    def camera_model(self) -> CameraModel:
        """The exact camera the renderer uses."""
        return self.world.params.camera.model

    def now(self) -> float:
        """World time, s."""
        self.world.sync()
        return self.world.t

    # -------------------------------------------------------------- the pin
    def grasp(self) -> GraspTruth | None:
        """The true grasp (theta, c, L, ...), or None."""
        self.world.sync()
        g = self.world.grasp
        return None if g is None else _grasp_truth(g)

    def tip_position(self) -> tuple[float, float, float] | None:
        """The gripped pin's tip (LED pin's end) now, world mm."""
        self.world.sync()
        return self.world.tip_at(self.world.t)

    def platform_centre(self) -> tuple[float, float, float]:
        """The fingertip platform's centre now, world mm."""
        self.world.sync()
        return self.world.platform_centre_at(self.world.t)

    def tip_image(self) -> tuple[float, float] | None:
        """The tip's exact image position now ``(col, row)``."""
        tip = self.tip_position()
        if tip is None:
            return None
        p = self.camera_model.project(np.array([tip]))[0]
        return (float(p[0]), float(p[1]))

    def insertion_depth(self) -> float:
        """Depth of the gripped pin in its hole (0 when not in a hole), mm."""
        self.world.sync()
        g = self.world.grasp
        return g.depth if g is not None and g.captured_hole is not None else 0.0

    def captured_hole(self) -> int | None:
        """The hole the gripped pin is in, if any."""
        self.world.sync()
        g = self.world.grasp
        return None if g is None else g.captured_hole

    def lateral_error_at_entry(self) -> float | None:
        """Horizontal distance from the tip to the nearest hole when it reached the face, mm."""
        self.world.sync()
        g = self.world.grasp
        if g is not None and g.entry_error is not None:
            return g.entry_error
        if self.world.inserted:
            return self.world.inserted[-1].entry_error
        return None

    def max_force(self) -> float:
        """The largest true axial force so far, N."""
        self.world.sync()
        return self.world.max_force

    def true_force(self) -> float:
        """The true axial force at the last sample, N."""
        self.world.sync()
        return self.world.true_force

    def inserted(self) -> list[InsertedPin]:
        """Pins left in holes."""
        self.world.sync()
        return list(self.world.inserted)

    def dropped(self) -> int:
        """How many pins (or the LED pin) were dropped."""
        self.world.sync()
        return len(self.world.dropped)

    def beam_angles(self) -> tuple[float, float] | None:
        """The exact platform angles (since the grasp's zero) at which beams 1, 2 are crossed.

        Computed in closed form from the true grasp; None without a pin or for ``|c| >= R``.
        """
        g = self.grasp()
        if g is None:
            return None
        r = self.world.params.platform_radius
        if abs(g.c) >= r:
            return None
        a = math.degrees(math.acos(g.c / r))
        ref = self.world.grasp.phi_ref if self.world.grasp is not None else 0.0
        return (360.0 - a - g.theta - 180.0 + ref, 180.0 + a - g.theta - 180.0 + ref)

    # -------------------------------------------------------------- the connector
    def connector(self) -> PlacedConnector | None:
        """The connector in the fixture (layout, true centre, rotation), or None."""
        self.world.sync()
        return self.world.connector

    def holes_world(self) -> dict[int, tuple[float, float, float]]:
        """Every hole's centre at the face, world mm ({} when the fixture is empty)."""
        c = self.connector()
        if c is None:
            return {}
        return {n: (float(p[0]), float(p[1]), float(p[2])) for n, p in c.holes_world().items()}

    def holes_image(self) -> dict[int, tuple[float, float]]:
        """Every hole's exact image position ``(col, row)``."""
        holes = self.holes_world()
        if not holes:
            return {}
        nums = list(holes)
        px = self.camera_model.project(np.array([holes[n] for n in nums]))
        return {n: (float(p[0]), float(p[1])) for n, p in zip(nums, px, strict=True)}

    def reference_touch_world(self) -> tuple[float, float, float] | None:
        """The layout's reference-touch point on the true face, world mm."""
        c = self.connector()
        if c is None:
            return None
        p = c.state().to_world([c.layout.reference_touch])[0]
        return (float(p[0]), float(p[1]), float(p[2]))

    # -------------------------------------------------------------- frames
    def snapshot(self, number: int | None = None) -> Snapshot:
        """The world snapshot behind a frame (default: the newest finished frame)."""
        self.world.sync()
        k = self.world.newest_frame_number() if number is None else number
        try:
            return self.world.snapshots[k]
        except KeyError:
            raise PinsertError(f"no snapshot of frame {k} is kept") from None

    def frame_truth(self, number: int | None = None) -> FrameTruth:
        """What was true when a frame (default: the newest finished one) was exposed."""
        snap = self.snapshot(number)
        model = self.camera_model
        tip_img = None
        if snap.tip is not None:
            p = model.project(np.array([snap.tip]))[0]
            tip_img = (float(p[0]), float(p[1]))
        holes: dict[int, tuple[float, float]] = {}
        if snap.connector is not None:
            hw = snap.connector.holes_world()
            nums = list(hw)
            px = model.project(np.array([hw[n] for n in nums]))
            holes = {n: (float(q[0]), float(q[1])) for n, q in zip(nums, px, strict=True)}
        return FrameTruth(snap.number, snap.t, snap.tip, tip_img, holes, snap.black, snap.dropped)

    # -------------------------------------------------------------- faults
    def restore_physical(self, connector: str, state: dict[str, Any]) -> None:
        """Put the world back in a saved physical state, as a real cell keeps it across a restart.

        The connector ``connector`` (a type or layout file) is clamped in the fixture where
        ``state["connector"]`` says (``centre`` world mm, ``rotation_deg``), and the pins of
        ``state["pins"]`` are in their holes (``hole``, ``pin_type``, ``depth_mm``, ``seated``,
        ``entry_error_mm``, ``t``): the state :func:`pinsert.app.runstore.world_state` records;
        with the axes, the fingers (a pin held, or captured in a hole) and the random streams
        when the state has them (:meth:`World.restore_physical_state`).
        """
        self.world.restore_physical_state(state, self.world.layout(connector))

    def inject(self, fault: Fault | dict[str, Any]) -> Fault:
        """Add a fault now (a mapping as in ``backends.sim.faults``; ``start`` defaults to now)."""
        self.world.sync()
        return self.world.add_fault(fault)


def oracle_for(cell: Cell) -> Oracle:
    """The oracle of a cell opened with simulated devices.

    Raises:
        PinsertError: when the cell's robot is not simulated.
    """
    world = getattr(cell.robot, "_world", None)
    if not isinstance(world, World):
        raise PinsertError(f"cell '{cell.name}' is not simulated (its robot is a {type(cell.robot).__name__})")
    return Oracle(world)
