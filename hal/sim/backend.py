"""The ``sim://`` backend: every device of the cell over one simulated world.

A cell config names simulated devices as ``sim://ROLE`` (``sim://robot``, ``sim://force1``,
...; the target may be left out, ``sim://``). All of them share one
:class:`~pinsert.hal.sim.world.World`, built from ``backends: sim:`` of the config (see
``configs/cells/sim.yaml``) and the run's seed, and stepped by the cell's clock.
"""

from __future__ import annotations

import logging

from pinsert.base.errors import ConfigError
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext
from pinsert.hal.interfaces import Device
from pinsert.hal.sim.devices import (
    SimCamera,
    SimForceSensor,
    SimGripper,
    SimLight,
    SimPlatform,
    SimRobot,
    SimStations,
    SimWrist,
)
from pinsert.hal.sim.params import parse_sim_params
from pinsert.hal.sim.world import World

log = logging.getLogger(__name__)

__all__ = ["SimBackend"]

_ROLES = (
    "robot", "wrist", "platform", "gripper", "force1", "force2", "front_light", "back_light", "camera", "stations",
)


class SimBackend(Backend):
    """Opens simulated devices; one world per cell.

    Args:
        ctx: The opening context (config, clock, seed, ``backends.sim`` options, overrides).

    Raises:
        ConfigError: a bad ``backends.sim`` section (file:line and what was expected).
    """

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)
        self.params = parse_sim_params(ctx.config, ctx.options, ctx.path, ctx.overrides)
        self.world = World(self.params, seed=ctx.seed)
        self.world.attach(ctx.clock)
        self.devices: dict[str, Device] = {}
        log.debug("simulated world opened (seed %d)", ctx.seed)

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open the simulated device for ``role``; ``url`` must be ``sim://ROLE`` or ``sim://``."""
        target = url.target.strip("/")
        if target and target != role:
            hint = f"sim://{role}"
            if target in _ROLES:
                raise url.error(f"'sim://{target}' cannot serve the '{role}' role; use {hint}")
            raise url.error(f"unknown simulated device '{target}'; use {hint}")
        if url.query:
            raise url.error(f"simulated devices take no options, got {', '.join(sorted(url.query))}")
        if role in self.devices:
            raise ConfigError(f"the '{role}' role is opened twice", url.location)
        w = self.world
        device: Device
        if role == "robot":
            device = SimRobot(w)
        elif role == "wrist":
            device = SimWrist(w)
        elif role == "platform":
            device = SimPlatform(w)
        elif role == "gripper":
            device = SimGripper(w)
        elif role in ("force1", "force2"):
            device = SimForceSensor(w, int(role[-1]))
        elif role in ("front_light", "back_light"):
            device = SimLight(w, role.split("_")[0])
        elif role == "camera":
            device = SimCamera(w)
        elif role == "stations":
            device = SimStations(w)
        else:
            raise url.error(f"the simulated cell has no '{role}' device")
        self.devices[role] = device
        return device

    def close(self) -> None:
        """Detach the world from the clock (safe twice)."""
        self.world.close()
