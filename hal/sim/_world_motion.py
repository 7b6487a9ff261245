"""The world's motion layer: axis commands, the platform and its beams, the pin's geometry."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

from pinsert.base.errors import DeviceFault, HalError, SafetyStop
from pinsert.hal.interfaces import BeamEvents, MotionState
from pinsert.hal.sim._world_clock import AXIS_NAMES, WorldClock
from pinsert.hal.sim.physics import AxisSim, crossings_between, plan_coordinated


class WorldMotion(WorldClock):
    """Axes by name (commands after their latency), the platform's beams, tip and surfaces."""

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
        c = g.c + g.bend_n  # a bent pin's tip lies off its body's line (the beams see the body)
        return (cx + g.bend_x, cy + c * cs + g.length * sn, cz - c * sn + g.length * cs)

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
