"""Pure physics of the simulated cell: axis motion profiles, beam crossings, insertion force.

Everything here is deterministic and free of devices and clocks, so it can be tested (and
driven by emulators) on its own.

Axis motion is analytic: a motion is a list of constant-acceleration :class:`Phase` s, so the
position at any time is exact (no integration error) and an idle axis costs nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pinsert.hal.interfaces import MotionState

_EPS = 1e-12


@dataclass(frozen=True)
class Phase:
    """Constant acceleration ``a`` from ``t0`` (at ``x0``, ``v0``) until ``t1``."""

    t0: float
    t1: float
    x0: float
    v0: float
    a: float

    def at(self, t: float) -> tuple[float, float]:
        """Position and velocity at ``t`` (clamped into the phase)."""
        tau = min(max(t - self.t0, 0.0), self.t1 - self.t0)
        return self.x0 + self.v0 * tau + 0.5 * self.a * tau * tau, self.v0 + self.a * tau

    @property
    def end(self) -> tuple[float, float]:
        """Position and velocity at the end of the phase."""
        return self.at(self.t1)


def _append(phases: list[Phase], t: float, x: float, v: float, a: float, dur: float) -> tuple[float, float, float]:
    if dur <= _EPS:
        return t, x, v
    ph = Phase(t, t + dur, x, v, a)
    phases.append(ph)
    x1, v1 = ph.end
    return t + dur, x1, v1


def plan_stop(t: float, x: float, v: float, accel: float) -> list[Phase]:
    """Decelerate from ``v`` to rest at ``accel``."""
    phases: list[Phase] = []
    if abs(v) > _EPS:
        _append(phases, t, x, v, -math.copysign(accel, v), abs(v) / accel)
    return phases


def plan_move(t: float, x: float, v: float, target: float, vmax: float, accel: float) -> list[Phase]:
    """Time-optimal trapezoidal (or triangular) profile from ``(x, v)`` to rest at ``target``.

    When the current velocity points away from the target, or is too fast to stop in time,
    the axis first stops, then moves. Each phase is monotonic in position.
    """
    phases: list[Phase] = []
    d = target - x
    if abs(v) > _EPS:
        stop_dist = v * v / (2 * accel)
        if v * d < 0 or stop_dist > abs(d) + 1e-9:
            t, x, v = _append(phases, t, x, v, -math.copysign(accel, v), abs(v) / accel)
            v = 0.0
            d = target - x
    if abs(d) <= _EPS and abs(v) <= _EPS:
        return phases
    s = 1.0 if d >= 0 else -1.0
    dist = abs(d)
    u = abs(v)
    if u > vmax:
        # Slow down to the (new) top speed first, then cruise and stop.
        t, x, _vv = _append(phases, t, x, s * u, -s * accel, (u - vmax) / accel)
        dist -= (u * u - vmax * vmax) / (2 * accel)
        u = vmax
    vp = math.sqrt(max((2 * accel * dist + u * u) / 2, 0.0))
    if vp <= vmax:
        t, x, _ = _append(phases, t, x, s * u, s * accel, (vp - u) / accel)
        _append(phases, t, x, s * vp, -s * accel, vp / accel)
    else:
        d_acc = (vmax * vmax - u * u) / (2 * accel)
        d_dec = vmax * vmax / (2 * accel)
        cruise = max(dist - d_acc - d_dec, 0.0)
        t, x, _ = _append(phases, t, x, s * u, s * accel, (vmax - u) / accel)
        t, x, _ = _append(phases, t, x, s * vmax, 0.0, cruise / vmax)
        _append(phases, t, x, s * vmax, -s * accel, vmax / accel)
    return phases


@dataclass
class AxisSim:
    """One simulated axis with an analytic motion plan.

    The device layer schedules commands (after their latency) by calling :meth:`apply_move`,
    :meth:`apply_jog`, :meth:`apply_stop` at the time they take effect. Position queries at
    any time at or after the last applied command are exact.

    Attributes:
        name: For messages (``robot.x``).
        max_speed: Top speed, units/s.
        accel: Acceleration limit, units/s^2.
        limits: Soft travel limits.
    """

    name: str
    max_speed: float
    accel: float
    limits: tuple[float, float]
    x: float = 0.0
    phases: list[Phase] = field(default_factory=list)
    target: float = 0.0
    stopping: bool = False
    faulted: bool = False
    pending: int = 0
    """Commands issued but not yet in effect (command latency)."""

    def __post_init__(self) -> None:
        self.target = self.x

    def at(self, t: float) -> tuple[float, float]:
        """Position and velocity at ``t``."""
        ph = self.phases
        if not ph or t >= ph[-1].t1:
            return self.x, 0.0
        for p in ph:
            if t < p.t1:
                return p.at(t)
        return self.x, 0.0  # pragma: no cover

    def moving_at(self, t: float) -> bool:
        """Whether the plan still moves at ``t``."""
        return bool(self.phases) and t < self.phases[-1].t1

    def end_time(self) -> float:
        """When the current plan comes to rest (-inf when at rest)."""
        return self.phases[-1].t1 if self.phases else -math.inf

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        """Phase boundaries strictly inside ``(t0, t1)``."""
        out = []
        for p in self.phases:
            for b in (p.t0, p.t1):
                if t0 < b < t1:
                    out.append(b)
        return sorted(set(out))

    def _install(self, phases: list[Phase], rest: float) -> None:
        self.phases = phases
        self.x = rest
        if phases:
            # End exactly at the computed rest position.
            self.x = phases[-1].end[0]

    def apply_move(self, t: float, target: float, speed: float, accel: float | None = None) -> None:
        """Start moving to ``target`` at ``speed`` from the state at ``t``."""
        x, v = self.at(t)
        a = self.accel if accel is None else accel
        phases = plan_move(t, x, v, target, speed, a)
        self._install(phases, target)
        if phases:
            self.x = target
        self.target = target
        self.stopping = False

    def apply_jog(self, t: float, velocity: float) -> None:
        """Move at ``velocity`` until stopped; the axis brakes to rest at its soft limit."""
        if abs(velocity) <= _EPS:
            self.apply_stop(t)
            return
        limit = self.limits[1] if velocity > 0 else self.limits[0]
        self.apply_move(t, limit, abs(velocity))

    def apply_stop(self, t: float) -> None:
        """Decelerate at the limit from the state at ``t``."""
        x, v = self.at(t)
        phases = plan_stop(t, x, v, self.accel)
        self._install(phases, x)
        self.target = self.x
        self.stopping = bool(phases)

    def freeze(self, t: float) -> None:
        """Stop dead at ``t`` (a stall): position frozen, velocity zero."""
        x, _ = self.at(t)
        self.phases = []
        self.x = x
        self.target = x
        self.stopping = False

    def set_position(self, x: float) -> None:
        """Teleport (only for an axis at rest: zeroing, tests)."""
        self.phases = []
        self.x = x
        self.target = x

    def state_at(self, t: float) -> MotionState:
        """MotionState at ``t``."""
        if self.faulted:
            return MotionState.FAULT
        if self.moving_at(t):
            return MotionState.STOPPING if self.stopping else MotionState.MOVING
        if self.pending:
            return MotionState.STOPPING if self.stopping else MotionState.MOVING
        return MotionState.IDLE


def plan_coordinated(
    t: float, axes: list[AxisSim], targets: list[float], speed: float | None
) -> list[list[Phase]]:
    """Plans for a straight-line move of several axes that all arrive together.

    Axes already moving are first stopped; the straight move starts once all are at rest.
    The path speed and acceleration are the largest that keep every axis within its limits.
    """
    starts: list[float] = []
    stops: list[list[Phase]] = []
    t_rest = t
    for ax in axes:
        x, v = ax.at(t)
        st = plan_stop(t, x, v, ax.accel)
        stops.append(st)
        starts.append(st[-1].end[0] if st else x)
        if st:
            t_rest = max(t_rest, st[-1].t1)
    deltas = [tg - x0 for tg, x0 in zip(targets, starts, strict=True)]
    length = math.sqrt(sum(dd * dd for dd in deltas))
    out: list[list[Phase]] = []
    if length <= _EPS:
        return stops
    v_path = math.inf
    a_path = math.inf
    for ax, dd in zip(axes, deltas, strict=True):
        frac = abs(dd) / length
        if frac > _EPS:
            v_path = min(v_path, ax.max_speed / frac)
            a_path = min(a_path, ax.accel / frac)
    if speed is not None:
        v_path = min(v_path, speed)
    path = plan_move(t_rest, 0.0, 0.0, length, v_path, a_path)
    for st, x0, dd in zip(stops, starts, deltas, strict=True):
        k = dd / length
        phases = list(st)
        if st and st[-1].t1 < t_rest:
            phases.append(Phase(st[-1].t1, t_rest, x0, 0.0, 0.0))
        elif not st and t_rest > t:
            phases.append(Phase(t, t_rest, x0, 0.0, 0.0))
        for p in path:
            phases.append(Phase(p.t0, p.t1, x0 + k * p.x0, k * p.v0, k * p.a))
        out.append(phases)
    return out


# --- beams ---------------------------------------------------------------------------------


def beam_psi_solutions(c: float, radius: float, beam: int) -> tuple[float, float] | None:
    """Pin directions ``psi`` (deg, in [0, 360)) at which the pin line crosses beam 1 or 2.

    Beam 1 sits at ``(a, b) = (0, R)``, beam 2 at ``(0, -R)`` in the platform plane (see
    DEVELOPERS.md). The line ``{c n + s d}`` with ``n = (-sin psi, cos psi)`` passes through a
    point ``B`` when ``B . n = c``: ``R cos psi = c`` for beam 1, ``-R cos psi = c`` for beam 2.
    Returns ``None`` when ``|c| >= R`` (the line never reaches the beam).
    """
    ratio = c / radius if beam == 1 else -c / radius
    if abs(ratio) >= 1.0:
        return None
    a = math.degrees(math.acos(ratio))
    return (a % 360.0, (360.0 - a) % 360.0)


def crossings_between(psi_a: float, psi_b: float, c: float, radius: float, beam: int) -> list[float]:
    """Every ``psi`` where the beam is crossed while the pin sweeps from ``psi_a`` to ``psi_b``.

    Angles in degrees, unwrapped; returned in the order the sweep meets them, ``psi_a``
    excluded and ``psi_b`` included.
    """
    sols = beam_psi_solutions(c, radius, beam)
    if sols is None or psi_a == psi_b:
        return []
    lo, hi = (psi_a, psi_b) if psi_b > psi_a else (psi_b, psi_a)
    found: list[float] = []
    for base in sols:
        k = math.floor((lo - base) / 360.0)
        cand = base + 360.0 * k
        while cand <= hi + 1e-12:
            inside = (psi_a < cand <= psi_b) if psi_b > psi_a else (psi_b <= cand < psi_a)
            if inside:
                found.append(cand)
            cand += 360.0
    found.sort(reverse=psi_b < psi_a)
    return found


# --- force ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class InsertionProfile:
    """The axial force (N) a captured pin meets as a function of its depth (mm).

    Friction rises linearly with depth to ``friction`` at the start of the detent's rise,
    then climbs over ``rise_width`` to ``peak`` at ``detent_depth``; the force then drops by
    ``drop`` (fraction) within ``drop_width``, stays at the lower level for ``after`` and then
    meets the hard stop, ``hard_stop`` below the detent, with stiffness ``hard_stiffness``.
    A pin that has passed the detent (latched) no longer feels the peak.
    """

    detent_depth: float
    peak: float
    drop: float
    friction: float
    rise_width: float
    drop_width: float
    hard_stop: float
    hard_stiffness: float

    @property
    def stop_depth(self) -> float:
        """Depth of the hard stop."""
        return self.detent_depth + self.hard_stop

    @property
    def after_level(self) -> float:
        """Force just after the drop."""
        return self.peak * (1.0 - self.drop)

    def force(self, depth: float, latched: bool = False) -> float:
        """Force at ``depth`` (>= 0)."""
        if depth <= 0.0:
            return 0.0
        dd = self.detent_depth
        r0 = max(dd - self.rise_width, 0.0)
        low = self.after_level
        if depth >= self.stop_depth:
            return low + self.hard_stiffness * (depth - self.stop_depth)
        if latched:
            # Past the detent once: plain friction below it, the lower level above.
            return min(self.friction * depth / dd, low) if depth < dd else low
        if depth < r0:
            return self.friction * depth / max(r0, 1e-9)
        if depth < dd:
            return self.friction + (self.peak - self.friction) * (depth - r0) / max(dd - r0, 1e-9)
        if depth < dd + self.drop_width:
            return self.peak - (self.peak - low) * (depth - dd) / self.drop_width
        return low

    def depth_for_force(self, force: float) -> float:
        """Depth beyond the hard stop at which the force reaches ``force`` (for grasp slip)."""
        return self.stop_depth + max(force - self.after_level, 0.0) / self.hard_stiffness


def capture_threshold(hole_diameter: float, chamfer: float, pin_diameter: float, compliance: float) -> float:
    """Largest lateral error (mm) at which a pin still finds the hole."""
    return hole_diameter / 2 + chamfer - pin_diameter / 2 + compliance
