"""The run's journal: what happened to each wire, and the pictures worth keeping.

Skills that drive a job write here (through ``setup(journal=...)``); the job runner reads
it to build ``results.json`` and the report table. Without a journal (unit tests, a bare
tree) the skills simply skip it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.app.signals import deferred
from pinsert.base.clock import Clock

log = logging.getLogger(__name__)


@dataclass
class WireEntry:
    """One wire's record."""

    hole: int
    started_at: float
    start_tick: int
    inserted: bool = False
    reason: str | None = None
    peak_force_n: float = 0.0
    finished_at: float | None = None
    end_tick: int | None = None
    failures: list[str] = field(default_factory=list)
    truth: dict[str, Any] = field(default_factory=dict)


class Journal:
    """Collects per-wire records, failure reasons and debug frames during a run.

    Args:
        clock: The cell's clock (times of the records).
        out_dir: Where debug frames are written (None: keep none).
        tick: A callable returning the runner's current tick number.
    """

    def __init__(self, clock: Clock, out_dir: Path | None = None, tick: Any = None) -> None:
        self.clock = clock
        self.out_dir = out_dir
        self._tick = tick or (lambda: 0)
        self.wires: list[WireEntry] = []
        self.failures: list[tuple[float, str, str]] = []
        self.frames_written: list[Path] = []
        self.on_wire_begin: list[Any] = []
        self.on_wire_end: list[Any] = []
        self.on_event: list[Any] = []
        self.cause: tuple[float, str] | None = None
        """The latest device fault (cell time, what): the cause of the wire it stopped."""
        """Called with ``(kind, detail)`` for a skill's failure (``failure``), a phase's picture
        (``phase``) and a peak force (``peak``): the run's durable records."""

    @property
    def current(self) -> WireEntry | None:
        """The wire being worked on, if any."""
        if self.wires and self.wires[-1].finished_at is None:
            return self.wires[-1]
        return None

    def begin_wire(self, hole: int) -> None:
        """Open a record for the wire going into ``hole`` (stop signals wait until it is written)."""
        with deferred():
            self._begin_wire(hole)

    def _begin_wire(self, hole: int) -> None:
        cur = self.current
        if cur is not None:
            # a wire left open (its branch failed without a record): close it honestly
            self.finish_wire(False, self.last_failure() or "abandoned", None)
        entry = WireEntry(hole=hole, started_at=self.clock.now(), start_tick=self._tick())
        self.wires.append(entry)
        for cb in self.on_wire_begin:
            cb(entry)

    def finish_wire(self, inserted: bool, reason: str | None, peak_force: float | None) -> None:
        """Close the current wire's record (stop signals wait until it is written: :func:`deferred`)."""
        with deferred():
            self._finish_wire(inserted, reason, peak_force)

    def _finish_wire(self, inserted: bool, reason: str | None, peak_force: float | None) -> None:
        cur = self.current
        if cur is None:
            log.warning("finish_wire with no wire open")
            return
        cur.inserted = inserted
        if not inserted and self.cause is not None and self.cause[0] >= cur.started_at and (
                self.cause[1] not in (reason or "")):
            reason = f"{self.cause[1]}; then {reason}" if reason else self.cause[1]  # the first fault leads
        cur.reason = reason
        if peak_force is not None:
            cur.peak_force_n = max(cur.peak_force_n, peak_force)
        cur.finished_at = self.clock.now()
        cur.end_tick = self._tick()
        for cb in self.on_wire_end:
            cb(cur)

    def note_cause(self, t: float, what: str) -> None:
        """A device fault seen at cell time ``t``: the cause of the wire in progress (see :meth:`finish_wire`)."""
        self.cause = (t, what)

    def close_open(self, reason: str) -> None:
        """Close a wire left open when the run ended (its branch never recorded an outcome)."""
        if self.current is not None:
            self.finish_wire(False, self.last_failure() or f"run ended: {reason}", None)

    def note_failure(self, skill: str, reason: str) -> None:
        """Remember a skill's failure (the reason a hole is skipped)."""
        self.failures.append((self.clock.now(), skill, reason))
        cur = self.current
        if cur is not None:
            cur.failures.append(f"{skill}: {reason}")
        self.note_event("failure", {"skill": skill, "reason": reason})

    def note_peak(self, force: float) -> None:
        """Remember an insertion's peak force."""
        cur = self.current
        if cur is not None:
            cur.peak_force_n = max(cur.peak_force_n, force)
        self.note_event("peak", {"force_n": float(force)})

    def last_failure(self) -> str | None:
        """The most recent failure of the current wire (or of the run)."""
        cur = self.current
        if cur is not None and cur.failures:
            return cur.failures[-1]
        return f"{self.failures[-1][1]}: {self.failures[-1][2]}" if self.failures else None

    def note_event(self, kind: str, detail: dict[str, Any]) -> None:
        """Tell the records of an event (``failure``, ``phase``, ``peak``, ``trip``, ...)."""
        for cb in self.on_event:
            try:
                cb(kind, detail)
            except Exception:
                log.exception("recording the %s event", kind)

    def debug_frame(self, phase: str, image: npt.NDArray[np.uint8], **overlays: Any) -> None:
        """Save an annotated frame of a phase (one per phase per wire); the phase is an event of the records."""
        found = getattr(overlays.get("holes"), "found", None)  # a HoleAnalysis: the holes seen open
        self.note_event("phase", {"phase": phase, **({"open": sorted(int(k) for k in found)} if found is not None
                                                     else {})})
        if self.out_dir is None:
            return
        from pinsert.perception import debugview

        cur = self.current
        prefix = f"wire{len(self.wires):02d}_hole{cur.hole}" if cur is not None else "setup"
        path = self.out_dir / "frames" / f"{prefix}_{phase}.png"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            holes = overlays.pop("holes", None)
            if holes is not None and not isinstance(holes, dict):  # a HoleAnalysis
                overlays.setdefault("window", holes.window)
                overlays.setdefault("mark", holes.mark)
                overlays["predicted"] = {k: v for k, v in holes.predicted.items() if k not in holes.found}
                holes = holes.found
            bgr = debugview.draw(image, holes=holes, text=f"{prefix} {phase} t={self.clock.now():.3f}s", **overlays)
            debugview.save_png(path, bgr)
            self.frames_written.append(path)
        except Exception as exc:
            log.warning("could not save debug frame %s: %s", path, exc)
