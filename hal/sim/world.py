"""The simulated cell's world: axes, gripper, pins, connector, force, lights, camera frames.

A :class:`World` is headless: the HAL device adapters (:mod:`pinsert.hal.sim.devices`) and
the protocol emulators (GRBL, CAN) drive it through the same small API — axis commands by
name (``robot.x``, ``robot.y``, ``robot.z``, ``wrist.x``, ``wrist.z``, ``platform``), the
gripper, lights, stations, and :meth:`World.advance_to` (or a :class:`~pinsert.base.clock.SimClock`
it is attached to). Ground truth leaves it only through :mod:`pinsert.hal.sim.oracle`.

Physics stepping. Axis motion is analytic (:class:`~pinsert.hal.sim.physics.AxisSim`), so
positions are exact at any time. The force sensors are sampled on a fixed grid (the ``step``,
1 ms); while the pin tip is provably clear of every surface the samples are produced in bulk
(noise only), otherwise the contact model is evaluated at every sample. Commands, the gripper,
stations and faults are timed events. Camera frames are snapshots of the world at each frame's
exposure time; they are rendered only when a device asks for them.

Randomness. One :class:`numpy.random.SeedSequence` from the run's seed spawns independent
generators for the world (fixture pose, grasps, pin force profiles), each force sensor's noise
and the camera noise, so rendering frames lazily never changes the physics and the same seed
gives the same run.

Conventions (DEVELOPERS.md): the robot's position is the platform centre with both wrist
axes at zero; the platform centre is ``robot + (wrist.x, 0, wrist.z)``. The pin lies in the
plane ``(z, y)`` at direction ``psi = 180 + theta + phi`` (``phi`` = platform angle since the
grasp); ``tip = centre + c n + L d`` with ``d = (cos psi, sin psi)``, ``n = (-sin psi, cos psi)``
in ``(z, y)``. The connector's face frame is that of :class:`~pinsert.hal.sim.render.ConnectorState`.

Lateral constraint: a pin captured in a hole is not constrained sideways by the model; the
lateral error at entry is recorded (the oracle reports it) and wrist moves while inserted are
the skills' responsibility.

Layout. :class:`World` is built in layers, one concern per module, each a base of the next:
``_world_clock`` (shared state, timed events, clock), ``_world_motion`` (axes, platform and
beams, geometry), ``_world_camera`` (lights, frame snapshots), ``_world_faults`` (injected
faults), ``_world_contact`` (the force model and physics stepping), ``_world_handling``
(gripper and stations); the records (:class:`Grasp`, :class:`Snapshot`, ...) are in
``_world_state`` and the gauges' sample streams in ``_world_gauges``. Import them from here.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.hal.interfaces import FixtureState, GripperState
from pinsert.hal.sim._world_clock import AXIS_NAMES
from pinsert.hal.sim._world_gauges import ForceChannel
from pinsert.hal.sim._world_handling import WorldHandling
from pinsert.hal.sim._world_state import Grasp, InsertedPin, PlacedConnector, Snapshot
from pinsert.hal.sim.faults import parse_faults
from pinsert.hal.sim.params import SimParams
from pinsert.hal.sim.physics import AxisSim, InsertionProfile
from pinsert.hal.sim.render import Lights

__all__ = ["AXIS_NAMES", "ForceChannel", "Grasp", "InsertedPin", "PlacedConnector", "Snapshot", "World"]


class World(WorldHandling):
    """The simulated cell's physical state and its evolution.

    Args:
        params: Every number of the cell.
        seed: The run's seed.
        clock: A :class:`~pinsert.base.clock.SimClock` to follow (optional; see :meth:`attach`).
    """

    def __init__(self, params: SimParams, seed: int = 0, clock: Any = None) -> None:
        self.params = params
        self.seed = seed
        seq = np.random.SeedSequence(seed)
        world_seq, f1_seq, f2_seq, cam_seq = seq.spawn(4)
        self.rng = np.random.default_rng(world_seq)
        self.camera_noise_seed = int(cam_seq.generate_state(1)[0])
        self.t = 0.0
        self._n = 0  # index of the last force sample (time n * step)
        self._events = []
        self._seq = itertools.count()
        self.clock = None
        self.closed = False
        self._init_axes(params)
        self._init_handling()
        self._init_optics(params)
        self._init_force(params, f1_seq, f2_seq)
        self.faults = []
        for fault in parse_faults(params.faults):
            self.add_fault(fault)

        self._snapshot(0, 0.0)
        if clock is not None:
            self.attach(clock)

    def _init_axes(self, params: SimParams) -> None:
        """Every axis at rest; the robot at the fixture, at the safe height."""
        self.axis_params = {
            "robot.x": params.robot["x"],
            "robot.y": params.robot["y"],
            "robot.z": params.robot["z"],
            "wrist.x": params.wrist["x"],
            "wrist.z": params.wrist["z"],
            "platform": params.platform,
        }
        home = params.stations
        start = {
            "robot.x": home.fixture.x,
            "robot.y": home.safe_height,
            "robot.z": home.fixture.z,
        }
        self.axes = {}
        for name, ap in self.axis_params.items():
            x0 = start.get(name, 0.0)
            x0 = min(max(x0, ap.limits[0]), ap.limits[1])
            self.axes[name] = AxisSim(name, ap.max_speed, ap.accel, ap.limits, x=x0)

    def _init_handling(self) -> None:
        """Open, empty fingers; an empty fixture; the LED pin at rest; beams disarmed."""
        self.gripper = GripperState.OPEN
        self.gripper_busy_until = -math.inf
        self._gripper_token = None
        self.grasp = None
        self.dropped = []
        self.returned = 0

        # Stations
        self.connector = None
        self.fixture_state = FixtureState.EMPTY
        self.inserted = []
        self.pin_waiting = None
        self.pin_requested = False
        self.led_at_rest = True
        self._layouts = {}

        # Beams
        self.beams_armed = False
        self.beam_start = 0.0
        self.beam_hits = [None, None]

    def _init_optics(self, params: SimParams) -> None:
        """The lights and the camera's settings as configured; no frames kept yet."""
        lp = params.lights
        self.lights = Lights(
            front_on=lp.front_on,
            front_level=lp.front_level,
            front_elevation_deg=lp.front_elevation,
            front_azimuth_deg=lp.front_azimuth,
            back_on=lp.back_on,
            back_level=lp.back_level,
        )
        self.light_failed = {"front": False, "back": False}
        self.exposure = params.camera.exposure
        self.gain = params.camera.gain
        self.snapshots = {}
        self._keep_snapshots = 64

    def _init_force(self, params: SimParams, f1_seq: np.random.SeedSequence, f2_seq: np.random.SeedSequence) -> None:
        """The two gauges (each offset drawn from the world's generator, noise from its own)."""
        fp = params.force
        cap = max(int(fp.history * fp.sample_rate), 16)
        self.forces = [
            ForceChannel(cap, fp.noise, float(self.rng.normal(0.0, fp.offset)) if fp.offset > 0 else 0.0,
                         np.random.default_rng(s))
            for s in (f1_seq, f2_seq)
        ]
        self.true_force = 0.0
        self.max_force = 0.0
        self.force_log_t = []

    # ------------------------------------------------------------------ saved state
    def physical_state(self) -> dict[str, Any]:
        """What a real cell keeps across a crash, and the random streams: JSON-ready (truth).

        The axes' positions now, the fingers and what they hold (with its contact state: a pin
        captured in a hole, its depth), the connector's layout and pose, the pins left in holes,
        the feeder and the LED rest, and the state of the world's and the gauges' random
        generators (so that a resumed simulated run is the same run for the same records).
        :meth:`restore_physical_state` puts it back.
        """
        self.sync()
        g = self.grasp
        conn = self.connector
        return {
            "t": self.t,
            "axes": {name: float(ax.at(self.t)[0]) for name, ax in self.axes.items()},
            "gripper": self.gripper.value,
            "grasp": None if g is None else {f.name: getattr(g, f.name) for f in dataclasses.fields(g)
                                             if f.name != "profile"},
            "connector": None if conn is None else {"layout": conn.layout.name,
                                                    "centre": [float(x) for x in conn.centre],
                                                    "rotation_deg": float(conn.rotation_deg)},
            "fixture": self.fixture_state.value,
            "pins": [{"hole": p.hole, "pin_type": p.pin_type, "depth_mm": p.depth, "seated": p.seated,
                      "entry_error_mm": p.entry_error, "t": p.t} for p in self.inserted],
            "stations": {"pin_waiting": self.pin_waiting, "led_at_rest": self.led_at_rest,
                         "returned": self.returned, "dropped": len(self.dropped)},
            "rng": {"world": self.rng.bit_generator.state,
                    "gauges": [ch.rng.bit_generator.state for ch in self.forces]},
        }

    def restore_physical_state(self, state: dict[str, Any], layout: Any) -> None:
        """Put back a state of :meth:`physical_state`, as a real cell keeps it across a restart.

        Args:
            state: The saved state (older records without ``axes``, ``grasp`` or ``rng`` restore
                what they have: the connector and the pins).
            layout: The connector's layout (the saved state names it only).
        """
        self.sync()
        for name, x in (state.get("axes") or {}).items():
            ax = self.axes.get(name)
            if ax is not None:
                ax.x = ax.target = min(max(float(x), ax.limits[0]), ax.limits[1])
                ax.phases = []
        c = state.get("connector")
        if c is not None:
            self.connector = PlacedConnector(layout, np.array(c["centre"], dtype=float), float(c["rotation_deg"]))
            self.fixture_state = FixtureState.LOADED
        self.inserted = [InsertedPin(int(p["hole"]), str(p["pin_type"]), float(p["depth_mm"]), bool(p["seated"]),
                                     p["entry_error_mm"], float(p["t"])) for p in state.get("pins", [])]
        g = state.get("grasp")
        if isinstance(g, dict) and "phi_ref" in g:
            known = {f.name for f in dataclasses.fields(Grasp)} - {"profile"}
            self.grasp = Grasp(**{k: v for k, v in g.items() if k in known})
            if self.grasp.captured_hole is not None and self.connector is not None:
                self.grasp.profile = self._profile_for(self.grasp)  # the pin is still in its hole
            else:
                self.grasp.captured_hole = None
            self.gripper = GripperState.CLOSED
            if self.grasp.kind == "led":
                self.led_at_rest = False
        st = state.get("stations") or {}
        if "pin_waiting" in st:
            self.pin_waiting = st["pin_waiting"]
            self.led_at_rest = bool(st.get("led_at_rest", True)) and not (self.grasp and self.grasp.kind == "led")
            self.returned = int(st.get("returned", 0))
        rng = state.get("rng")
        if isinstance(rng, dict):
            self.rng.bit_generator.state = rng["world"]
            for ch, s in zip(self.forces, rng.get("gauges", []), strict=False):
                ch.rng.bit_generator.state = s
                ch._pos = ch._block.size  # the next samples come from the restored stream

    def _profile_for(self, g: Grasp) -> InsertionProfile:
        """The insertion force profile of a pin captured in the connector's hole (as at its capture)."""
        fp = self.params.force
        assert self.connector is not None
        detent = self.connector.layout.detent_depth
        return InsertionProfile(detent_depth=detent, peak=g.peak, drop=g.drop, friction=g.friction,
                                rise_width=min(fp.rise_width, detent), drop_width=fp.drop_width,
                                hard_stop=fp.hard_stop, hard_stiffness=fp.hard_stiffness)

    @classmethod
    def from_cell_config(
        cls, path: str | Path, seed: int = 0, overrides: dict[str, Any] | None = None, clock: Any = None
    ) -> World:
        """Build a headless world from a cell config's ``backends: sim:`` (for emulators, benchmarks).

        Raises:
            ConfigError: the config is wrong (file:line).
        """
        from pinsert.base import yamlio
        from pinsert.hal.cellconfig import read_cell_config
        from pinsert.hal.sim.params import parse_sim_params, to_locdict

        p = Path(path)
        config = read_cell_config(p)
        backends = yamlio.get(config, "backends", yamlio.LocDict, None)
        section = backends.get("sim") if backends is not None else None
        if section is None:
            section = to_locdict({}, config.where())
        params = parse_sim_params(config, section, p, overrides)
        return cls(params, seed=seed, clock=clock)

