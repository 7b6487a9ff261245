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
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import ConfigError, DeviceFault, HalError, SafetyStop
from pinsert.hal.interfaces import BeamEvents, FixtureState, GripperState, MotionState
from pinsert.hal.sim.faults import Fault, parse_fault, parse_faults
from pinsert.hal.sim.params import AxisParams, SimParams
from pinsert.hal.sim.physics import (
    AxisSim,
    InsertionProfile,
    capture_threshold,
    crossings_between,
    plan_coordinated,
)
from pinsert.hal.sim.render import (
    ConnectorState,
    Fingertips,
    LedPinState,
    Lights,
    PinState,
    Scene,
)
from pinsert.perception.connector import ConnectorLayout, find_connector

log = logging.getLogger(__name__)

AXIS_NAMES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")
"""Every axis of the world, by name."""

_QUIET_CHUNK = 0.05
"""Longest stretch of samples produced in bulk before the contact test is repeated, s."""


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


class _NoiseStream:
    """Standard normals drawn in fixed blocks, so the sequence never depends on chunking."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.block = np.empty(0)
        self.pos = 0

    def one(self) -> float:
        if self.pos >= self.block.size:
            self.block = self.rng.standard_normal(4096)
            self.pos = 0
        v = float(self.block[self.pos])
        self.pos += 1
        return v

    def take(self, n: int) -> npt.NDArray[np.float64]:
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self.pos >= self.block.size:
                self.block = self.rng.standard_normal(4096)
                self.pos = 0
            k = min(n - filled, self.block.size - self.pos)
            out[filled : filled + k] = self.block[self.pos : self.pos + k]
            self.pos += k
            filled += k
        return out


class ForceChannel:
    """One fingertip gauge's sample stream: a ring buffer of ``(t, raw reading)``.

    Args:
        capacity: Samples kept.
        noise: Standard deviation of the reading noise, N.
        offset: The gauge's fixed offset, N.
        rng: Its own generator (noise).
    """

    def __init__(self, capacity: int, noise: float, offset: float, rng: np.random.Generator) -> None:
        self.t = np.zeros(capacity)
        self.f = np.zeros(capacity)
        self.count = 0
        self.noise = noise
        self.offset = offset
        self.rng = rng
        self.tare_value = 0.0
        self.stuck: float | None = None
        self.extra_noise = 0.0
        self.silent = False
        self._block = np.empty(0)
        self._pos = 0
        self._extra = _NoiseStream(np.random.default_rng(int(rng.integers(2**62))))

    def _normals(self, n: int) -> npt.NDArray[np.float64]:
        # Drawn in fixed blocks so that the noise does not depend on how time is chunked.
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self._pos >= self._block.size:
                self._block = self.rng.standard_normal(4096)
                self._pos = 0
            take = min(n - filled, self._block.size - self._pos)
            out[filled : filled + take] = self._block[self._pos : self._pos + take]
            self._pos += take
            filled += take
        return out

    def push(self, times: npt.NDArray[np.float64], half_force: npt.NDArray[np.float64]) -> None:
        """Record samples of the true force on this gauge."""
        n = times.size
        if n == 0:
            return
        noise = self._normals(n) * self.noise
        if self.extra_noise > 0:
            noise = noise + self._extra.take(n) * self.extra_noise
        raw = half_force + self.offset + noise
        if self.stuck is not None:
            raw = np.full(n, self.stuck)
        if self.silent:
            return
        cap = self.t.size
        if n >= cap:
            times, raw = times[-cap:], raw[-cap:]
            n = cap
        i = self.count % cap
        first = min(n, cap - i)
        self.t[i : i + first] = times[:first]
        self.f[i : i + first] = raw[:first]
        if first < n:
            self.t[: n - first] = times[first:]
            self.f[: n - first] = raw[first:]
        self.count += n

    def _normal(self) -> float:
        if self._pos >= self._block.size:
            self._block = self.rng.standard_normal(4096)
            self._pos = 0
        v = float(self._block[self._pos])
        self._pos += 1
        return v

    def push_one(self, t: float, half_force: float) -> None:
        """Record one sample (the runner's 1 kHz tick: no arrays)."""
        noise = self._normal() * self.noise
        if self.extra_noise > 0:
            noise += self._extra.one() * self.extra_noise
        raw = half_force + self.offset + noise if self.stuck is None else self.stuck
        if self.silent:
            return
        i = self.count % self.t.size
        self.t[i] = t
        self.f[i] = raw
        self.count += 1

    def last_raw(self) -> tuple[float, float] | None:
        """The newest ``(t, raw)``, or None."""
        if self.count == 0:
            return None
        i = (self.count - 1) % self.t.size
        return float(self.t[i]), float(self.f[i])

    def recent(self, since: float) -> npt.NDArray[np.float64]:
        """``(n, 2)`` of ``(t, reading - tare)`` with ``t > since``, oldest first."""
        cap = self.t.size
        n = min(self.count, cap)
        if n == 0:
            return np.zeros((0, 2))
        end = self.count % cap
        idx = (np.arange(end - n, end)) % cap
        t = self.t[idx]
        keep = t > since
        return np.stack([t[keep], self.f[idx][keep] - self.tare_value], axis=1)


class World:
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
        self._events: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self.clock: Any = None
        self.closed = False

        self.axis_params: dict[str, AxisParams] = {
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
        self.axes: dict[str, AxisSim] = {}
        for name, ap in self.axis_params.items():
            x0 = start.get(name, 0.0)
            x0 = min(max(x0, ap.limits[0]), ap.limits[1])
            self.axes[name] = AxisSim(name, ap.max_speed, ap.accel, ap.limits, x=x0)

        # Gripper
        self.gripper = GripperState.OPEN
        self.gripper_busy_until = -math.inf
        self._gripper_token: object | None = None
        self.grasp: Grasp | None = None
        self.dropped: list[Grasp] = []
        self.returned = 0

        # Stations
        self.connector: PlacedConnector | None = None
        self.fixture_state = FixtureState.EMPTY
        self.inserted: list[InsertedPin] = []
        self.pin_waiting: str | None = None
        self.pin_requested = False
        self.led_at_rest = True
        self._layouts: dict[str, ConnectorLayout] = {}

        # Beams
        self.beams_armed = False
        self.beam_start = 0.0
        self.beam_hits: list[float | None] = [None, None]

        # Lights and camera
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
        self.snapshots: dict[int, Snapshot] = {}
        self._keep_snapshots = 64

        # Force
        fp = params.force
        cap = max(int(fp.history * fp.sample_rate), 16)
        self.forces = [
            ForceChannel(cap, fp.noise, float(self.rng.normal(0.0, fp.offset)) if fp.offset > 0 else 0.0,
                         np.random.default_rng(s))
            for s in (f1_seq, f2_seq)
        ]
        self.true_force = 0.0
        self.max_force = 0.0
        self.force_log_t: list[float] = []

        # Faults
        self.faults: list[Fault] = []
        for fault in parse_faults(params.faults):
            self.add_fault(fault)

        self._snapshot(0, 0.0)
        if clock is not None:
            self.attach(clock)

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

    # ------------------------------------------------------------------ time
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

    # ------------------------------------------------------------------ axes
    def axis(self, name: str) -> AxisSim:
        """The axis by name."""
        try:
            return self.axes[name]
        except KeyError:
            raise HalError(name, f"no such axis; the world has {', '.join(AXIS_NAMES)}") from None

    def axis_reading(self, name: str) -> tuple[float, float, MotionState]:
        """Position, velocity and state of an axis now."""
        ax = self.axis(name)
        x, v = ax.at(self.t)
        return x, v, ax.state_at(self.t)

    def _check_command(self, name: str, target: float | None = None) -> AxisSim:
        ax = self.axis(name)
        if ax.faulted:
            raise DeviceFault(name, "axis is in FAULT (stalled); reset() it before moving")
        if target is not None:
            lo, hi = ax.limits
            if not math.isfinite(target) or not lo <= target <= hi:
                raise SafetyStop(name, f"target {target:.3f} is outside the soft limits [{lo}, {hi}]")
        return ax

    def _speed(self, name: str, speed: float | None) -> float:
        ax = self.axes[name]
        if speed is None:
            return ax.max_speed
        if not math.isfinite(speed) or speed <= 0:
            raise HalError(name, f"speed must be a positive number, got {speed}")
        return min(speed, ax.max_speed)

    def _later(self, name: str, latency: float, fn: Callable[[AxisSim, float], None]) -> None:
        ax = self.axes[name]
        ax.pending += 1
        t_apply = self.t + latency

        def apply() -> None:
            ax.pending -= 1
            if ax.faulted:
                return
            fn(ax, t_apply)

        self.schedule(t_apply, apply)

    def command_move(self, name: str, target: float, speed: float | None = None) -> None:
        """Start moving axis ``name`` to ``target`` (after its command latency)."""
        self.sync()
        self._check_command(name, target)
        v = self._speed(name, speed)
        self._later(name, self.axis_params[name].command_latency, lambda ax, t: ax.apply_move(t, target, v))

    def command_jog(self, name: str, velocity: float) -> None:
        """Start moving axis ``name`` at ``velocity`` until stopped or at a soft limit."""
        self.sync()
        self._check_command(name)
        if not math.isfinite(velocity):
            raise HalError(name, f"jog velocity must be a number, got {velocity}")
        ax = self.axes[name]
        vel = math.copysign(min(abs(velocity), ax.max_speed), velocity)
        self._later(name, self.axis_params[name].command_latency, lambda a, t: a.apply_jog(t, vel))

    def command_stop(self, name: str) -> None:
        """Stop axis ``name`` (after its stop latency), decelerating at its limit."""
        self.sync()
        ax = self.axis(name)
        if ax.faulted:
            return
        ax.stopping = True
        self._later(name, self.axis_params[name].stop_latency, lambda a, t: a.apply_stop(t))

    def command_robot_move(self, target: tuple[float, float, float], speed: float | None = None) -> None:
        """Start a coordinated straight-line move of the robot's x, y, z (all arrive together)."""
        self.sync()
        names = ("robot.x", "robot.y", "robot.z")
        for n, tg in zip(names, target, strict=True):
            self._check_command(n, tg)
        if speed is not None and (not math.isfinite(speed) or speed <= 0):
            raise HalError("robot", f"speed must be a positive number, got {speed}")
        latency = max(self.axis_params[n].command_latency for n in names)
        axes = [self.axes[n] for n in names]
        for ax in axes:
            ax.pending += 1
        t_apply = self.t + latency

        def apply() -> None:
            for ax in axes:
                ax.pending -= 1
            if any(ax.faulted for ax in axes):
                return
            plans = plan_coordinated(t_apply, axes, list(target), speed)
            for ax, plan, tg in zip(axes, plans, target, strict=True):
                x_now, _ = ax.at(t_apply)
                ax.phases = plan
                ax.x = tg if plan else x_now
                ax.target = ax.x
                ax.stopping = False

        self.schedule(t_apply, apply)

    def reset_axis(self, name: str) -> None:
        """Clear an axis fault."""
        self.sync()
        ax = self.axis(name)
        ax.faulted = False

    # ------------------------------------------------------------------ platform and beams
    def platform_zero(self) -> None:
        """Declare the platform's current angle zero (it must be at rest)."""
        self.sync()
        ax = self.axes["platform"]
        if ax.moving_at(self.t) or ax.pending:
            raise DeviceFault("platform", "cannot zero the angle while the platform turns")
        delta = ax.x
        ax.set_position(0.0)
        if self.grasp is not None:
            self.grasp.phi_ref -= delta
        if self.beams_armed:
            self.beam_start -= delta
            self.beam_hits = [None if h is None else h - delta for h in self.beam_hits]

    def arm_beams(self) -> None:
        """Forget recorded interruptions; record anew from the current angle."""
        self.sync()
        self.beams_armed = True
        self.beam_start = self.axes["platform"].at(self.t)[0]
        self.beam_hits = [None, None]

    def beam_events(self) -> BeamEvents:
        """Interruption angles recorded since :meth:`arm_beams`."""
        self.sync()
        angle = self.axes["platform"].at(self.t)[0]
        start = self.beam_start if self.beams_armed else angle
        return BeamEvents(start, angle, self.beam_hits[0], self.beam_hits[1])

    def psi_at(self, t: float) -> float | None:
        """The gripped pin's direction ``psi`` (deg) at ``t``, or None."""
        g = self.grasp
        if g is None:
            return None
        return 180.0 + g.theta + self.axes["platform"].at(t)[0] - g.phi_ref

    def beams_blocked(self) -> tuple[bool, bool]:
        """Whether each beam is interrupted now (the pin's width counts)."""
        self.sync()
        g = self.grasp
        psi = self.psi_at(self.t)
        if g is None or psi is None:
            return (False, False)
        r = self.params.platform_radius
        cp = r * math.cos(math.radians(psi))
        half = g.diameter / 2
        return (abs(cp - g.c) <= half, abs(cp + g.c) <= half)

    def _scan_beams(self, t_a: float, t_b: float) -> None:
        g = self.grasp
        if g is None or not self.beams_armed or None not in self.beam_hits:
            return
        ax = self.axes["platform"]
        if not (ax.moving_at(t_a) or ax.breakpoints(t_a, t_b)):
            return
        times = [t_a, *ax.breakpoints(t_a, t_b), t_b]
        r = self.params.platform_radius
        for ta, tb in itertools.pairwise(times):
            pa, pb = ax.at(ta)[0], ax.at(tb)[0]
            if pa == pb:
                continue
            base = 180.0 + g.theta - g.phi_ref
            for beam in (1, 2):
                if self.beam_hits[beam - 1] is not None:
                    continue
                hits = crossings_between(base + pa, base + pb, g.c, r, beam)
                if hits:
                    self.beam_hits[beam - 1] = hits[0] - base

    # ------------------------------------------------------------------ geometry
    def platform_centre_at(self, t: float) -> tuple[float, float, float]:
        """The fingertip platform's centre at ``t``, world mm."""
        a = self.axes
        return (
            a["robot.x"].at(t)[0] + a["wrist.x"].at(t)[0],
            a["robot.y"].at(t)[0],
            a["robot.z"].at(t)[0] + a["wrist.z"].at(t)[0],
        )

    def tip_at(self, t: float) -> tuple[float, float, float] | None:
        """The gripped pin's tip (or LED pin's end) at ``t``, world mm; None when empty."""
        g = self.grasp
        if g is None:
            return None
        cx, cy, cz = self.platform_centre_at(t)
        psi = math.radians(180.0 + g.theta + self.axes["platform"].at(t)[0] - g.phi_ref)
        cs, sn = math.cos(psi), math.sin(psi)
        return (cx, cy + g.c * cs + g.length * sn, cz - g.c * sn + g.length * cs)

    def pin_axis_at(self, t: float) -> tuple[float, float, float] | None:
        """Unit direction from the tip toward the fingers at ``t``."""
        psi = self.psi_at(t)
        if psi is None:
            return None
        r = math.radians(psi)
        return (0.0, -math.sin(r), -math.cos(r))

    def face_height(self) -> float:
        """The height of the highest surface a pin can meet (face, or the empty fixture)."""
        if self.connector is not None:
            return float(self.connector.centre[1])
        return self.params.stations.fixture.y - self.params.fixture.plate_depth

    def surface_under(self, x: float, z: float) -> float:
        """Height of the surface under world ``(x, z)``."""
        c = self.connector
        if c is not None and c.covers(x, z):
            return float(c.centre[1])
        if c is not None:
            return float(c.centre[1]) - c.layout.height
        return self.params.stations.fixture.y - self.params.fixture.plate_depth

    # ------------------------------------------------------------------ force
    def _contact_force(self, t: float) -> float:
        """Evaluate the contact model at ``t``; updates the grasp's contact state."""
        g = self.grasp
        tip = self.tip_at(t)
        if g is None or tip is None:
            return 0.0
        x, y, z = tip
        fp = self.params.force
        c = self.connector
        if g.captured_hole is not None and c is not None:
            depth = float(c.centre[1]) - y
            if depth <= 0.0:
                g.captured_hole = None
                g.depth = 0.0
                return 0.0
            prof = g.profile
            assert prof is not None
            g.depth = depth
            if depth >= prof.detent_depth + prof.drop_width:
                g.latched = True
            force = prof.force(depth, g.latched)
            if force > fp.grasp_friction_limit:
                new_depth = prof.depth_for_force(fp.grasp_friction_limit)
                self._slip(g, depth - new_depth)
                g.depth = new_depth
                force = fp.grasp_friction_limit
            return force
        surface = self.surface_under(x, z)
        pen = surface - y
        if pen <= 0.0:
            g.pressing = False
            return 0.0
        if not g.pressing and c is not None and abs(surface - float(c.centre[1])) < 1e-12:
            hole, err = self._nearest_hole(x, z)
            g.entry_error = err
            thr = capture_threshold(c.layout.hole_diameter, c.layout.chamfer, g.diameter, fp.compliance)
            if hole is not None and err <= thr:
                g.captured_hole = hole
                g.profile = InsertionProfile(
                    detent_depth=c.layout.detent_depth,
                    peak=g.peak,
                    drop=g.drop,
                    friction=g.friction,
                    rise_width=min(fp.rise_width, c.layout.detent_depth),
                    drop_width=fp.drop_width,
                    hard_stop=fp.hard_stop,
                    hard_stiffness=fp.hard_stiffness,
                )
                log.debug("pin captured by hole %d (lateral error %.3f mm)", hole, err)
                return self._contact_force(t)
        g.pressing = True
        force = fp.face_stiffness * pen
        if force > fp.grasp_friction_limit:
            self._slip(g, pen - fp.grasp_friction_limit / fp.face_stiffness)
            force = fp.grasp_friction_limit
        return force

    def _slip(self, g: Grasp, amount: float) -> None:
        if amount <= 0:
            return
        g.length -= amount
        g.slipped += amount
        log.debug("pin slipped %.3f mm in the grasp", amount)

    def _nearest_hole(self, x: float, z: float) -> tuple[int | None, float]:
        c = self.connector
        if c is None:
            return None, math.inf
        occupied = {p.hole for p in self.inserted}
        best: tuple[int | None, float] = (None, math.inf)
        for number, pos in c.holes_world().items():
            e = math.hypot(x - pos[0], z - pos[2])
            if e < best[1]:
                best = (None if number in occupied else number, e)
        return best

    def _quiet(self, t_a: float, t_b: float) -> bool:
        """Whether no contact can happen in ``[t_a, t_b]`` (so the samples are noise only)."""
        g = self.grasp
        if g is None:
            return True
        if g.captured_hole is not None or g.pressing:
            return False
        tip = self.tip_at(t_a)
        assert tip is not None
        omega = math.radians(self.axes["platform"].max_speed)
        reach = g.length + abs(g.c)
        bound = self.axes["robot.y"].max_speed + omega * reach
        return tip[1] - bound * (t_b - t_a) > self.face_height() + 0.05

    def _run(self, t_a: float, t_b: float) -> None:
        """Produce the samples and frames in ``(t_a, t_b]``."""
        self._scan_beams(t_a, t_b)
        dt = self.params.step
        n0 = self._n + 1
        n1 = math.floor(t_b / dt + 1e-9)
        fps = self.params.camera.fps
        k0 = math.floor(t_a * fps + 1e-9) + 1
        k1 = math.floor(t_b * fps + 1e-9)
        frames = list(range(k0, k1 + 1))
        if n1 < n0:
            for k in frames:
                self._snapshot(k, k / fps)
            return
        if n1 == n0:
            ts = n0 * dt
            for k in frames:
                if k / fps <= ts:
                    self._snapshot(k, k / fps)
            f = 0.0 if self._quiet(t_a, t_b) else self._contact_force(ts)
            if f != 0.0:
                self.max_force = max(self.max_force, f)
                self._force_faults(f, ts)
            for k in frames:
                if k / fps > ts:
                    self._snapshot(k, k / fps)
            self.true_force = f
            for ch in self.forces:
                ch.push_one(ts, f / 2.0)
            self._n = n1
            return
        times = np.arange(n0, n1 + 1) * dt
        if self._quiet(t_a, t_b):
            for k in frames:
                self._snapshot(k, k / fps)
            forces = np.zeros(times.size)
            self.true_force = 0.0
        else:
            forces = np.empty(times.size)
            fi = 0
            for i, ts in enumerate(times):
                while fi < len(frames) and frames[fi] / fps <= ts:
                    self._snapshot(frames[fi], frames[fi] / fps)
                    fi += 1
                f = self._contact_force(float(ts))
                forces[i] = f
                if f > self.max_force:
                    self.max_force = f
                self._force_faults(f, float(ts))
            for k in frames[fi:]:
                self._snapshot(k, k / fps)
            self.true_force = float(forces[-1])
        half = np.asarray(forces / 2.0, dtype=np.float64)
        for ch in self.forces:
            ch.push(np.asarray(times, dtype=np.float64), half)
        self._n = n1

    def gauge_reading(self, sensor: int, t: float | None = None) -> float:
        """The newest raw reading (N, before any tare) of gauge 1 or 2, stepping to ``t`` first.

        For the CAN force emulator: ``source = lambda t: world.gauge_reading(1, t)``. A gauge that
        never sampled reads its offset.
        """
        if t is not None and t > self.t:
            self.advance_to(t)
        ch = self.forces[sensor - 1]
        last = ch.last_raw()
        return ch.offset if last is None else last[1]

    def _force_faults(self, force: float, t: float) -> None:
        for fault in self.faults:
            if fault.on_force is not None and not fault.fired and force >= fault.on_force and t >= fault.start:
                self._fire(fault)

    # ------------------------------------------------------------------ gripper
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
        elif g.kind == "pin" and self._near(st.feeder):
            self.pin_waiting = g.pin_type
            self.returned += 1
        elif g.kind == "led" and self._near(st.led_rest):
            self.led_at_rest = True
        else:
            self.dropped.append(g)
            log.debug("%s dropped", "the LED pin" if g.kind == "led" else "a pin")
        self.true_force = 0.0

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
                    nominal.x + rng.uniform(-fx.position_error, fx.position_error),
                    nominal.y + rng.uniform(-fx.height_error, fx.height_error),
                    nominal.z + rng.uniform(-fx.position_error, fx.position_error),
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

    # ------------------------------------------------------------------ lights and camera
    def set_light(self, which: str, on: bool, level: float | None = None) -> None:
        """Switch a light (``front`` or ``back``)."""
        self.sync()
        if level is not None and not (math.isfinite(level) and 0.0 <= level <= 1.0):
            raise HalError(f"{which}_light", f"level must be in [0, 1], got {level}")
        if which == "front":
            self.lights = replace(
                self.lights, front_on=on, front_level=self.lights.front_level if level is None else level
            )
        else:
            self.lights = replace(
                self.lights, back_on=on, back_level=self.lights.back_level if level is None else level
            )

    def effective_lights(self) -> Lights:
        """The lights as they shine (a failed light gives nothing)."""
        li = self.lights
        if self.light_failed["front"]:
            li = replace(li, front_level=0.0)
        if self.light_failed["back"]:
            li = replace(li, back_level=0.0)
        return li

    def _snapshot(self, k: int, t: float) -> None:
        g = self.grasp
        frozen = replace(g) if g is not None else None
        tip = self.tip_at(t)
        black = any(f.kind == "black_frames" and f.active(t) for f in self.faults)
        dropped = any(f.kind == "dropped_frames" and f.active(t) for f in self.faults)
        self.snapshots[k] = Snapshot(
            number=k,
            t=t,
            platform_centre=self.platform_centre_at(t),
            psi=self.psi_at(t),
            grasp=frozen,
            tip=tip,
            connector=self.connector,
            wires=tuple(p.hole for p in self.inserted),
            lights=self.effective_lights(),
            exposure=self.exposure,
            gain=self.gain,
            black=black,
            dropped=dropped,
        )
        old = k - self._keep_snapshots
        self.snapshots.pop(old, None)

    def scene(self, snap: Snapshot) -> Scene:
        """The renderer's :class:`Scene` for a snapshot."""
        pin = led = None
        g = snap.grasp
        if g is not None and snap.tip is not None and snap.psi is not None:
            r = math.radians(snap.psi)
            axis = (0.0, -math.sin(r), -math.cos(r))
            if g.kind == "led":
                led = LedPinState(tip=snap.tip, axis=axis, diameter=g.diameter, length=g.length)
            else:
                pin = PinState(tip=snap.tip, axis=axis, diameter=g.diameter, length=g.length, finish=g.finish)
        return Scene(
            connector=snap.connector.state() if snap.connector is not None else None,
            wires=snap.wires,
            pin=pin,
            led_pin=led,
            fingertips=Fingertips(centre=snap.platform_centre),
            lights=snap.lights,
            exposure=snap.exposure,
            gain=snap.gain,
            frame_number=snap.number,
            noise_seed=self.camera_noise_seed,
        )

    def newest_frame_number(self) -> int:
        """The newest frame whose readout is complete (exposed one frame period ago); -1 if none."""
        return math.floor(self.t * self.params.camera.fps + 1e-9) - 1

    # ------------------------------------------------------------------ faults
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

