"""The simulated world's state declarations and its time: timed events and clock following.

:class:`WorldClock` is the root of :class:`~pinsert.hal.sim.world.World`'s layers (motion,
camera, faults, contact, handling; one module each). It declares every attribute the layers
share (:class:`~pinsert.hal.sim.world.World` sets them) and steps time: :meth:`advance_to`
runs the physics in segments (:meth:`_run`, the contact layer's) and the timed events in
time order.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pinsert.hal.interfaces import FixtureState, GripperState
from pinsert.hal.sim._world_gauges import ForceChannel
from pinsert.hal.sim._world_state import Grasp, InsertedPin, PlacedConnector, Snapshot
from pinsert.hal.sim.faults import Fault
from pinsert.hal.sim.params import AxisParams, SimParams
from pinsert.hal.sim.physics import AxisSim
from pinsert.hal.sim.render import Lights
from pinsert.perception.connector import ConnectorLayout

AXIS_NAMES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")
"""Every axis of the world, by name."""

_QUIET_CHUNK = 0.05
"""Longest stretch of samples produced in bulk before the contact test is repeated, s."""


class WorldClock:
    """The world's shared state (declared here, set by ``World.__init__``) and its time."""

    params: SimParams
    seed: int
    rng: np.random.Generator
    camera_noise_seed: int
    t: float
    _n: int
    """Index of the last force sample (time ``n * step``)."""
    _events: list[tuple[float, int, Callable[[], None]]]
    _seq: itertools.count[int]
    clock: Any
    closed: bool
    axis_params: dict[str, AxisParams]
    axes: dict[str, AxisSim]
    gripper: GripperState
    gripper_busy_until: float
    _gripper_token: object | None
    grasp: Grasp | None
    dropped: list[Grasp]
    returned: int
    connector: PlacedConnector | None
    fixture_state: FixtureState
    inserted: list[InsertedPin]
    pin_waiting: str | None
    pin_requested: bool
    led_at_rest: bool
    _layouts: dict[str, ConnectorLayout]
    beams_armed: bool
    beam_start: float
    beam_hits: list[float | None]
    lights: Lights
    light_failed: dict[str, bool]
    exposure: float
    gain: float
    snapshots: dict[int, Snapshot]
    _keep_snapshots: int
    forces: list[ForceChannel]
    true_force: float
    max_force: float
    force_log_t: list[float]
    faults: list[Fault]

    def _run(self, t_a: float, t_b: float) -> None:
        """Produce the samples and frames in ``(t_a, t_b]`` (the contact layer's)."""
        raise NotImplementedError

    def attach(self, clock: Any) -> None:
        """Follow ``clock``: step the physics whenever it advances."""
        self.clock = clock
        self.advance_to(clock.now())
        if hasattr(clock, "on_advance"):
            clock.on_advance(self.advance_to)

    def close(self) -> None:
        """Stop following the clock (the cell closed); safe twice."""
        self.closed = True
        self.clock = None

    def now(self) -> float:
        """The world's time (the clock's, when attached)."""
        return self.t

    def sync(self) -> None:
        """Catch up with the attached clock (a wall clock never calls back)."""
        if self.clock is not None:
            t = self.clock.now()
            if t > self.t:
                self.advance_to(t)

    def schedule(self, t: float, fn: Callable[[], None]) -> None:
        """Run ``fn`` when the world reaches time ``t`` (at once if ``t`` is not ahead)."""
        if t <= self.t:
            fn()
            return
        heapq.heappush(self._events, (t, next(self._seq), fn))

    def advance_to(self, t: float) -> None:
        """Step the world to time ``t``: samples, frames and timed events, in time order."""
        if self.closed:
            return
        while self.t < t:
            t_ev = self._events[0][0] if self._events else math.inf
            seg_end = min(t, t_ev, self.t + _QUIET_CHUNK)
            self._run(self.t, seg_end)
            self.t = seg_end
            while self._events and self._events[0][0] <= self.t:
                _, _, fn = heapq.heappop(self._events)
                fn()
        while self._events and self._events[0][0] <= self.t:
            _, _, fn = heapq.heappop(self._events)
            fn()

    step = advance_to
