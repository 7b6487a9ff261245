"""The first device fault of a run, as the cell's axes report it: the cause the records keep.

A skill that meets a faulted axis fails with what it sees (``retract: robot: faulted``), and
a recovery branch then fails on the same dead axis with another message; neither names why
the axis faulted (a GRBL ``ALARM:1``, a stalled motor). :class:`FaultWitness` looks at every
axis before and after each tick; the first that is in FAULT is recorded once, with the
controller's own words when the driver gives them (a ``ctl.check(owner)`` that raises the
pending fault, as the GRBL driver's axes have), and that fault becomes the cause of the wire
it stopped, of the job, and of every wire not attempted after it.

An axis in FAULT ends the job, as a dead sensor does (docs/procedure.md, "Device faults"): its
position is no longer known (GRBL's ALARM wants homing, a stalled motor has lost steps) and no
skill resets an axis, so a recovery branch could only drive the other axes around a dead one
(a stalled wrist cost 15 s of retries before). The witness stops every motion of the cell in
the tick it sees the fault, latches, and raises :class:`~pinsert.hal.health.DeviceLost`: the
run ends before the tree ticks again.
"""

from __future__ import annotations

import logging
from typing import Any

from pinsert.base.errors import PinsertError
from pinsert.hal.health import DeviceLost
from pinsert.hal.interfaces import MotionState

log = logging.getLogger(__name__)


def _axes(cell: Any) -> list[tuple[str, Any]]:
    out = [(f"robot.{n}", getattr(cell.robot, n)) for n in ("x", "y", "z")]
    out += [(f"wrist.{n}", getattr(cell.wrist, n)) for n in ("x", "z")]
    out.append(("platform", cell.platform.axis))
    return out


def _detail(axis: Any) -> str:
    """The controller's words for an axis in FAULT (when its driver gives them)."""
    ctl = getattr(axis, "ctl", None)
    check = getattr(ctl, "check", None)
    owner = getattr(axis, "_owner", None)
    if callable(check) and owner is not None:
        try:
            check(owner)
        except PinsertError as exc:
            return str(exc)
        except Exception as exc:  # a driver's own trouble: still a cause worth keeping
            return f"{type(exc).__name__}: {exc}"
    return "axis in FAULT"


class FaultWitness:
    """A pre- and post-tick handler that records each axis fault as it appears.

    The first of the run is :attr:`first` (the job's cause); it is the journal's
    :attr:`~pinsert.app.journal.Journal.cause` (that of the wire it stops) and a ``fault`` event
    of the records. Then every motion is stopped and the witness latches: :attr:`tripped` is
    the run's reason, and this call and every later one raise :class:`DeviceLost`.

    Args:
        cell: The cell.
        journal: The run's journal.
    """

    def __init__(self, cell: Any, journal: Any) -> None:
        self.axes = _axes(cell)
        self.journal = journal
        self.clock = cell.clock
        self.cell = cell
        self.first: str | None = None
        self.tripped: str | None = None
        self._error: DeviceLost | None = None

    def __call__(self, runner: Any) -> None:
        """Look at every axis.

        Raises:
            DeviceLost: an axis is in FAULT (and on every later call, once latched).
        """
        if self._error is not None:
            self.cell.stop_all()
            raise self._error
        faulted = None
        for name, axis in self.axes:
            try:
                if axis.state() is MotionState.FAULT:
                    faulted = (name, axis)
                    break
            except PinsertError:
                continue  # a lost device is the health guard's to judge
        if faulted is None:
            return
        name, axis = faulted
        now = self.clock.now()
        detail = _detail(axis)
        text = f"{name} fault at {now:.3f} s: {detail}"
        log.error("device fault: %s", text)
        self.first = text
        self.journal.note_cause(now, text)
        self.journal.note_event("fault", {"device": name, "reason": text})
        self.cell.stop_all()
        self._error = DeviceLost(name, "faulted", detail, now)
        self.tripped = self._error.reason
        raise self._error
