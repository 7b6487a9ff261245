"""The run's signal trace: what the skills read from the cell, for the whole run, in ``signals.jsonl``.

The black box (:mod:`pinsert.app.blackbox`) keeps only the last seconds before a failure. The
trace keeps the whole run, at ``options.blackbox.trace_hz`` rows a second of cell time (100 by
default), so that ``pinsert view`` can plot the fingertip forces, the axes, the beams and the
lights against cell time with its scrubber. It is read from the black box's :class:`Tape`, which
records at the HAL boundary what the skills received: nothing is read from the cell again, so
a run with the trace is the run without it.

``signals.jsonl`` holds one JSON object a line: a header ``{"pinsert_signals": 1, "hz": 100}``,
then rows ``{"t": seconds, "tick": N, "v": {signal: value, ...}}`` with the signals that changed
since the row before (a force is the largest magnitude read in the row's period, so a peak is
never lost between rows; any other signal its newest value). The file is flushed about once a
second of wall time, so a viewer can follow a run in progress.
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import IO, Any

from pinsert.app.blackbox import BlackBox

log = logging.getLogger(__name__)

FILE = "signals.jsonl"
"""The trace's file in a run directory."""
FORMAT = 1


def _plain(value: Any) -> Any:
    """A JSON value for a signal's reading (numbers, booleans, enum names), or None when it has none."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return value if math.isfinite(value) else None
    name = getattr(value, "name", None)
    if isinstance(name, str):
        return name
    if isinstance(value, tuple | list) and len(value) <= 4:
        items = [_plain(v) for v in value]
        return items if all(i is not None for i in items) else None
    return None


class Trace:
    """A post-tick handler writing the run's signals (see the module docstring).

    Args:
        box: The run's black box (its tape is read).
        out_dir: The run directory.
        hz: Rows a second of cell time (> 0).
    """

    def __init__(self, box: BlackBox, out_dir: str | Path, hz: float) -> None:
        self.tape = box.tape
        self.path = Path(out_dir) / FILE
        self.period = 1.0 / float(hz)
        self._fh: IO[str] | None = self.path.open("a", encoding="utf-8")
        self._fh.write(json.dumps({"pinsert_signals": FORMAT, "hz": float(hz)}) + "\n")
        self._next = -math.inf
        self._since = -math.inf
        self._last: dict[str, Any] = {}
        self._flushed = time.monotonic()
        self.rows = 0

    def __call__(self, runner: Any) -> None:
        """Write a row when a period of cell time has passed (never raises: the trace must not stop a run)."""
        fh = self._fh
        if fh is None:
            return
        now = float(self.tape.now())
        if now < self._next:
            return
        try:
            changed = self._changes(now)
            if changed:
                fh.write(json.dumps({"t": round(now, 6), "tick": int(getattr(runner, "ticks", 0)), "v": changed})
                         + "\n")
                self.rows += 1
            if time.monotonic() - self._flushed > 1.0:
                fh.flush()
                self._flushed = time.monotonic()
        except (OSError, ValueError, TypeError) as exc:
            log.warning("signal trace stopped: %s", exc)
            self.close()
            return
        self._since, self._next = now, now + self.period

    def _changes(self, now: float) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, q in self.tape.signals.items():
            if not q:
                continue
            if name.startswith("force"):
                peak: Any = None
                for t, v in reversed(q):  # newest first: this period's reads only
                    if t <= self._since:
                        break
                    if isinstance(v, int | float) and (peak is None or abs(v) > abs(peak)):
                        peak = v
                if peak is None:
                    continue
                value = _plain(peak)
            else:
                value = _plain(q[-1][1])
            if value is not None and self._last.get(name) != value:
                out[name] = value
                self._last[name] = value
        return out

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        fh, self._fh = self._fh, None
        if fh is not None:
            try:
                fh.close()
            except OSError as exc:
                log.warning("signal trace: %s", exc)


def open_trace(box: BlackBox | None, out_dir: str | Path) -> Trace | None:
    """The run's trace, when the black box is on and ``trace_hz`` > 0; None otherwise (or unwritable)."""
    if box is None or box.settings.trace_hz <= 0:
        return None
    try:
        return Trace(box, out_dir, box.settings.trace_hz)
    except OSError as exc:
        log.warning("no signal trace: %s", exc)
        return None
