"""Safety rules that run every tick, outside the tree: the force watchdog and the contact guard.

The skills stop well below the force limit on their own; the watchdog is the second line:
if the fingertip force ever reaches its trip level, every motion of the cell is stopped at
once, whatever the tree is doing, and the run is told why. The contact guard is the first
line for every move that should touch nothing: a small force while no running skill expects
contact stops all motion in the same tick and ends the run (:class:`ContactGuard`).

The speed near a surface (:func:`approach_speed_limit`): a rule that trips at ``F_trip`` sees
a contact at most one tick (``t_tick``) after it begins, and the axis starts braking
``t_stop`` after the stop command, then brakes at ``a``. Meanwhile the tip goes on into a
contact of stiffness ``k`` (N/mm), so the force reaches
``F_trip + k (v (t_stop + t_tick) + v^2 / (2 a))``. It stays at or below the limit ``F_max``
when ``v <= (F_max - F_trip) / (k (t_stop + t_tick))`` (ignoring the braking distance), and
exactly when ``v`` is at most the positive root of the quadratic with it. The default cell's
true numbers (``F_max`` 10 N, ``k`` 20 N/mm at the face, ``t_stop`` 4 ms, ``t_tick`` 1 ms,
``a`` 2000 mm/s^2): with the contact guard (``F_trip`` 1 N) 90 mm/s without braking and
33.6 mm/s with it; with the watchdog (8.5 N) 15 and 10.0 mm/s. The skills use conservative
bounds of the cell (``CellSkill.contact_speed_limit``: 25 N/mm, 5 ms): 27.8 and 7.6 mm/s.
"""

from __future__ import annotations

import contextlib
import logging
import math
from typing import Any

from pinsert.base.errors import ConfigError, HalError, SafetyStop

log = logging.getLogger(__name__)


class ForceWatchdog:
    """Pre-tick handler: stop all motion when the total fingertip force reaches ``trip`` newtons.

    Args:
        cell: The cell. The limit and the trip fraction come from its ``safety:`` section
            (``cell.options['safety']``, checked against its bounds when the cell was opened);
            a cell made in code without one gives ``options['force_limit_n']`` (10 N by default).
        trip_fraction: Trip at this fraction of the limit, leaving room for the stop latency
            (default: the safety section's ``trip_fraction``, else 0.85).

    Raises:
        ConfigError: the limit or the fraction is not a finite positive number (a limit that
            cannot trip is refused here too, whatever made the cell).
    """

    def __init__(self, cell: Any, trip_fraction: float | None = None) -> None:
        self.cell = cell
        safety = cell.options.get("safety")
        if safety is not None:
            self.limit = float(safety["force_limit_n"])
            fraction = float(safety["trip_fraction"]) if trip_fraction is None else trip_fraction
        else:
            self.limit = float(cell.options.get("force_limit_n", 10.0))
            fraction = 0.85 if trip_fraction is None else trip_fraction
        if not (math.isfinite(self.limit) and self.limit > 0 and math.isfinite(fraction) and 0 < fraction <= 1):
            raise ConfigError(
                f"the force watchdog needs a finite force limit > 0 N and a trip fraction in (0, 1], "
                f"got {self.limit} N and {fraction}"
            )
        self.trip = fraction * self.limit
        self.tripped_at: float | None = None
        self.errors = 0
        self.seen_sample = False

    def __call__(self, *_: Any) -> None:
        """Check the force once (called before every tick)."""
        try:
            total = sum(f.latest().force for f in self.cell.forces)
        except HalError as exc:
            if not self.seen_sample:
                return  # nothing sampled yet (the run has just started): nothing moves either
            # a stale or faulted sensor cannot vouch for the force: stop every motion (the
            # device-health guard, run before the watchdog in a job, also ends the run)
            self.errors += 1
            if self.errors == 1 or self.errors % 1000 == 0:
                log.error("force watchdog: %s; stopping all motion", exc)
            with contextlib.suppress(HalError):
                self.cell.stop_all()
            return
        self.errors = 0
        self.seen_sample = True
        if total >= self.trip:
            if self.tripped_at is None:
                log.error("force watchdog: %.2f N >= %.2f N; stopping all motion", total, self.trip)
            self.tripped_at = self.cell.clock.now()
            self.cell.stop_all()


CONTACT_THRESHOLD_N = 1.0
"""Default total fingertip force that means contact to :class:`ContactGuard` (20 sigma of the gauges' noise)."""


class ContactGuard:
    """Pre-tick handler: any contact while no running skill expects one stops all motion at once.

    A skill declares that it expects contact with a class attribute ``EXPECTS_CONTACT = True``
    (the LED touch, the insertion, the retract and release that leave a hole). Every tick, when
    the total fingertip force is at least ``threshold`` and no running behaviour of the tree
    expects contact, the guard stops every motion of the cell (``cell.stop_all()``) in that same
    tick, latches, and ends the run with a :class:`~pinsert.base.errors.SafetyStop` whose message
    says what happened: ``unexpected contact: 9.4 N during move_above_reference at tick 1234``.

    It reads the force as the watchdog does (the newest sample, no filtering: a filter would
    add its delay to the stop). The HAL does not know the framework: the runner is read by
    duck typing (``runner.root.iterate()``, ``runner.ticks``).

    Args:
        cell: The cell.
        threshold: Total fingertip force that means contact, N (default
            :data:`CONTACT_THRESHOLD_N`; well above the gauges' noise, well below the limit).
    """

    def __init__(self, cell: Any, threshold: float = CONTACT_THRESHOLD_N) -> None:
        if not (math.isfinite(threshold) and threshold > 0):
            raise ConfigError(f"the contact guard needs a finite threshold > 0 N, got {threshold}")
        self.cell = cell
        self.threshold = float(threshold)
        self.tripped: str | None = None
        self.peak = 0.0

    @staticmethod
    def running_skills(runner: Any) -> list[Any]:
        """The running leaves of the runner's tree (the skills running now)."""
        fast = getattr(runner, "running_leaves", None)
        if callable(fast):
            return list(fast())  # the same leaves, listed once per run (pinsert.bt.runner.Runner)
        out = []
        for node in runner.root.iterate():
            if getattr(node, "children", None):
                continue
            if node.status.value == "RUNNING":
                out.append(node)
        return out

    def __call__(self, runner: Any) -> None:
        """Check the force once (before every tick); raise SafetyStop on unexpected contact.

        Raises:
            UnexpectedContact: contact while no running skill expects one (also on every later tick
                once latched).
        """
        if self.tripped is not None:
            self.cell.stop_all()
            raise UnexpectedContact(self.tripped)
        try:
            total = sum(f.latest().force for f in self.cell.forces)
        except HalError:
            return  # the force watchdog deals with a silent or faulted sensor
        if total < self.threshold:
            return
        running = self.running_skills(runner)
        if any(getattr(node, "EXPECTS_CONTACT", False) for node in running):
            return
        self.cell.stop_all()
        names = ", ".join(getattr(n, "skill_name", n.name) for n in running) or "no skill"
        self.peak = total
        self.tripped = f"unexpected contact: {total:.1f} N during {names} at tick {runner.ticks + 1}"
        log.error("contact guard: %s; all motion stopped", self.tripped)
        raise UnexpectedContact(self.tripped)


class UnexpectedContact(SafetyStop):
    """Contact while no running skill expected one; its text is the reason itself."""

    def __init__(self, message: str) -> None:
        super().__init__("contact guard", message)
        self.reason = message

    def __str__(self) -> str:
        return self.reason


def stop_distance(speed: float, stop_latency: float, tick: float, decel: float) -> float:
    """How far an axis moving at ``speed`` (mm/s) travels after a contact begins, mm.

    The contact is seen at the next tick at the latest (``tick`` s, the force sampled at least
    as often), the stop command takes ``stop_latency`` s to act, then the axis decelerates at
    ``decel`` mm/s^2 (``inf``: stops dead): ``v (latency + tick) + v^2 / (2 a)``.
    """
    brake = 0.0 if not math.isfinite(decel) else speed * speed / (2.0 * decel)
    return speed * (stop_latency + tick) + brake


def approach_speed_limit(
    limit_n: float, trip_n: float, stiffness_n_per_mm: float, stop_latency: float, tick: float,
    decel: float = math.inf,
) -> float:
    """The fastest approach toward a surface that still stops before the force limit, mm/s.

    A rule that trips at ``trip_n`` and stops the axis within :func:`stop_distance` adds
    ``stiffness * stop_distance(v)`` newtons after tripping; the force stays at or below
    ``limit_n`` when ``stiffness * (v (latency + tick) + v^2 / (2 a)) <= limit - trip``. Without
    the braking term (``decel = inf``) this is the bound ``v <= (limit - trip) /
    (stiffness (latency + tick))``; with it, the positive root of the quadratic.

    Args:
        limit_n: The cell's force limit, N.
        trip_n: The force at which the guarding rule stops the motion, N.
        stiffness_n_per_mm: The contact's stiffness (force rise per mm), N/mm.
        stop_latency: From the stop command to the axis decelerating, s.
        tick: The tick period (the longest a contact can go unseen), s.
        decel: The axis' deceleration, mm/s^2 (``inf``: ignore the braking distance).

    Raises:
        ValueError: a non-positive stiffness or a trip at or above the limit.
    """
    if not (stiffness_n_per_mm > 0 and limit_n > trip_n):
        raise ValueError(f"need stiffness > 0 and trip < limit, got {stiffness_n_per_mm} N/mm, {trip_n} >= {limit_n}")
    budget = (limit_n - trip_n) / stiffness_n_per_mm  # mm of travel after tripping
    lag = stop_latency + tick
    if not math.isfinite(decel):
        return budget / lag
    # v^2 / (2 a) + lag v - budget = 0
    a = 1.0 / (2.0 * decel)
    return (-lag + math.sqrt(lag * lag + 4.0 * a * budget)) / (2.0 * a)
