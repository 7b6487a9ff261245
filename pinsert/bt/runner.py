"""The tick runner: ticks a tree at a fixed rate against a clock until it stops.

On a simulated clock (``clock.simulated``) the runner never sleeps: between ticks it calls
``clock.wait_until(next_tick_time)``, which advances the clock (and steps the simulated cell
in its listeners), so a run goes as fast as the CPU allows. On the wall clock it sleeps.

Whatever ends the run -- the tree succeeding or failing, a tick or time limit, a pre-tick
handler asking to stop (a watchdog, an e-stop check), an error from a device, or Ctrl-C --
the tree is halted (after an error -- a device fault, a safety stop raised by a handler such
as the device-health guard -- every motion of the cell is stopped first, ``cell.stop_all()``,
and the tree is not ticked again) so that every RUNNING behaviour's ``terminate(INVALID)`` runs (that is
where a skill stops its motion), every behaviour's ``shutdown()`` runs, the tick log is
closed, and then the cell is closed if the runner owns it.

Skipping idle ticks (``skip_idle=True``): most of a run, the running skills only wait -- for
an axis to stop, for the gripper, for a time. In this mode the runner still moves the clock
one period at a time and calls every pre- and post-tick handler every period (the simulated
world steps exactly as before, and the safety handlers watch every force sample), but it
ticks the tree only when something in it may change. After each tick it keeps the behaviours
the tick visited; if every one of them is RUNNING, and each is either a composite that only
passes its children's statuses on (py_trees' Sequence, Selector, Parallel, Retry; pinsert's
Guard, ForEach) or declares ``tick_needed()`` (:meth:`pinsert.bt.skill.Skill.tick_needed`,
:meth:`pinsert.bt.nodes.Timeout.tick_needed`), then from the next period on the tree's tick
is replaced by asking each declared behaviour whether it needs one; the first period at
which one does is ticked. A behaviour without the declaration (the default) is ticked every
period, so a tree of such behaviours runs exactly as without the mode.

Why it is exact: a skipped tick is a tick in which every visited behaviour, asked at that
very period, said its ``update()`` would return RUNNING and change nothing; the composites
above them then return RUNNING too, and the next tick visits the same behaviours. Every
handler, the clock and the world see the same calls at the same times; ``ticks`` counts
periods in both modes, so tick numbers in records agree. Where it cannot hold: a declaration
that is wrong (it must read what ``update()`` reads); a handler that writes a blackboard key
a waiting skill would read (no handler of pinsert does); and the tick log, which shows a
skipped tick with nothing visited and feedback messages as of the last real tick.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.common import Status
from py_trees.ports import NoDataAvailable

from pinsert.base.clock import Clock
from pinsert.base.errors import ConfigError, PinsertError
from pinsert.bt.nodes import ForEach, Guard
from pinsert.bt.ticklog import TickLog

log = logging.getLogger(__name__)

Handler = Callable[["Runner"], None]
"""A pre- or post-tick handler: called with the runner; may call :meth:`Runner.request_stop`
or raise a :class:`~pinsert.base.errors.PinsertError` (e.g. ``SafetyStop``) to end the run."""


@dataclass(frozen=True)
class RunResult:
    """How a run ended.

    Attributes:
        status: The root's final status: SUCCESS or FAILURE when the tree finished, FAILURE
            when a handler or device stopped it, RUNNING when a limit stopped it, INVALID when
            interrupted (Ctrl-C).
        ticks: How many ticks ran.
        time: Clock seconds from the first tick to the end.
        reason: ``"success"``, ``"failure"``, ``"tick limit"``, ``"time limit"``,
            ``"interrupted"`` (or the message of a KeyboardInterrupt raised for a stop signal,
            e.g. ``"interrupted by SIGTERM"``), or the message of what stopped it.
    """

    status: Status
    ticks: int
    time: float
    reason: str

    @property
    def ok(self) -> bool:
        """Whether the tree succeeded."""
        return self.status == Status.SUCCESS


class Runner:
    """Tick ``root`` at ``tick_hz`` on ``clock``.

    Args:
        root: The tree's root behaviour.
        clock: The clock to tick against (a SimClock is advanced, a WallClock slept on).
        tick_hz: Ticks per second of clock time.
        cell: The cell the skills use; passed to every behaviour's ``setup(cell=, clock=)``.
        pre_tick: Handlers called before each tick.
        post_tick: Handlers called after each tick.
        max_ticks: Stop after this many ticks (None: no limit).
        max_time: Stop once this many clock seconds have passed (None: no limit).
        ticklog: Where to record every tick (None: no tick log).
        own_cell: Close ``cell`` when the run ends (default True).
        setup: Call ``setup(cell=..., clock=...)`` on every behaviour before the first tick.
        skip_idle: Skip the tree's tick while every behaviour it visits only waits (see the
            module docstring); the handlers still run every period.
        on_stop: Called as ``handler(runner, reason)`` when a stop ends the run (a handler's
            or a tick's PinsertError: a safety stop, a device fault; or :meth:`request_stop`),
            before the tree is halted: :meth:`running_leaves` are still the skills it stopped
            (the black box keeps what they saw).

    Raises:
        ConfigError: ``tick_hz`` or ``max_time`` is not a finite number > 0 (a NaN rate would
            tick for ever without time passing; an infinite one writes an endless tick log).
    """

    def __init__(
        self,
        root: py_trees.behaviour.Behaviour,
        clock: Clock,
        tick_hz: float,
        *,
        cell: Any = None,
        pre_tick: Sequence[Handler] = (),
        post_tick: Sequence[Handler] = (),
        max_ticks: int | None = None,
        max_time: float | None = None,
        ticklog: TickLog | None = None,
        own_cell: bool = True,
        setup: bool = True,
        skip_idle: bool = False,
        on_stop: Sequence[Callable[[Runner, str], None]] = (),
    ) -> None:
        if isinstance(tick_hz, bool) or not isinstance(tick_hz, int | float) or not 0 < tick_hz < math.inf:
            raise ConfigError(f"tick_hz must be > 0 and finite (ticks a second), got {tick_hz!r}")
        if max_time is not None and not 0 < max_time < math.inf:
            raise ConfigError(f"the run's time limit must be a finite number > 0 s, got {max_time!r}")
        self.root = root
        self.clock = clock
        self.tick_hz = float(tick_hz)
        self.cell = cell
        self.pre_tick = list(pre_tick)
        self.post_tick = list(post_tick)
        self.max_ticks = max_ticks
        self.max_time = max_time
        self.ticklog = ticklog
        self.own_cell = own_cell
        self.do_setup = setup
        self.ticks = 0
        self.started = 0.0
        self._stop_reason: str | None = None
        self._leaves: list[py_trees.behaviour.Behaviour] | None = None
        self.skip_idle = skip_idle
        self.on_stop = list(on_stop)
        self.skipped = 0
        """Ticks in which the tree was not ticked (``skip_idle``): nothing in it needed one."""
        self._waiting: list[Callable[[], bool]] | None = None

    def running_leaves(self) -> list[py_trees.behaviour.Behaviour]:
        """The leaves of the tree that are RUNNING now, depth first (the skills running now).

        The same list, in the same order, as filtering ``root.iterate()`` for RUNNING nodes
        without children (what :meth:`pinsert.hal.safety.ContactGuard.running_skills` does),
        from the leaves listed once when the run starts: a handler that asks every tick no
        longer walks the whole tree with py_trees' recursive generators. The tree's structure
        must not change during a run (pinsert's loaded trees never do).
        """
        leaves = self._leaves
        if leaves is None:
            leaves = self._leaves = [n for n in self.root.iterate() if not getattr(n, "children", None)]
        running = Status.RUNNING
        return [n for n in leaves if n.status is running]

    def request_stop(self, reason: str) -> None:
        """Ask the run to end (with FAILURE) before the next tick; for handlers."""
        if self._stop_reason is None:
            self._stop_reason = reason

    def elapsed(self) -> float:
        """Clock seconds since the run started."""
        return self.clock.now() - self.started

    def run(self) -> RunResult:
        """Set the tree up, tick it until it stops, halt it, and clean up. Returns how it ended.

        Raises:
            PinsertError: only from ``setup`` (a device missing). A PinsertError during a tick
                (a device fault, a safety stop), or an input port read before anything wrote
                it (py_trees' NoDataAvailable), ends the run with FAILURE and its message as
                the reason; any other exception is a bug: the tree is halted, the cell closed,
                and the exception propagates.
        """
        result: RunResult | None = None
        period = 1.0 / self.tick_hz
        nodes = [self.root]  # filled after setup
        try:
            if self.do_setup:
                py_trees.trees.setup(self.root, cell=self.cell, clock=self.clock)
            nodes = list(self.root.iterate())
            self._leaves = [n for n in nodes if not getattr(n, "children", None)]
            self.started = self.clock.now()
            if self.ticklog is not None:
                self.ticklog.begin(self.root, t=self.started, tick_hz=self.tick_hz)
            next_t = self.started
            status = self.root.status
            while True:
                if self._stop_reason is not None:
                    result = self._result(Status.FAILURE, self._stop_reason)
                    self._stopped(self._stop_reason)
                    break
                if self.max_ticks is not None and self.ticks >= self.max_ticks:
                    result = self._result(status, "tick limit")
                    break
                if self.max_time is not None and self.clock.now() - self.started >= self.max_time - 1e-12:
                    result = self._result(status, "time limit")
                    break
                if not self._tick_once():
                    continue
                status = self.root.status
                if status in (Status.SUCCESS, Status.FAILURE) and self._stop_reason is None:
                    result = self._result(status, "success" if status == Status.SUCCESS else "failure")
                    break
                if self.max_ticks is not None and self.ticks >= self.max_ticks and self._stop_reason is None:
                    result = self._result(status, "tick limit")
                    break
                next_t += period
                now = self.clock.now()
                if not self.clock.simulated and now > next_t + period:
                    next_t = now  # overran: do not try to catch up with a burst of ticks
                self.clock.wait_until(next_t)
        except KeyboardInterrupt as exc:  # Ctrl-C, or a stop signal raised as one (its message names it)
            log.warning("interrupted at tick %d%s", self.ticks, f" ({exc})" if str(exc) else "")
            result = self._result(Status.INVALID, str(exc) or "interrupted")
        finally:
            self._halt(nodes)
            if self.ticklog is not None:
                self.ticklog.end(result, t=self.clock.now())
            if self.cell is not None and self.own_cell:
                try:
                    self.cell.close()
                except Exception:
                    log.exception("closing the cell")
        assert result is not None
        return result

    def _tick_once(self) -> bool:
        """The pre-tick handlers, one tick of the tree, the post-tick handlers; False when a handler stopped it first.

        A PinsertError (or an unwritten input) ends the run: every motion of the cell is stopped
        before the tree is halted.
        """
        ticked = False
        try:
            for handler in self.pre_tick:
                handler(self)
            if self._stop_reason is not None:
                return False
            self.ticks += 1
            ticked = True
            waiting = self._waiting
            if waiting is not None and not _any_needed(waiting):
                self.skipped += 1  # every visited behaviour said its tick would change nothing
            elif self.skip_idle:
                self._waiting = None
                visited = list(self.root.tick())
                if self.ticklog is not None:
                    self.ticklog.visit_all(visited)
                self._waiting = _waits(visited)
            elif self.ticklog is not None:
                self.ticklog.visit_all(list(self.root.tick()))
            else:
                for _ in self.root.tick():
                    pass
            for handler in self.post_tick:
                handler(self)
        except (PinsertError, NoDataAvailable) as exc:
            log.error("run stopped at tick %d: %s", self.ticks, exc)
            self.request_stop(str(exc))
            self._stop_motion()  # before the tree is halted: a safety stop or a device fault
        finally:
            if self.ticklog is not None and ticked:
                self.ticklog.record(self.ticks, self.clock.now())
        return True

    def _stopped(self, reason: str) -> None:
        """Tell the ``on_stop`` handlers (each on its own: one that fails does not keep the next from it)."""
        for handler in self.on_stop:
            try:
                handler(self, reason)
            except Exception:
                log.exception("an on_stop handler failed")

    def _stop_motion(self) -> None:
        """Stop every motion of the cell at once (``cell.stop_all()``, when the cell has one)."""
        stop = getattr(self.cell, "stop_all", None)
        if callable(stop):
            try:
                stop()
            except Exception:
                log.exception("stopping the cell's motion")

    def _result(self, status: Status, reason: str) -> RunResult:
        return RunResult(status=status, ticks=self.ticks, time=self.clock.now() - self.started, reason=reason)

    def _halt(self, nodes: list[py_trees.behaviour.Behaviour]) -> None:
        """Stop whatever still runs (terminate(INVALID) on each), then shut every behaviour down."""
        try:
            if self.root.status == Status.RUNNING:
                self.root.stop(Status.INVALID)
        except Exception:
            log.exception("halting the tree")
        for node in nodes:
            try:
                node.shutdown()
            except Exception:
                log.exception("shutting down %s", node.name)


_PASS_ON = (
    py_trees.composites.Sequence,
    py_trees.composites.Selector,
    py_trees.composites.Parallel,
    py_trees.decorators.Retry,
    Guard,
    ForEach,
)
"""Composites whose tick, when each child they tick returns RUNNING and changes nothing, returns
RUNNING and changes nothing (exact types: a subclass may add work of its own)."""


def _waits(visited: list[py_trees.behaviour.Behaviour]) -> list[Callable[[], bool]] | None:
    """What to ask each period before ticking again, or None: the next tick is needed anyway.

    None unless every visited behaviour is RUNNING and either passes its children's statuses
    on or declares ``tick_needed()``.
    """
    waits: list[Callable[[], bool]] = []
    running = Status.RUNNING
    for node in visited:
        if node.status is not running:
            return None
        if type(node) in _PASS_ON:
            continue
        needed = getattr(node, "tick_needed", None)
        if needed is None:
            return None
        waits.append(needed)
    return waits or None  # nothing declared a wait (composites only): ticked


def _any_needed(waiting: list[Callable[[], bool]]) -> bool:
    """Whether one of the declared waits is over; a declaration that raises needs the tick."""
    try:
        return any(needed() for needed in waiting)
    except Exception:
        return True
