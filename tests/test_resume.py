"""Issue 12, resume: ``pinsert run JOB --resume RUN_DIR`` after ``kill -9`` (whole jobs: slow)."""

from __future__ import annotations

import contextlib
import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from pinsert.app.cli import main
from pinsert.app.runstore import DB_NAME, RunStore

ROOT = Path(__file__).resolve().parent.parent


def _kill_after_first_wire(out: Path, extra_s: float = 3.0) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "run", "demo", "--out", str(out), "-q",
                             "--no-log"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 240.0:
            try:
                with sqlite3.connect(out / DB_NAME) as c:
                    if c.execute("SELECT count(*) FROM wires WHERE state='done'").fetchone()[0] >= 1:
                        break
            except sqlite3.Error:
                pass
            time.sleep(0.2)
        time.sleep(extra_s)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def _kill_when(out: Path, query: str, job: str = "demo") -> None:
    """Run ``job`` and SIGKILL it as soon as ``query`` on its run.db counts a row (polled every 5 ms)."""
    proc = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "run", job, "--out", str(out), "-q",
                             "--no-log"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 240.0:
            try:
                with contextlib.closing(sqlite3.connect(out / DB_NAME)) as c:
                    if c.execute(query).fetchone()[0] >= 1:
                        break
            except sqlite3.Error:
                pass
            time.sleep(0.005)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def _truth(out: Path) -> tuple[list[int], list[Any]]:
    store = RunStore(out)
    world = store.last_world()
    entered = [w["truth"].get("entered_hole") for w in store.wires()]
    store.close()
    assert world is not None
    return [p["hole"] for p in world["pins"]], [h for h in entered if h is not None]


@pytest.mark.slow
def test_a_job_killed_with_sigkill_resumes_to_every_wire_each_hole_entered_once(tmp_path, capsys):
    out = tmp_path / "run"
    _kill_after_first_wire(out, extra_s=0.0)
    assert main(["run", "demo", "--resume", str(out), "-q", "--no-log"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["summary"]["inserted"] == results["summary"]["total"] == 3, results["wires"]
    pins, entered = _truth(out)
    assert sorted(pins) == sorted(w["hole"] for w in results["wires"])  # the simulator's truth: one pin a hole
    assert len(entered) == len(set(entered)) == 3  # no hole entered by two wires
    with sqlite3.connect(out / DB_NAME) as c:
        assert c.execute("SELECT count(*) FROM wires WHERE state='in_progress'").fetchone()[0] == 0
        resume_at = c.execute("SELECT max(id) FROM events WHERE kind='resume'").fetchone()[0]
        (resumed,) = c.execute("SELECT detail FROM events WHERE id=?", (resume_at,)).fetchone()
        searched = c.execute("SELECT count(*) FROM events WHERE kind='phase' AND id > ? AND detail LIKE "
                             "'%locate_holes%'", (resume_at,)).fetchone()[0]
    # the stopped run's reference and holes were carried over (checked against the back-lit picture first,
    # where the pin it left hides its hole): no hole search, no LED touch again
    assert json.loads(resumed)["carried"] is True and searched == 0


@pytest.mark.slow
def test_records_that_disagree_with_the_cell_stop_the_job_before_a_pin_is_taken(tmp_path, capsys):
    out = tmp_path / "run"
    _kill_after_first_wire(out, extra_s=0.0)
    pins_before, _ = _truth(out)
    with sqlite3.connect(out / DB_NAME) as c:  # the records claim a wire the cell does not have
        c.execute("INSERT INTO wires(hole, state, inserted, started_at, start_tick) VALUES (9, 'done', 1, 0, 0)")
    assert main(["run", "demo", "--resume", str(out), "-q", "--no-log"]) == 1
    results = json.loads((out / "results.json").read_text())
    reason = results["summary"]["reason"]
    # checked against the carried-over hole analysis before anything moved
    assert reason == ("resume refused: the connector is not as the records have it: hole 9 is recorded holding a "
                      "wire but is seen open (nothing moved)"), reason
    pins_after, _ = _truth(out)
    assert pins_after == pins_before  # nothing was inserted


def test_resume_refuses_a_directory_without_records_or_of_another_job(tmp_path, capsys):
    assert main(["run", "demo", "--resume", str(tmp_path)]) == 2
    assert "no run records there" in capsys.readouterr().err
    store = RunStore(tmp_path)
    store.set_meta(job="full13", seed=0)
    store.close()
    assert main(["run", "demo", "--resume", str(tmp_path)]) == 2
    assert "its records are of job 'full13', not 'demo'" in capsys.readouterr().err
    assert main(["run", "demo", "--resume", str(tmp_path), "--out", str(tmp_path / "x")]) == 2


@pytest.mark.slow
def test_kill_9_with_the_pin_entering_its_hole_resumes_pushing_it_home_never_entering_a_hole_twice(tmp_path, capsys):
    # the worst moment for the records: the wire is recorded in progress, its pin has entered the hole
    # (the world's record of it is on disk) but no detent, no release, no wire end is
    out = tmp_path / "run"
    _kill_when(out, "SELECT count(*) FROM events WHERE kind='world' AND detail LIKE '%in_hole%'")
    with sqlite3.connect(out / DB_NAME) as c:
        (hole,) = c.execute("SELECT hole FROM wires WHERE state='in_progress'").fetchone()
        assert c.execute("SELECT count(*) FROM events WHERE kind='peak'").fetchone()[0] == 0
        assert {k for (k,) in c.execute("SELECT kind FROM taught")} == {"reference", "holes"}
    assert main(["run", "demo", "--resume", str(out), "-q", "--no-log"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["summary"]["inserted"] == results["summary"]["total"] == 3, results["wires"]
    pins, entered = _truth(out)
    assert sorted(pins) == sorted(w["hole"] for w in results["wires"])  # the simulator's truth: one pin a hole
    assert len(entered) == len(set(entered)) == 3
    with sqlite3.connect(out / DB_NAME) as c:
        kinds = [k for (k,) in c.execute("SELECT kind FROM events WHERE id > (SELECT max(id) FROM events "
                                         "WHERE kind='resume') - 1 AND kind='phase'")]
        truth = [json.loads(t) for (t,) in c.execute("SELECT truth FROM wires WHERE hole=? AND inserted", (hole,))]
    assert truth and truth[0]["resumed"] == "pushed home at the resume"  # not withdrawn and entered again
    assert "led_touch" not in kinds and "locate_holes" not in kinds  # carried over: no re-teach, no hole search


@pytest.mark.slow
def test_a_pin_held_at_the_kill_goes_to_the_reject_and_a_moved_connector_stops_the_resume(tmp_path, capsys):
    out = tmp_path / "run"
    _kill_when(out, "SELECT count(*) FROM events WHERE kind='world' AND wire IS NOT NULL "
                    "AND detail LIKE '%\"holding\": true}'")
    with sqlite3.connect(out / DB_NAME) as c:  # the connector moved 0.5 mm while the cell was down
        row_id, state = c.execute("SELECT id, state FROM world ORDER BY id DESC LIMIT 1").fetchone()
        moved = json.loads(state)
        assert moved["grasp"] is not None and moved["grasp"]["captured_hole"] is None  # a pin in the fingers
        moved["connector"]["centre"][0] += 0.5
        c.execute("UPDATE world SET state=? WHERE id=?", (json.dumps(moved), row_id))
    pins_before, _ = _truth(out)
    assert main(["run", "demo", "--resume", str(out), "-q", "--no-log"]) == 1
    reason = json.loads((out / "results.json").read_text())["summary"]["reason"]
    assert reason.startswith("resume refused: the connector is not as the records have it"), reason
    assert "px from where the saved analysis puts it" in reason or "not seen open" in reason, reason
    assert _truth(out)[0] == pins_before  # nothing moved, nothing inserted


@pytest.mark.slow
def test_the_same_records_resume_to_the_same_run(tmp_path, capsys):
    # the world's physical state and its random streams are saved with the run: same seed, same resumed run
    import shutil

    out = tmp_path / "a"
    _kill_when(out, "SELECT count(*) FROM wires WHERE state='done'")
    shutil.copytree(out, tmp_path / "b")
    runs = []
    for d in ("a", "b"):  # each in its own process, as a restarted cell's controller
        done = subprocess.run([sys.executable, "-m", "pinsert.app.cli", "run", "demo", "--resume", str(tmp_path / d),
                               "-q", "--no-log"], cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        res = json.loads((tmp_path / d / "results.json").read_text())
        runs.append([(w["hole"], w["inserted"], w["lateral_error_mm"], w["peak_force_n"], w["ticks"])
                     for w in res["wires"]] + [res["summary"]["cell_time_s"]])
    assert runs[0] == runs[1], runs
