"""The world's fault layer: injected faults scheduled, fired and ended (:mod:`~pinsert.hal.sim.faults`)."""

from __future__ import annotations

import logging
import math
from typing import Any

from pinsert.hal.sim._world_camera import WorldCamera
from pinsert.hal.sim.faults import Fault, parse_fault

log = logging.getLogger(__name__)


class WorldFaults(WorldCamera):
    """Faults at a time, or when the force first reaches a level; each fires once."""

    def add_fault(self, fault: Fault | dict[str, Any]) -> Fault:
        """Add a fault (a :class:`Fault` or a mapping as in the config) and schedule it.

        A mapping without ``start`` starts now.
        """
        if not isinstance(fault, Fault):
            has_start = "start" in fault
            fault = parse_fault(fault)
            if not has_start:
                fault.start = self.t
        self.faults.append(fault)
        if fault.on_force is None:
            self.schedule(fault.start, lambda: self._fire(fault))
        if math.isfinite(fault.end):
            self.schedule(fault.end, lambda: self._end(fault))
        return fault

    def _fire(self, fault: Fault) -> None:
        if fault.fired:
            return
        fault.fired = True
        k, p = fault.kind, fault.params
        log.info("fault %s starts at %.4f s %s", k, self.t, p)
        if k == "light_failure":
            self.light_failed[p["light"]] = True
        elif k == "force_stuck":
            ch = self.forces[p["sensor"] - 1]
            last = ch.last_raw()
            ch.stuck = p.get("value", last[1] if last else ch.offset)
        elif k == "force_noisy":
            self.forces[p["sensor"] - 1].extra_noise = p["noise"]
        elif k == "force_silent":
            self.forces[p["sensor"] - 1].silent = True
        elif k == "axis_stall":
            ax = self.axes[p["axis"]]
            ax.freeze(self.t)
            ax.faulted = True
        elif k == "pin_slip":
            g = self.grasp
            if g is not None:
                g.c += p["offset"]
                g.theta += p["angle"]
                g.length += p["protrusion"]
        elif k == "pin_drop":
            g = self.grasp
            if g is not None:
                self.grasp = None
                self.dropped.append(g)
                self.true_force = 0.0

    def _end(self, fault: Fault) -> None:
        k, p = fault.kind, fault.params
        if k == "light_failure":
            self.light_failed[p["light"]] = False
        elif k == "force_stuck":
            self.forces[p["sensor"] - 1].stuck = None
        elif k == "force_noisy":
            self.forces[p["sensor"] - 1].extra_noise = 0.0
        elif k == "force_silent":
            self.forces[p["sensor"] - 1].silent = False

    def _force_faults(self, force: float, t: float) -> None:
        for fault in self.faults:
            if fault.on_force is not None and not fault.fired and force >= fault.on_force and t >= fault.start:
                self._fire(fault)
