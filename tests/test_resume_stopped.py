"""Issue 12, review: a wire stopped mid-insertion (not killed) is recorded so, and a resume never enters its hole twice.

The run is stopped with the production pin partly in hole 12 -- by the time limit, by SIGTERM,
by a fingertip gauge going silent -- then resumed. The simulator's truth counts every entry of a
pin into a hole, across both processes' worth of runs: each hole once.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from pinsert.app.jobs import run_job
from pinsert.app.runstore import DB_NAME
from pinsert.hal.sim.oracle import oracle_for

ROOT = Path(__file__).resolve().parent.parent
JOB = ROOT / "configs/jobs/demo.yaml"
STOP_S = 21.5  # demo, seed 0: the pin of the first wire (hole 12) is 2-5 mm into its hole, short of its detent


class Entries:
    """A post-tick handler: the hole the gripped pin is in, tick by tick (simulator truth)."""

    def __init__(self, seen: list[int | None]) -> None:
        self.seen = seen

    def __call__(self, runner: Any) -> None:
        hole = oracle_for(runner.cell).captured_hole()
        if not self.seen or self.seen[-1] != hole:
            self.seen.append(hole)


def _entries(seen: list[int | None]) -> dict[int, int]:
    """How many times a pin entered each hole (a change of the captured hole to it)."""
    out: dict[int, int] = {}
    prev = None
    for h in seen:
        if h is not None and h != prev:
            out[h] = out.get(h, 0) + 1
        prev = h
    return out


def _cell_with(tmp_path: Path, fault: str) -> Path:
    text = (ROOT / "configs/cells/sim.yaml").read_text()
    assert "    faults: []" in text
    cell = tmp_path / "cell_fault.yaml"
    cell.write_text(text.replace("    faults: []", f"    faults: [{fault}]").replace(
        "connectors_dir: ../connectors", f"connectors_dir: {ROOT / 'configs/connectors'}"))
    return cell


def _stop_and_resume(tmp_path: Path, how: str) -> tuple[dict[str, Any], dict[str, Any], list[int | None], Path]:
    out = tmp_path / "run"
    seen: list[int | None] = []
    extra: list[Any] = []
    kw: dict[str, Any] = {}
    cell = None
    if how == "time":
        kw["max_time"] = STOP_S
    elif how == "sigterm":
        def term(runner: Any) -> None:
            if abs(runner.clock.now() - STOP_S) < 0.0005:
                os.kill(os.getpid(), signal.SIGTERM)
        extra.append(term)
    else:  # a fingertip gauge goes silent mid-insertion: the device-health guard stops all motion
        cell = _cell_with(tmp_path, "{kind: force_silent, start: 21.9, sensor: 2}")
    first = run_job(JOB, cell, 0, out, progress=False, ticklog=False, blackbox=False,
                    post_tick=[Entries(seen), *extra], **kw)
    second = run_job(JOB, None, 0, None, progress=False, ticklog=False, blackbox=False, resume=out,
                     post_tick=[Entries(seen)])
    return first, second, seen, out


@pytest.mark.slow
@pytest.mark.parametrize("how", ["time", "sigterm", "fault"])
def test_a_wire_stopped_mid_insertion_is_recorded_and_its_hole_entered_once(tmp_path, how):
    first, second, seen, out = _stop_and_resume(tmp_path, how)
    # the stopped wire: recorded stopped, by what, with its pin partly in hole 12
    w = next(w for w in first["wires"] if w["hole"] == 12)
    assert w["outcome"] == "stopped" and w["entered_hole"] == 12, w  # before: "skipped", entered_hole null
    says = {"time": "time limit", "sigterm": "SIGTERM", "fault": "force2 stale"}[how]
    assert says in w["reason"] and "its insertion had begun" in w["reason"], w
    assert "mm into hole 12 (simulator truth)" in w["reason"], w
    # the resume: hole 12's pin pushed home, never withdrawn and re-entered (before: hole 12 entered twice,
    # the production pin put back as the LED pin, and 3/3 reported)
    counts = _entries(seen)
    assert counts.get(12) == 1 and all(n == 1 for n in counts.values()), (counts, seen)
    w2 = next(w for w in second["wires"] if w["hole"] == 12)
    assert w2["outcome"] == "inserted", w2
    with sqlite3.connect(out / DB_NAME) as c:
        resumed = [json.loads(t) for (t,) in c.execute("SELECT truth FROM wires WHERE hole=12 AND inserted=1")]
    assert [r.get("resumed") for r in resumed] == ["pushed home at the resume"], resumed
    if how != "fault":  # the fault comes back at 21.9 s of the resumed run's clock (the cell's own fault list)
        assert second["summary"]["inserted"] == 3, second["summary"]
    holes = [p.get("hole") for p in json.loads(sqlite3.connect(out / DB_NAME).execute(
        "SELECT state FROM world ORDER BY id DESC LIMIT 1").fetchone()[0])["pins"]]
    assert len(holes) == len(set(holes)), holes


@pytest.mark.slow
def test_a_sigterm_while_the_resume_pushes_a_pin_home_stops_it_with_the_records_written(tmp_path, monkeypatch):
    from pinsert.app import resume

    out = tmp_path / "run"
    seen: list[int | None] = []
    run_job(JOB, None, 0, out, progress=False, ticklog=False, blackbox=False, max_time=STOP_S,
            post_tick=[Entries(seen)])
    real = resume.push_home

    def push_under_fire(cell: Any, hole: int, **kw: Any) -> float:  # SIGTERM 0.3 s into the push
        t0, fired = cell.clock.now(), []

        def fire(t: float) -> None:
            if not fired and t > t0 + 0.3:
                fired.append(t)
                os.kill(os.getpid(), signal.SIGTERM)

        cell.clock.on_advance(fire)
        return real(cell, hole, **kw)

    monkeypatch.setattr(resume, "push_home", push_under_fire)
    stopped = run_job(JOB, None, 0, None, progress=False, ticklog=False, blackbox=False, resume=out,
                      post_tick=[Entries(seen)])
    s = stopped["summary"]  # before: Terminated went up out of run_job, no results, the robot left going down
    assert s["outcome"] == "FAILURE" and s["reason"].startswith("interrupted by SIGTERM during the resume's check"), s
    assert json.loads((out / "results.json").read_text())["summary"]["reason"] == s["reason"]
    monkeypatch.undo()
    done = run_job(JOB, None, 0, None, progress=False, ticklog=False, blackbox=False, resume=out,
                   post_tick=[Entries(seen)])
    assert done["summary"]["inserted"] == 3, done["wires"]
    counts = _entries(seen)
    assert all(n == 1 for n in counts.values()) and set(counts) == {12, 1, 9}, (counts, seen)
