"""Stop signals (SIGTERM, SIGHUP) handled as Ctrl-C is: a controlled stop with everything recorded.

Python turns SIGINT into :class:`KeyboardInterrupt`, which the runner catches: it halts the
tree (each running skill stops its motion), closes the tick log with its end record, and the
job writes its results. SIGTERM and SIGHUP would end the process outright (exit 143 / 129,
nothing recorded). :func:`stop_on_signals` raises :class:`Terminated` (a KeyboardInterrupt
whose message names the signal) instead, once: a second signal during the stop is logged
and ignored, so the stop itself is never cut short.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

log = logging.getLogger(__name__)

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None
)
"""The signals that stop a run as Ctrl-C does (those this platform has)."""


_LATCHES: list[StopLatch] = []
"""The latches of the :func:`stop_on_signals` blocks now open (innermost last)."""


class Terminated(KeyboardInterrupt):
    """A stop asked for by a signal other than SIGINT.

    Args:
        signum: The signal's number.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


class StopLatch:
    """What :func:`stop_on_signals` saw, and whether a signal still raises.

    Attributes:
        signum: The first stop signal received (None: none yet).
        armed: Raise :class:`Terminated` on the first signal (True), or only remember it
            (False: after the run ended, while its records are written).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.armed = True
        self.pending: int | None = None

    def deliver(self) -> None:
        """Raise the signal that came while a record was written (:func:`deferred`), if one did."""
        signum, self.pending = self.pending, None
        if signum is not None:
            self(signum, None)

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        """The signal handler: raise :class:`Terminated` once while armed, else note the signal."""
        name = signal.Signals(signum).name
        if getattr(_DEFERRING, "depth", 0) and self.signum is None and self.armed:
            log.warning("%s while a record is written: it stops the run once the record is complete", name)
            self.pending = signum
            return
        if self.signum is not None or not self.armed:
            log.warning("%s while the run stops or writes its records: noted, not raised", name)
            self.signum = self.signum or signum
            return
        self.signum = signum
        log.warning("%s: stopping the run", name)
        raise Terminated(signum)


@contextlib.contextmanager
def stop_on_signals(signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[StopLatch]:
    """While inside, the first of ``signals`` raises :class:`Terminated` in the main thread.

    A later one (during the stop), or any after ``latch.armed = False``, is only noted. Outside
    the main thread (a Dask worker's thread) nothing is installed: Python lets only the main
    thread set signal handlers. The previous handlers come back on leaving.
    """
    latch = StopLatch()
    if threading.current_thread() is not threading.main_thread():
        yield latch
        return
    previous: dict[signal.Signals, Any] = {}
    _LATCHES.append(latch)
    try:
        for s in signals:
            previous[s] = signal.signal(s, latch)
        yield latch
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _LATCHES.remove(latch)


_DEFERRING = threading.local()


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """While inside, a stop signal (SIGTERM, SIGHUP) waits: a record being written is never cut in half.

    A stop signal raises asynchronously, between any two bytecodes; one that landed while a
    wire's record was being written to run.db left that wire with no reason. Inside, the
    latch of :func:`stop_on_signals` only notes it; it raises as the outermost block ends.
    """
    depth = getattr(_DEFERRING, "depth", 0)
    _DEFERRING.depth = depth + 1
    try:
        yield
    finally:
        _DEFERRING.depth = depth
    if depth == 0:
        for latch in list(_LATCHES):
            latch.deliver()
