"""Generic utility skills: waiting, logging, fixed outcomes and blackboard values.

None of these touches a device; they run on any cell, or with no cell at all, and are the
building blocks of the demo tree (``trees/demo.yaml``) and of the framework's tests.
"""

from __future__ import annotations

import logging
import time
from typing import Any, ClassVar

from py_trees.ports import NoDataAvailable

from pinsert.base.clock import Clock
from pinsert.bt.skill import Param, PortInformation, Skill, Status

__all__ = ["CheckValue", "Count", "Fail", "LogMessage", "SetValue", "Succeed", "Wait"]

_LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


class _MonotonicClock:
    """Fallback when a skill is ticked without ``setup(clock=...)``: wall time."""

    simulated = False

    def now(self) -> float:
        return time.monotonic()

    def wait_until(self, t: float) -> None:  # pragma: no cover - never waited on
        delay = t - self.now()
        if delay > 0:
            time.sleep(delay)


def _clock(skill: Skill) -> Clock:
    return skill.clock if skill.clock is not None else _MonotonicClock()


class Wait(Skill):
    """Succeed after a number of seconds on the cell's clock (RUNNING until then)."""

    PARAMETERS = {"seconds": Param(float, 1.0, "how long to wait, s", min=0.0)}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def initialise(self) -> None:
        """Start the wait."""
        self._until = _clock(self).now() + self.params["seconds"]

    def update(self) -> Status:
        """SUCCESS once the time is up."""
        remaining = self._until - _clock(self).now()
        if remaining <= 1e-12:
            self.feedback_message = "done"
            return Status.SUCCESS
        self.feedback_message = f"{remaining:.3f} s to go"
        return Status.RUNNING

    def tick_needed(self) -> bool:
        """Only once the time is up (until then a tick only rewrites the feedback message)."""
        return self._until - _clock(self).now() <= 1e-12


class Succeed(Skill):
    """Succeed at once (a placeholder, or the last resort of a fallback)."""

    PARAMETERS = {"message": Param(str, "", "feedback message shown in the tick log")}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def update(self) -> Status:
        """Always SUCCESS."""
        self.feedback_message = self.params["message"]
        return Status.SUCCESS


class Fail(Skill):
    """Fail at once, with a message (to end a branch on purpose)."""

    PARAMETERS = {"message": Param(str, "failed on purpose", "why; shown by 'pinsert show'")}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def update(self) -> Status:
        """Always FAILURE."""
        self.feedback_message = self.params["message"]
        return Status.FAILURE


class LogMessage(Skill):
    """Log a message (to the run's log and tick log) and succeed."""

    PARAMETERS = {
        "message": Param(str, doc="the text to log"),
        "level": Param(str, "info", "debug, info, warning or error", choices=tuple(_LEVELS)),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def update(self) -> Status:
        """Log, then SUCCESS."""
        self.log.log(_LEVELS[self.params["level"]], "%s", self.params["message"])
        self.feedback_message = self.params["message"]
        return Status.SUCCESS


class SetValue(Skill):
    """Write the value on port 'value' to the key wired to port 'out', and succeed."""

    PARAMETERS: ClassVar[dict[str, Param]] = {}
    INPUT_PORTS = {"value": PortInformation(object, description="the value to write (usually a constant)")}
    OUTPUT_PORTS = {"out": PortInformation(object, description="where to write it")}

    def update(self) -> Status:
        """Copy, then SUCCESS."""
        value = self.get_input("value")
        self.set_output("out", value)
        self.feedback_message = f"set {value!r}"
        return Status.SUCCESS


class CheckValue(Skill):
    """Succeed while a blackboard value equals 'expected' or lies within [min, max]; else fail.

    A condition: use it as a guard, or first in a reactive sequence.
    """

    PARAMETERS = {
        "min": Param(float, None, "smallest accepted value (numbers)"),
        "max": Param(float, None, "largest accepted value (numbers)"),
    }
    INPUT_PORTS = {
        "value": PortInformation(object, description="the value to check"),
        "expected": PortInformation(object, required=False, description="the value it must equal, if given"),
    }
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def update(self) -> Status:
        """SUCCESS when every given condition holds."""
        value: Any = self.get_input("value")
        if self.blackboard_client.exists("expected"):
            expected = self.get_input("expected")
            if value != expected:
                self.feedback_message = f"{value!r} != {expected!r}"
                return Status.FAILURE
        lo, hi = self.params["min"], self.params["max"]
        if lo is not None or hi is not None:
            if isinstance(value, bool) or not isinstance(value, int | float):
                self.feedback_message = f"{value!r} is not a number"
                return Status.FAILURE
            if lo is not None and value < lo:
                self.feedback_message = f"{value!r} is below the minimum {lo:g}"
                return Status.FAILURE
            if hi is not None and value > hi:
                self.feedback_message = f"{value!r} is above the maximum {hi:g}"
                return Status.FAILURE
        self.feedback_message = f"{value!r} ok"
        return Status.SUCCESS


class Count(Skill):
    """Add one to an integer counter on the blackboard each time it runs, and succeed."""

    PARAMETERS = {"step": Param(int, 1, "how much to add")}
    INPUT_PORTS = {"start": PortInformation(int, required=False, default_value=0, description="initial value")}
    OUTPUT_PORTS = {"count": PortInformation(int, description="the counter")}

    def update(self) -> Status:
        """Increment, then SUCCESS."""
        try:
            current = self.get_last_output("count")
        except NoDataAvailable:
            current = self.get_input("start")
        self.set_output("count", current + self.params["step"])
        self.feedback_message = f"count {current + self.params['step']}"
        return Status.SUCCESS
