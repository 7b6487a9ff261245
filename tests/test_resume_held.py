"""Issue 12, review: what the fingers hold and which wire is in question at a resume come from the records.

Records written by hand (:class:`pinsert.app.runstore.RunStore`), read by :func:`pinsert.app.resume.plan`;
no cell runs here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from pinsert.app.carry import ResumeRefused
from pinsert.app.jobs import load_job
from pinsert.app.journal import WireEntry
from pinsert.app.resume import held_pin, over_its_hole, plan
from pinsert.app.runstore import RunStore

ROOT = Path(__file__).resolve().parent.parent
JOB = load_job(ROOT / "configs/jobs/demo.yaml")  # holes 12, 1, 9 in that order


def _records(tmp_path: Path, wires: list[tuple[int, bool | None]], fingers: list[dict[str, Any]],
             aligned_at: list[float] | None = None) -> Path:
    """A run's records: each wire (hole, inserted; None: left in progress), then the fingers' events."""
    store = RunStore(tmp_path, cell_state=lambda: {"gripper": "closed", "robot": aligned_at or [0.0, 50.0, 10.0]})
    store.set_meta(job="demo", seed=0, cell="sim.yaml")
    for i, (hole, inserted) in enumerate(wires):
        entry = WireEntry(hole=hole, started_at=10.0 * i, start_tick=10000 * i)
        store.wire_begin(entry, entry.start_tick)
        store.event("phase", 10.0 * i + 5, 10000 * i + 5000, {"phase": "aligned"})
        if inserted is not None:
            entry.inserted, entry.finished_at, entry.end_tick = inserted, 10.0 * i + 9, 10000 * i + 9000
            entry.reason = None if inserted else "run ended: time limit"
            store.wire_end(entry, entry.end_tick)
    for f in fingers:
        store.event("fingers", 99.0, 99000, f)
    store.close()
    return tmp_path


PROD = {"state": "closed", "closed": True, "pin": "production"}
LED = {"state": "closed", "closed": True, "pin": "led"}
OPEN = {"state": "open", "closed": False, "pin": None}


def test_a_wire_the_stop_closed_is_the_wire_in_question(tmp_path):
    # before: only a row left 'in_progress' (kill -9) was; a wire closed by --time, SIGTERM or a trip was taken
    # for done and its pin for the LED pin
    p = plan(JOB, _records(tmp_path, [(12, False)], [PROD], aligned_at=[0.0, 49.1, 10.1]))
    assert p.in_progress == 12 and p.todo == (12, 1, 9) and p.skipped
    assert p.aligned and p.aligned_robot == (0.0, 49.1, 10.1)
    assert held_pin(p, closed=True) == "production"


def test_an_inserted_last_wire_leaves_no_wire_in_question(tmp_path):
    p = plan(JOB, _records(tmp_path, [(12, True)], [PROD, OPEN, LED]))  # then a re-teach: the LED pin held
    assert p.in_progress is None and p.done == (12,)
    assert held_pin(p, closed=True) == "led"


def test_the_led_pin_of_a_reteach_after_a_skipped_wire_is_the_led_pin(tmp_path):
    # the old rule ("production" whenever a wire is in question) took it for a production pin
    p = plan(JOB, _records(tmp_path, [(12, False)], [PROD, OPEN, LED]))
    assert p.in_progress == 12 and held_pin(p, closed=True) == "led"


def test_closed_fingers_the_records_saw_open_stop_the_resume(tmp_path):
    p = plan(JOB, _records(tmp_path, [(12, False)], [PROD, OPEN]))
    assert held_pin(p, closed=False) == ""
    with pytest.raises(ResumeRefused, match="the records last saw them open"):
        held_pin(p, closed=True)


def test_records_without_fingers_events_keep_the_old_rule(tmp_path):
    p = plan(JOB, _records(tmp_path, [(12, None)], []))
    assert p.in_progress == 12 and not p.skipped and held_pin(p, closed=True) == "production"


def test_the_pin_is_over_its_hole_only_where_it_was_aligned_or_below(tmp_path):
    p = plan(JOB, _records(tmp_path, [(12, False)], [PROD], aligned_at=[0.0, 49.1, 10.1]))

    def cell_at(x: float, y: float, z: float) -> Any:
        return SimpleNamespace(robot=SimpleNamespace(position=lambda: SimpleNamespace(x=x, y=y, z=z)))

    assert over_its_hole(p, cell_at(0.0, 43.5, 10.1))  # 5.6 mm down since it was aligned: entering its hole
    assert not over_its_hole(p, cell_at(0.0, 60.0, 10.1))  # lifted out since (the skip's retract)
    assert not over_its_hole(p, cell_at(60.0, 40.0, -30.0))  # at the feeder
    assert not over_its_hole(dataclasses.replace(p, aligned_robot=None, aligned=False), cell_at(0.0, 43.5, 10.1))
