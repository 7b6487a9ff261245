"""Issue 12, resume: ``pinsert run JOB --resume RUN_DIR`` after ``kill -9`` (whole jobs: slow)."""

from __future__ import annotations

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
        checks = [json.loads(d) for (d,) in c.execute("SELECT detail FROM events WHERE kind='phase'")
                  if "open" in json.loads(d)]
    first_done = results["wires"][0]["hole"]
    assert first_done not in checks[-1]["open"]  # the resumed run saw the pin it left: the hole is hidden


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
    assert reason.startswith("resume refused: the records say holes [9] hold a wire, but the back-lit image "
                             "shows them open"), reason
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
