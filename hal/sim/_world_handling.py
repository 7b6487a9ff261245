"""The world's handling layer: the gripper (grasp and release) and the stations."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

import numpy as np

from pinsert.base.errors import ConfigError
from pinsert.hal.interfaces import FixtureState, GripperState
from pinsert.hal.sim._world_contact import WorldContact
from pinsert.hal.sim._world_state import Grasp, InsertedPin, PlacedConnector
from pinsert.perception.connector import ConnectorLayout, find_connector

log = logging.getLogger(__name__)


class WorldHandling(WorldContact):
    """Fingers that grasp what lies at a station, the fixture, the feeder and the LED rest."""

    def gripper_command(self, close: bool) -> None:
        """Start closing (``True``) or opening the fingers."""
        self.sync()
        gp = self.params.gripper
        want = GripperState.CLOSED if close else GripperState.OPEN
        if self.gripper == want and self.t >= self.gripper_busy_until:
            return
        duration = gp.close_time if close else gp.open_time
        self.gripper = GripperState.MOVING
        self.gripper_busy_until = self.t + duration
        token = object()
        self._gripper_token = token

        def done() -> None:
            if self._gripper_token is not token:
                return
            self.gripper = want
            if close:
                self._grasp_here()
            else:
                self._release_here()

        self.schedule(self.t + duration, done)

    def _near(self, station: Any) -> bool:
        cx, cy, cz = self.platform_centre_at(self.t)
        d = math.dist((cx, cy, cz), station.as_tuple())
        return d <= self.params.gripper.pick_radius

    def _grasp_here(self) -> None:
        if self.grasp is not None:
            return
        st = self.params.stations
        phi = self.axes["platform"].at(self.t)[0]
        gp = self.params
        rng = self.rng
        if self.pin_waiting is not None and self._near(st.feeder):
            pt = gp.pin_types[self.pin_waiting]
            fp = gp.force
            self.grasp = Grasp(
                kind="pin",
                pin_type=pt.name,
                theta=float(rng.uniform(-30.0, 30.0)),
                c=float(rng.uniform(-3.0, 3.0)),
                length=float(rng.uniform(*pt.protrusion)),
                diameter=pt.diameter,
                finish=pt.finish,
                phi_ref=phi,
                peak=float(rng.uniform(*fp.detent_peak)),
                drop=float(rng.uniform(*fp.detent_drop)),
                friction=float(rng.uniform(*fp.friction_at_detent)),
            )
            self.pin_waiting = None
            self._bend_pin(self.grasp)
            log.debug("grasped a %s pin: %s", pt.name, self.grasp)
        elif self.led_at_rest and self._near(st.led_rest):
            lp = gp.led_pin
            self.grasp = Grasp(
                kind="led",
                pin_type="led",
                theta=float(rng.uniform(-lp.angle, lp.angle)),
                c=float(rng.uniform(-lp.offset, lp.offset)),
                length=lp.length,
                diameter=lp.diameter,
                finish="led",
                phi_ref=phi,
            )
            self.led_at_rest = False
            log.debug("grasped the LED pin: %s", self.grasp)

    def _release_here(self) -> None:
        g = self.grasp
        if g is None:
            return
        self.grasp = None
        st = self.params.stations
        if g.kind == "pin" and g.captured_hole is not None:
            self.inserted.append(InsertedPin(g.captured_hole, g.pin_type, g.depth, g.latched, g.entry_error, self.t))
            log.debug("pin left in hole %d at depth %.3f mm", g.captured_hole, g.depth)
        elif g.kind == "pin" and self._over_reject_bin():
            self.rejected.append(g)
            log.debug("a pin dropped into the reject bin (bend %.3f mm)", math.hypot(g.bend_n, g.bend_x))
        elif g.kind == "pin" and self._near(st.feeder):
            self.pin_waiting = g.pin_type
            self.returned += 1
            self._bends()["returned"] = (g.bend_n, g.bend_x, g.bend_section)  # the same pin comes back
        elif g.kind == "led" and self._near(st.led_rest):
            self.led_at_rest = True
        else:
            self.dropped.append(g)
            log.debug("%s dropped", "the LED pin" if g.kind == "led" else "a pin")
        self.true_force = 0.0

    # ------------------------------------------------------------------ bent pins
    @property
    def rejected(self) -> list[Grasp]:
        """The pins dropped into the feeder's reject bin."""
        rejected: list[Grasp] = self._bends()["rejected"]
        return rejected

    def _bends(self) -> dict[str, Any]:
        """The bent pins' own state: their random stream (apart from the world's), the count gripped."""
        state: dict[str, Any] | None = getattr(self, "_bend_state", None)
        if state is None:
            state = {"rng": np.random.default_rng([int(self.seed) & 0xFFFFFFFF, 0xBE17]), "gripped": 0,
                     "returned": None, "rejected": []}
            self._bend_state = state
        return state

    def _bend_pin(self, g: Grasp) -> None:
        """Bend a production pin just gripped: a returned pin keeps its bend; else the feeder's draw or a fault's."""
        state = self._bends()
        bp = self.params.bent_pins
        state["gripped"] += 1
        returned, state["returned"] = state["returned"], None
        bend, direction, section = 0.0, 0.0, bp.section
        if returned is not None:
            g.bend_n, g.bend_x, g.bend_section = returned
            return
        if state["gripped"] == 1:
            bend, direction = bp.first, bp.first_direction
        elif bp.rate > 0.0:
            rng = state["rng"]
            bent, amount, angle = rng.uniform(), rng.uniform(0.0, bp.max), rng.uniform(0.0, 360.0)  # always 3 draws
            if bent < bp.rate:
                bend, direction = float(amount), float(angle)
        for f in self.faults:
            if f.kind == "bent_pin" and f.active(self.t):
                bend, direction, section = f.params["bend"], f.params["direction"], f.params["section"]
        if bend == 0.0:
            return
        a = math.radians(direction)
        g.bend_n, g.bend_x, g.bend_section = bend * math.cos(a), bend * math.sin(a), section
        log.debug("the pin gripped is bent: %.3f mm at %.0f deg about its axis", bend, direction)

    def _over_reject_bin(self) -> bool:
        """Whether the fingers are over the feeder's reject bin (a pin let go there falls in)."""
        bp = self.params.bent_pins
        cx, cy, cz = self.platform_centre_at(self.t)
        feeder = self.params.stations.feeder
        bx, bz = feeder.x + bp.reject_dx, feeder.z
        return math.hypot(cx - bx, cz - bz) <= bp.reject_radius and cy >= feeder.y - 1.0

    # ------------------------------------------------------------------ stations
    def layout(self, connector: str) -> ConnectorLayout:
        """The layout of a connector type or file (:func:`pinsert.perception.connector.find_connector`)."""
        if connector not in self._layouts:
            self._layouts[connector] = find_connector(connector)
        return self._layouts[connector]

    def load_connector(self, connector: str) -> None:
        """Start placing a connector in the fixture (LOADING, then LOADED after ``load_time``)."""
        self.sync()
        layout = self.layout(connector)
        if self.fixture_state is FixtureState.LOADED and self.connector is not None and (
                self.connector.layout.name == layout.name):
            log.debug("load_connector(%s): already clamped in the fixture, kept with its pins", connector)
            return  # a resumed job: the connector stays where it is, as on a real cell
        for f in self.faults:
            if f.kind == "connector_swap" and f.active(self.t):
                other = f.params["connector"]
                if other == "mirror":
                    layout = _mirrored(layout)
                elif other != "same":
                    layout = self.layout(other)
                if f.params["pitch_scale"] != 1.0:
                    layout = _scaled(layout, f.params["pitch_scale"])
                log.debug("connector_swap fault: %s placed instead of %s", layout.name, connector)
        offset = [0.0, 0.0]
        for f in self.faults:
            if f.kind == "fixture_offset" and f.active(self.t):
                offset = [offset[0] + f.params["dx"], offset[1] + f.params["dz"]]
        if any(f.kind == "connector_missing" and f.active(self.t) for f in self.faults):
            log.debug("connector_missing fault: load_connector(%s) does nothing", connector)
            return
        self.fixture_state = FixtureState.LOADING
        self.connector = None
        self.inserted = []

        def done() -> None:
            fx = self.params.fixture
            nominal = self.params.stations.fixture
            rng = self.rng
            centre = np.array(
                [
                    nominal.x + rng.uniform(-fx.position_error, fx.position_error) + offset[0],
                    nominal.y + rng.uniform(-fx.height_error, fx.height_error),
                    nominal.z + rng.uniform(-fx.position_error, fx.position_error) + offset[1],
                ]
            )
            rot = float(rng.uniform(-fx.rotation_error, fx.rotation_error))
            self.connector = PlacedConnector(layout, centre, rot)
            self.fixture_state = FixtureState.LOADED
            log.debug("connector %s placed at %s, rotation %.2f deg", layout.name, centre, rot)

        self.schedule(self.t + self.params.fixture.load_time, done)

    def present_pin(self, pin_type: str) -> None:
        """Ask the feeder for a pin of ``pin_type`` (ready after ``feed_time``)."""
        self.sync()
        if pin_type not in self.params.pin_types:
            raise ConfigError(
                f"unknown pin type '{pin_type}'; the simulated feeder has: {', '.join(sorted(self.params.pin_types))}"
            )
        if self.pin_waiting is not None or self.pin_requested:
            return
        self.pin_requested = True

        def done() -> None:
            self.pin_requested = False
            self.pin_waiting = pin_type

        self.schedule(self.t + self.params.feed_time, done)


def _mirrored(layout: ConnectorLayout) -> ConnectorLayout:
    """The layout mirrored left to right (``u -> -u``): the same numbers on the mirror-image holes."""
    return dataclasses.replace(
        layout,
        name=f"{layout.name} (mirrored)",
        holes=tuple(dataclasses.replace(h, u=-h.u) for h in layout.holes),
        mark=(-layout.mark[0], layout.mark[1]),
        reference_touch=(-layout.reference_touch[0], layout.reference_touch[1]),
    )


def _scaled(layout: ConnectorLayout, k: float) -> ConnectorLayout:
    """The layout with its holes and mark ``k`` times as far from the face centre (another pitch)."""
    return dataclasses.replace(
        layout,
        name=f"{layout.name} (pitch x{k:g})",
        holes=tuple(dataclasses.replace(h, u=k * h.u, v=k * h.v) for h in layout.holes),
        mark=(k * layout.mark[0], k * layout.mark[1]),
    )
