"""Safety rules that run every tick, outside the tree: the force watchdog.

The skills stop well below the force limit on their own; the watchdog is the second line:
if the fingertip force ever reaches its trip level, every motion of the cell is stopped at
once, whatever the tree is doing, and the run is told why.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any

from pinsert.base.errors import HalError

log = logging.getLogger(__name__)


class ForceWatchdog:
    """Pre-tick handler: stop all motion when the total fingertip force reaches ``trip`` newtons.

    Args:
        cell: The cell (its ``options['force_limit_n']`` is the limit, 10 N by default).
        trip_fraction: Trip at this fraction of the limit, leaving room for the stop latency.
    """

    def __init__(self, cell: Any, trip_fraction: float = 0.85) -> None:
        self.cell = cell
        self.limit = float(cell.options.get("force_limit_n", 10.0))
        self.trip = trip_fraction * self.limit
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
            # a stale or faulted sensor cannot vouch for the force: stop the vertical motion
            self.errors += 1
            if self.errors == 1 or self.errors % 1000 == 0:
                log.error("force watchdog: %s; stopping the robot's vertical axis", exc)
            with contextlib.suppress(HalError):
                self.cell.robot.y.stop()
            return
        self.errors = 0
        self.seen_sample = True
        if total >= self.trip:
            if self.tripped_at is None:
                log.error("force watchdog: %.2f N >= %.2f N; stopping all motion", total, self.trip)
            self.tripped_at = self.cell.clock.now()
            self.cell.stop_all()
