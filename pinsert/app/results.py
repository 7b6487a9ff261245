"""A job's results: the wires' records as results.json gives them, each wire's outcome, the table.

``results.json`` is written from the run's store (:mod:`pinsert.app.runstore`) by
:func:`pinsert.app.jobs.run_job`; the outcome of a wire (``inserted``, ``wrong_hole``,
``stopped``, ``unexpected_contact``, ``skipped``, ``not_attempted``) is decided here.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pinsert.app import runstore
from pinsert.app.journal import WireEntry

if TYPE_CHECKING:
    from pinsert.app.jobs import Job


def _entries(store: runstore.RunStore) -> list[WireEntry]:
    """The wires' records as the run's store holds them (what ``results.json`` is written from)."""
    return [WireEntry(hole=r["hole"], started_at=r["started_at"], start_tick=r["start_tick"], inserted=r["inserted"],
                      reason=r["reason"], peak_force_n=r["peak_force_n"], finished_at=r["finished_at"],
                      end_tick=r["end_tick"], failures=r["failures"], truth=r["truth"]) for r in store.wires()]


def _results(
    job: Job,
    cell_file: Path,
    seed: int,
    entries: list[WireEntry],
    wall: float,
    cell_time: float,
    status: str,
    reason: str,
) -> dict[str, Any]:
    by_hole = {}
    for entry in entries:
        by_hole[entry.hole] = entry  # the last record of a hole wins
    wires = []
    for w in job.wires:
        e = by_hole.get(w.hole)
        if e is None:
            wires.append({"wire": w.name, "hole": w.hole, "entered_hole": None, "outcome": "not_attempted",
                          "inserted": False,
                          "reason": f"not attempted (run ended: {reason or status})",
                          "lateral_error_mm": None, "peak_force_n": 0.0, "cycle_time_s": 0.0, "ticks": 0})
            continue
        lat = e.truth.get("lateral_error_mm")
        entered = e.truth.get("entered_hole")
        outcome = _wire_outcome(bool(e.inserted), w.hole, entered, e.reason, e.truth.get("stopped_by"))
        why = e.reason
        if outcome == "stopped" and e.truth.get("stopped_where"):
            why = f"{why}; {e.truth['stopped_where']}"
        if outcome == "stopped" and entered is not None and e.truth.get("in_fingers"):
            why = f"{why}; its pin {float(e.truth.get('depth_mm') or 0.0):.2f} mm into hole {entered} (simulator truth)"
        wires.append({
            "wire": w.name,
            "hole": w.hole,
            "entered_hole": entered,  # from the simulator's truth; None without it or when no pin went in
            "outcome": outcome,
            "inserted": outcome == "inserted",
            "reason": (f"wrong_hole: the pin entered hole {entered}, not hole {w.hole}" if outcome == "wrong_hole"
                       else why if not e.inserted else None),
            "lateral_error_mm": None if lat is None or not math.isfinite(lat) else float(lat),
            "peak_force_n": float(e.truth.get("peak_force_n", e.peak_force_n)),
            "cycle_time_s": float((e.finished_at or cell_time) - e.started_at),
            "ticks": int((e.end_tick or 0) - e.start_tick),
        })
    return {
        "job": job.name,
        "cell": str(cell_file),
        "seed": seed,
        "wires": wires,
        "summary": {
            "inserted": sum(1 for w in wires if w["inserted"]),
            "wrong_hole": sum(1 for w in wires if w["outcome"] == "wrong_hole"),
            "total": len(wires),
            "wall_time_s": wall,
            "cell_time_s": cell_time,
            "outcome": status,
            "reason": reason,
        },
    }


def _wire_outcome(inserted: bool, hole: int, entered: int | None, reason: str | None,
                  stopped_by: str | None = None) -> str:
    """A wire's outcome: ``inserted``, ``wrong_hole``, ``stopped``, ``unexpected_contact`` or ``skipped``.

    ``wrong_hole``: the pin is in any hole but its own (a miswire), whatever the cell believed.
    ``stopped``: the run ended while the wire was under way (a time limit, a signal, a safety
    trip, a device fault): its reason says by what and where its pin was.
    """
    if entered is not None and entered != hole:
        return "wrong_hole"
    if inserted:
        return "inserted"
    if stopped_by is not None:
        return "stopped"
    if reason and reason.startswith("unexpected contact"):
        return "unexpected_contact"
    return "skipped"


def format_table(results: dict[str, Any]) -> Any:
    """A rich Table of the results, one row a wire."""
    from rich.table import Table

    t = Table(title=f"job {results['job']} (seed {results['seed']})")
    for col, just in (("wire", "left"), ("hole", "right"), ("result", "left"), ("lateral error mm", "right"),
                      ("peak N", "right"), ("cycle s", "right"), ("ticks", "right")):
        t.add_column(col, justify=just)  # type: ignore[arg-type]
    for w in results["wires"]:
        lat = "-" if w["lateral_error_mm"] is None else f"{w['lateral_error_mm']:.3f}"
        res = ("inserted" if w["inserted"] else f"WRONG HOLE {w['entered_hole']}" if w["outcome"] == "wrong_hole"
               else f"skipped: {w['reason']}")
        t.add_row(w["wire"], str(w["hole"]), res, lat, f"{w['peak_force_n']:.2f}", f"{w['cycle_time_s']:.2f}",
                  str(w["ticks"]))
    s = results["summary"]
    t.caption = (f"{s['inserted']}/{s['total']} inserted; cell time {s['cell_time_s']:.1f} s, "
                 f"wall time {s['wall_time_s']:.1f} s")
    return t
