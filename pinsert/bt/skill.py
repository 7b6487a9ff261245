"""The base class of every skill: a py_trees behaviour with typed ports and parameters.

A skill is a :class:`py_trees.ports.BehaviourWithPorts` that also declares typed
*parameters* (fixed when the tree is built, from YAML) and reaches the cell only through the
HAL, handed to it in :meth:`Skill.setup`.

Lifecycle (py_trees): ``__init__`` only configures (a tree can be built, validated and drawn
with no cell present); ``setup(cell=...)`` connects once; ``initialise()`` resets each time
the skill starts; ``update()`` is quick and never blocks; ``terminate(new_status)`` cleans
up and, when ``new_status`` is INVALID (pre-empted), stops every motion the skill started.

Example::

    class Wait(Skill):
        \"\"\"Succeed after a number of seconds on the cell's clock.\"\"\"

        PARAMETERS = {"seconds": Param(float, 1.0, "how long to wait")}
        INPUT_PORTS = {}
        OUTPUT_PORTS = {"waited": PortInformation(float, description="how long it waited, s")}

        def initialise(self) -> None:
            self._until = self.clock.now() + self.params["seconds"]

        def update(self) -> Status:
            if self.clock.now() < self._until:
                return Status.RUNNING
            self.set_output("waited", self.params["seconds"])
            return Status.SUCCESS
"""

from __future__ import annotations

import inspect
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, PortInformation

from pinsert.base.clock import Clock
from pinsert.base.errors import ConfigError

__all__ = ["EVERY_RESOURCE", "REQUIRED", "RESOURCES", "Param", "PortInformation", "Skill", "Status"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Marks a parameter that has no default and must be given in the tree."""

RESOURCES: frozenset[str] = frozenset({
    "robot.x", "robot.y", "robot.z",  # the arm's axes (a coordinated move or a stop commands all three)
    "wrist.x", "wrist.z",  # the wrist's two lead screws
    "platform",  # the fingertip platform: its turn, zero and beam arming
    "gripper",  # open, close
    "light.front", "light.back",  # on, off, level
    "camera",  # exposure, gain (reading a frame is free)
    "forces",  # tare of the fingertip force sensors (reading a force is free)
    "stations.feeder", "stations.fixture",  # present a pin, load a connector
})
"""What a skill can command: the names a :attr:`Skill.COMMANDS` declaration may hold.

Each is one thing of the cell that two behaviours must not command at the same time; reading
a device (a position, a frame, a force) commands nothing.
"""

EVERY_RESOURCE: frozenset[str] = RESOURCES
"""The declaration of a skill that owns the whole cell (the default of a cell skill that declares nothing)."""


@dataclass(frozen=True)
class Param:
    """Declaration of one skill parameter.

    Args:
        type: The Python type of the value (``float`` also accepts integers).
        default: The default, or :data:`REQUIRED`.
        doc: One line for ``pinsert skills``.
        choices: Allowed values, when the parameter is an enumeration.
        min: Smallest allowed value (numbers).
        max: Largest allowed value (numbers).
        finite: A float must be finite (default True): NaN is false for every bound, so a
            NaN would switch a limit off, and an infinity never ends a wait. Declare
            ``finite=False`` only where infinity means something (then NaN is still refused).

    Raises:
        ConfigError: (at the declaration) a bound is NaN, ``min > max``, or the default is
            outside the declaration.
    """

    type: type
    default: Any = REQUIRED
    doc: str = ""
    choices: tuple[Any, ...] | None = None
    min: float | None = None
    max: float | None = None
    finite: bool = True

    def __post_init__(self) -> None:
        for bound in (self.min, self.max):
            if bound is not None and (isinstance(bound, bool) or not isinstance(bound, int | float)
                                      or math.isnan(bound)):
                raise ConfigError(f"Param bounds must be numbers, got min={self.min!r}, max={self.max!r}")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ConfigError(f"Param min {self.min} is above its max {self.max}")
        if not self.required and self.default is not None:
            self.check("default", self.default)

    @property
    def required(self) -> bool:
        """Whether the tree must give this parameter."""
        return self.default is REQUIRED

    def check(self, name: str, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ConfigError (no location)."""
        t: Any = self.type
        if t is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and t is not bool:
            raise ConfigError(f"parameter '{name}' must be {t.__name__}, got a boolean")
        if not isinstance(value, t):
            raise ConfigError(f"parameter '{name}' must be {t.__name__}, got {type(value).__name__} {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"parameter '{name}' must be one of {list(self.choices)}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value) and (self.finite or math.isnan(value)):
            what = "a finite number" if self.finite else "a number (not NaN)"
            raise ConfigError(f"parameter '{name}' must be {what}, got {value!r}")
        if self.min is not None and value < self.min:
            raise ConfigError(f"parameter '{name}' must be >= {self.min}, got {value!r}")
        if self.max is not None and value > self.max:
            raise ConfigError(f"parameter '{name}' must be <= {self.max}, got {value!r}")
        return value


class _SkillLog:
    """A skill's ``logging.Logger`` that is also callable as py_trees' ``PortsMixin.log``.

    ``self.log.info(...)`` logs through :mod:`logging`; ``self.log(level, msg)`` (what
    ``PortsMixin.log_debug`` and friends call) still works, instead of being shadowed.
    """

    def __init__(self, skill: BehaviourWithPorts, logger: logging.Logger) -> None:
        self._skill = skill
        self._logger = logger

    def __call__(self, level: Any, msg: str, return_only: bool = False, print_name: bool = True) -> str:
        return BehaviourWithPorts.log(self._skill, level, msg, return_only=return_only, print_name=print_name)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._logger, name)


class Skill(BehaviourWithPorts):
    """Base of every pinsert skill (see the module docstring)."""

    PARAMETERS: ClassVar[dict[str, Param]] = {}
    COMMANDS: ClassVar[frozenset[str]] = frozenset()
    """What the skill commands (names of :data:`RESOURCES`), not what it only reads.

    The loader refuses a ``parallel`` two of whose branches hold skills commanding a common
    one. A plain skill (wait, fail, check_value...) commands nothing; a cell skill that declares
    nothing owns :data:`EVERY_RESOURCE` (``pinsert.skills.base.CellSkill``), so it never runs
    beside anything. A name outside :data:`RESOURCES` is a TypeError when the class is defined.
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Check the class's :attr:`COMMANDS` declaration (a frozenset of names of :data:`RESOURCES`)."""
        super().__init_subclass__(**kwargs)
        declared = cls.__dict__.get("COMMANDS")
        if declared is None:
            return
        if not isinstance(declared, frozenset) or not all(isinstance(r, str) for r in declared):
            raise TypeError(f"{cls.__qualname__}.COMMANDS must be a frozenset of resource names, not {declared!r}")
        unknown = sorted(declared - RESOURCES)
        if unknown:
            raise TypeError(f"{cls.__qualname__}.COMMANDS: unknown resource(s) {', '.join(unknown)}; "
                            f"known: {', '.join(sorted(RESOURCES))}")

    def __init__(self, name: str = "", **params: Any) -> None:
        super().__init__(name=name or type(self).__name__)
        self.params: Mapping[str, Any] = MappingProxyType(self.check_params(params))
        self.cell: Any = None
        self.clock: Clock | None = None
        self.log: Any = _SkillLog(self, logging.getLogger(f"pinsert.skills.{type(self).__name__}"))

    @classmethod
    def check_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """Validate ``params`` against :attr:`PARAMETERS`; return them with defaults filled in."""
        out: dict[str, Any] = {}
        for key in params:
            if key not in cls.PARAMETERS:
                known = ", ".join(sorted(cls.PARAMETERS)) or "none"
                raise ConfigError(f"unknown parameter '{key}' of {cls.__name__} (it takes: {known})")
        for key, decl in cls.PARAMETERS.items():
            if key in params:
                out[key] = decl.check(key, params[key])
            elif decl.required:
                raise ConfigError(f"missing required parameter '{key}' of {cls.__name__}")
            else:
                out[key] = decl.default
        return out

    @classmethod
    def summary(cls) -> str:
        """The first line of the class docstring."""
        doc = inspect.getdoc(cls) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""

    def setup(self, **kwargs: Any) -> None:
        """Receive the cell (``cell=``) and clock (``clock=``, default the cell's)."""
        self.cell = kwargs.get("cell", self.cell)
        clock = kwargs.get("clock")
        if clock is None and self.cell is not None:
            clock = getattr(self.cell, "clock", None)
        self.clock = clock

    def set_output(self, port_name: str, value: Any) -> None:
        """Write ``value`` to the output port ``port_name`` (where its remapping points).

        The value is checked against the port's declared type. py_trees 2.6 writes outputs
        with ``PortsMixin._set_output``, which it keeps private; this is the skill's public
        name for it (read them back with py_trees' ``get_last_output``).

        Raises:
            KeyError: ``port_name`` is not one of :attr:`OUTPUT_PORTS`.
            TypeError: ``value`` is not of the port's type.
        """
        self._set_output(port_name, value)

    def tick_needed(self) -> bool:
        """Whether this skill's next tick may do anything but return RUNNING again (default: always).

        Asked by a runner in its ``skip_idle`` mode (:class:`pinsert.bt.runner.Runner`), every
        period, of each RUNNING skill the last tick visited: when none of the visited
        behaviours needs its tick, the tree's tick is skipped (the clock, the simulated world
        and the runner's handlers go on as before). A skill returns False only when it knows its
        ``update()`` would return RUNNING and change nothing -- no command, no output, no
        state of its own -- e.g. while it waits for an axis that is still moving or for a time
        that has not come. It must then read whatever its ``update()`` would read (a device's
        state, the clock): the answer is asked again every period, and the first True ticks it
        at that very period, as if no tick had been skipped. The default (True) ticks every
        period, the behaviour of a runner without the mode.
        """
        return True

    def now(self) -> float:
        """The cell clock's time."""
        assert self.clock is not None, f"{self.name}: setup(cell=...) was not called"
        return self.clock.now()

    def update(self) -> Status:
        """Subclasses implement the tick."""
        raise NotImplementedError

    # -- the skill's own account (the run's black box writes it when the skill fails) ----------
    def account(self) -> dict[str, Any]:
        """Where the skill is and what it measured: ``{"phase": ..., "measurements": {...}}``.

        The default: its feedback message as the phase, and :meth:`measurements`.
        """
        return {"phase": self.feedback_message, "measurements": self.measurements()}

    def measurements(self) -> dict[str, Any]:
        """What the skill has measured so far, by name (override; JSON-able values or dataclasses)."""
        return {}

    def annotations(self) -> dict[str, Any]:
        """What to draw on the skill's frames (override).

        Keyword arguments of :func:`pinsert.perception.debugview.draw`: ``strips``, ``tip``,
        ``centroid``, ``holes``, ``predicted``, ``reference``, ``window``, ``mark``.
        """
        return {}
