"""The base of the procedure's skills: phases, motion ownership, failure handling.

A :class:`CellSkill` is stepped once per tick through :meth:`CellSkill.step`, a small phase
machine that never blocks. The base class takes care of what every skill of a real cell
must do the same way:

* a device error (:class:`~pinsert.base.errors.HalError`) during a tick stops every motion the
  skill started and fails the skill with the device's message — the tree's recovery
  branches decide what happens next, and nothing crashes;
* ``terminate()`` stops every motion the skill started whenever the skill ends without
  success: pre-empted by a guard or a timeout (INVALID) or failed;
* a failure's reason goes to the feedback message (the tick log shows it) and to the run's
  journal, which the job report reads.

Phases: a skill with more than one step declares them as a nested ``enum.Enum`` named
``Phase`` whose values are the readable text the tick log shows, and one handler method
per member, named ``on_`` + the member's name in lower case. The default :meth:`CellSkill.step`
calls the handler of the current phase. A member without a handler, or a handler without a
member, is a ``TypeError`` when the class is defined (so at import, not on the cell)::

    class Lift(CellSkill):
        class Phase(enum.Enum):
            OPENING = "opening"
            LIFTING = "lifting"

        def start(self) -> None:
            self.c.gripper.open()
            self.set_phase(self.Phase.OPENING, timeout=3.0)

        def on_opening(self) -> Status: ...

        def on_lifting(self) -> Status: ...

A skill that finishes in one tick declares no ``Phase`` and overrides :meth:`CellSkill.step`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import Any, ClassVar

from pinsert.base.errors import HalError
from pinsert.bt.skill import EVERY_RESOURCE, PortInformation, Skill, Status
from pinsert.hal.interfaces import Cell, Frame, MotionState
from pinsert.hal.safety import CONTACT_THRESHOLD_N, approach_speed_limit
from pinsert.skills.support import FrameGate, MotionOwner


def port(t: Any, doc: str, required: bool = True, default: Any = None) -> PortInformation:
    """Declare a port (a shorter :class:`PortInformation`)."""
    return PortInformation(data_type=t, required=required, description=doc, default_value=default)


class SkillPhase(enum.Enum):
    """The phases every skill has before its own: built, and starting."""

    IDLE = "idle"
    START = "start"


HANDLER_PREFIX = "on_"
"""A phase handler's name: this prefix and the member's name in lower case."""


def _phase_table(cls: type) -> dict[enum.Enum, Callable[[Any], Status]]:
    """Each member of ``cls.Phase`` and its handler; TypeError when the two do not match one to one."""
    handlers = {n for n in dir(cls) if n.startswith(HANDLER_PREFIX) and callable(getattr(cls, n))}
    phases = getattr(cls, "Phase", None)
    if phases is None:
        if handlers:
            raise TypeError(f"{cls.__qualname__}: phase handlers {sorted(handlers)} but no Phase enum")
        return {}
    if not (isinstance(phases, type) and issubclass(phases, enum.Enum)):
        raise TypeError(f"{cls.__qualname__}.Phase must be an enum.Enum, not {phases!r}")
    expected = {HANDLER_PREFIX + m.name.lower(): m for m in phases}
    missing = [f"{m.name} (needs {h}())" for h, m in expected.items() if h not in handlers]
    extra = sorted(handlers - set(expected))
    if missing or extra:
        members = ", ".join(m.name for m in phases)
        why = []
        if missing:
            why.append("no handler for phase " + ", ".join(missing))
        if extra:
            why.append(f"handler {', '.join(extra)} matches no member of Phase ({members})")
        raise TypeError(f"{cls.__qualname__}: " + "; ".join(why))
    return {m: getattr(cls, h) for h, m in expected.items()}


class CellSkill(Skill):
    """A skill that drives the cell (see the module docstring).

    Subclasses implement :meth:`start` (called from ``initialise``) and either declare a
    ``Phase`` enum with one ``on_<phase>`` handler per member, or override :meth:`step`
    (called from ``update``), returning a Status.
    """

    _phase_handlers: ClassVar[dict[enum.Enum, Callable[[Any], Status]]] = {}
    NEEDS_CELL: ClassVar[bool] = True
    """A cell skill cannot run without a cell (``pinsert run --no-cell`` refuses it at its tree line)."""
    EXPECTS_CONTACT: ClassVar[bool] = False
    """Whether the skill touches something on purpose. While none running does, any fingertip force
    above the contact guard's threshold stops all motion and ends the run
    (:class:`pinsert.hal.safety.ContactGuard`)."""
    COMMANDS: ClassVar[frozenset[str]] = EVERY_RESOURCE
    """What the skill commands (see :attr:`pinsert.bt.skill.Skill.COMMANDS`). A cell skill that declares
    nothing owns every resource of the cell: the loader never lets it run beside another branch."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Check that every phase of ``cls.Phase`` has exactly one handler (see the module docstring)."""
        super().__init_subclass__(**kwargs)
        cls._phase_handlers = _phase_table(cls)

    def __init__(self, name: str = "", **params: Any) -> None:
        super().__init__(name, **params)
        self.motion = MotionOwner()
        self.journal: Any = None
        self.blackbox: Any = None
        self.gate: FrameGate | None = None
        self.phase: enum.Enum = SkillPhase.IDLE
        self.phase_text = SkillPhase.IDLE.value
        self._phase_since = 0.0
        self._deadline = math.inf
        self.failure_reason = ""
        self._ready: Callable[[], bool] | None = None
        """What the last tick declared it waits for (:meth:`wait_until`); None: the next tick is needed."""

    # -- lifecycle -----------------------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        """Receive the cell (``cell=``), clock and, in a job, the run's journal (``journal=``)."""
        super().setup(**kwargs)
        self.journal = kwargs.get("journal", self.journal)
        self.blackbox = kwargs.get("blackbox", self.blackbox)
        if self.cell is not None:
            self.gate = FrameGate(self.cell.camera)

    @property
    def c(self) -> Cell:
        """The cell (set up)."""
        assert self.cell is not None, f"{self.name}: setup(cell=...) was not called"
        return self.cell

    def initialise(self) -> None:
        """Reset and start."""
        self.motion = MotionOwner()
        self.failure_reason = ""
        self._deadline = math.inf
        self._ready = None
        self.set_phase(SkillPhase.START)
        try:
            self.start()
        except HalError as exc:
            self.failure_reason = str(exc)

    def update(self) -> Status:
        """One tick of the phase machine; device errors fail the skill safely.

        A FAILURE is told to the run's black box (``setup(blackbox=...)``), which keeps what
        the skill had seen and its :meth:`account`.
        """
        self._ready = None  # a wait declared by the tick before holds only until this one
        status = self._update()
        if status is Status.FAILURE and self.blackbox is not None:
            self.blackbox.skill_failed(self)
        return status

    def wait_until(self, ready: Callable[[], bool]) -> Status:
        """Return RUNNING, declaring that until ``ready()`` the next ticks would return RUNNING and do nothing else.

        For a phase that only waits (``if not self.robot_idle(): return self.wait_until(self.robot_idle)``):
        ``ready`` must be exactly the condition under which the tick would do something, and
        read what the tick reads. The declaration holds until the skill's next tick; a runner
        that skips idle ticks (:meth:`tick_needed`) asks ``ready`` every period instead of ticking.
        """
        self._ready = ready
        return Status.RUNNING

    def tick_needed(self) -> bool:
        """False while a :meth:`wait_until` declared by the last tick still holds and the phase has time left.

        A ``ready`` that raises (a device fault) needs the tick: the tick meets the same error and fails.
        """
        ready = self._ready
        if ready is None or self.failure_reason:
            return True
        try:
            return self.now() > self._deadline or bool(ready())
        except Exception:
            return True

    def _update(self) -> Status:
        if self.failure_reason:
            return self.fail(self.failure_reason)
        try:
            if self.now() > self._deadline:
                return self.fail(f"timed out in phase '{self.phase_text}'")
            status = self.step()
        except HalError as exc:
            return self.fail(str(exc))
        if status is Status.RUNNING and not self.feedback_message:
            self.feedback_message = self.phase_text
        return status

    def terminate(self, new_status: Status) -> None:
        """Stop every motion this skill started unless it succeeded."""
        if new_status is not Status.SUCCESS:
            errors = self.motion.stop_all()
            for err in errors:
                self.log.warning("%s: while stopping: %s", self.name, err)
            if new_status is Status.INVALID:
                self.log.debug("%s pre-empted in phase %s; motion stopped", self.name, self.phase_text)

    # -- for subclasses ------------------------------------------------------------------
    def start(self) -> None:
        """Called when the skill starts (override)."""

    def step(self) -> Status:
        """Called every tick: the current phase's handler (override when the skill has no ``Phase``)."""
        handler = self._phase_handlers.get(self.phase)
        if handler is None:
            return self.fail(f"unknown phase {self.phase_text}")
        return handler(self)

    def set_phase(self, phase: enum.Enum, timeout: float | None = None, text: str | None = None) -> None:
        """Enter ``phase``; optionally fail if it lasts longer than ``timeout`` seconds.

        Args:
            phase: A member of the skill's ``Phase`` (or :class:`SkillPhase`).
            timeout: Seconds after which the skill fails, naming the phase.
            text: What the tick log shows for it (default the member's value).

        Raises:
            TypeError: ``phase`` belongs to neither the skill's ``Phase`` nor :class:`SkillPhase`.
        """
        if not isinstance(phase, SkillPhase) and phase not in self._phase_handlers:
            raise TypeError(f"{type(self).__name__}: {phase!r} is not one of its phases")
        self.phase = phase
        self.phase_text = phase.value if text is None else text
        self.feedback_message = self.phase_text
        self._phase_since = self.now() if self.clock is not None else 0.0
        self._deadline = self._phase_since + timeout if timeout is not None else math.inf

    def account(self) -> dict[str, Any]:
        """The skill's own account: its phase (text and member), how long it was in it, and its measurements."""
        return {
            "phase": self.phase_text,
            "phase_name": self.phase.name,
            "in_phase_s": self.in_phase_for() if self.clock is not None else None,
            "measurements": self.measurements(),
        }

    def in_phase_for(self) -> float:
        """Seconds since the current phase began."""
        return self.now() - self._phase_since

    def fail(self, reason: str) -> Status:
        """Stop owned motion, record why, and return FAILURE."""
        self.motion.stop_all()
        self.failure_reason = reason
        self.feedback_message = reason
        self.log.info("%s failed: %s", self.name, reason)
        if self.journal is not None:
            self.journal.note_failure(self.name, reason)
        return Status.FAILURE

    def optional_input(self, name: str) -> Any:
        """The value of an optional input port without a default, or None when nothing wrote it."""
        return self.get_input(name) if self.blackboard_client.exists(name) else None

    def fresh_frame(self) -> Frame | None:
        """The next new frame from the camera (exposed after :meth:`want_frame_after`)."""
        assert self.gate is not None
        return self.gate.poll()

    def want_frame_after(self, t: float | None = None) -> None:
        """Accept only frames exposed from ``t`` (default now) on."""
        assert self.gate is not None
        self.gate.require_after(self.now() if t is None else t)

    def axes_idle(self) -> bool:
        """Whether every axis this skill moved is at rest; raises if one faulted."""
        bad = self.motion.faulted()
        if bad is not None:
            raise HalError(bad.name, "axis faulted")
        return self.motion.all_idle()

    def robot_idle(self) -> bool:
        """Whether the robot is at rest (raises HalError if it faulted)."""
        s = self.c.robot.state()
        if s is MotionState.FAULT:
            raise HalError("robot", "faulted")
        return s is MotionState.IDLE

    def options(self, key: str, default: Any) -> Any:
        """A value of the cell config's ``options:`` section."""
        return self.c.options.get(key, default)

    def safety(self, key: str, default: float) -> float:
        """A value of the cell's ``safety:`` section (``default`` for a cell without one, e.g. a mock)."""
        return float((self.c.options.get("safety") or {}).get(key, default))

    def contact_speed_limit(self, trip_n: float | None = None, ref: Any = None) -> float:
        """The fastest this skill may move toward a surface it may touch, mm/s (a property of the cell).

        From the cell's force limit (``safety.force_limit_n``), the force at which motion is
        stopped (``trip_n``; default: the contact guard's threshold for a skill that does not
        expect contact, the force watchdog's trip for one that does), the contact's stiffness,
        the stop latency and the braking deceleration (``safety.contact_stiffness_n_per_mm``,
        ``safety.stop_latency_s``, ``safety.stop_decel_mm_s2``: conservative bounds of the
        cell, default 25 N/mm, 5 ms and 2000 mm/s^2) and the tick period: see
        :func:`pinsert.hal.safety.approach_speed_limit`. With a taught reference (``ref``), the
        stiffness and stop time the LED touch measured count too: the larger of declared and measured.
        Never above the cell's ceiling near surfaces, ``safety.surface_speed_mm_s``.
        """
        limit = self.safety("force_limit_n", float(self.options("force_limit_n", 10.0)))
        if trip_n is None:
            trip_n = self.safety("trip_fraction", 0.85) * limit if self.EXPECTS_CONTACT else CONTACT_THRESHOLD_N
        stiffness = self.safety("contact_stiffness_n_per_mm", 25.0)
        latency = self.safety("stop_latency_s", 0.005)
        if ref is not None:
            k_measured = float(getattr(ref, "stiffness_n_per_mm", math.nan))
            t_measured = float(getattr(ref, "stop_time_s", math.nan))
            stiffness = max(stiffness, k_measured) if math.isfinite(k_measured) else stiffness
            latency = max(latency, t_measured) if math.isfinite(t_measured) else latency
        physics = approach_speed_limit(limit, trip_n, stiffness, latency, 1.0 / float(self.options("tick_hz", 1000.0)),
                                       self.safety("stop_decel_mm_s2", 2000.0))
        return min(physics, self.safety("surface_speed_mm_s", 30.0))
