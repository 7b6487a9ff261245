"""Safety rules that run every tick, outside the tree: the force watchdog.

The skills stop well below the force limit on their own; the watchdog is the second line:
if the fingertip force ever reaches its trip level, every motion of the cell is stopped at
once, whatever the tree is doing, and the run is told why.
"""

from __future__ import annotations

import contextlib
import logging
import math
from typing import Any

from pinsert.base.errors import ConfigError, HalError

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
