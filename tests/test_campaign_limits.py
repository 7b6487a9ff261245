"""Issue 12, campaigns that cannot hang: a stopped worker times out, a killed one is lost, the campaign ends."""

from __future__ import annotations

import csv
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from pinsert.app import trials
from pinsert.app.trials.supervise import CELL_LIMIT_S, classify
from pinsert.base.errors import ConfigError


def test_a_trial_stopped_by_its_cell_time_limit_is_timed_out() -> None:
    row = classify({"outcome": "failed", "cause": "run ended: time limit"})
    assert row == {"outcome": "timed_out", "cause": f"timed out: {CELL_LIMIT_S:g} s of cell time"}
    assert classify({"outcome": "failed", "cause": "servo: lost the tip"})["outcome"] == "failed"


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_wall_limit_that_cannot_end_a_trial_is_refused(tmp_path: Path, bad: float) -> None:
    with pytest.raises(ConfigError, match="wall-time limit"):
        trials.run_trials(1, 0, vary="none", out_dir=tmp_path / "t", progress=False, plots=False, wall_limit_s=bad)


def _saboteur(done: dict[str, int], t_end: float) -> None:
    """SIGSTOP the worker of trial 0, SIGKILL that of trial 1 a second after it starts."""
    seen: dict[str, float] = {}
    while len(done) < 2 and time.monotonic() < t_end:
        for p in multiprocessing.active_children():
            seen.setdefault(p.name, time.monotonic())
            if p.name == "trial-0" and "stopped" not in done:
                os.kill(p.pid, signal.SIGSTOP)
                done["stopped"] = p.pid
            if p.name == "trial-1" and "killed" not in done and time.monotonic() - seen[p.name] > 1.0:
                os.kill(p.pid, signal.SIGKILL)
                done["killed"] = p.pid
        time.sleep(0.05)


@pytest.mark.slow
def test_a_stopped_and_a_killed_worker_do_not_hang_the_campaign(tmp_path: Path) -> None:
    done: dict[str, int] = {}
    thread = threading.Thread(target=_saboteur, args=(done, time.monotonic() + 120.0))
    thread.start()
    t0 = time.monotonic()
    try:
        report = trials.run_trials(3, 11, vary="none", workers=2, out_dir=tmp_path / "t", progress=False,
                                   plots=False, keep="none", wall_limit_s=30.0)
    finally:
        thread.join()
    assert set(done) == {"stopped", "killed"}, done
    assert time.monotonic() - t0 < 200.0
    assert report["n"] == 3 and report["interrupted"] is False
    failed = {t["index"]: t for t in report["failed_trials"]}
    assert failed[0]["cause"].startswith("timed out: no result after 30 s of wall time"), failed
    assert f"pid {done['stopped']}" in failed[0]["cause"]
    assert failed[1]["cause"] == f"lost: worker pid {done['killed']} ended by SIGKILL before the trial ended"
    assert failed[0]["rerun"] == "pinsert trials --seed 11 --only 0 --vary none"
    assert failed[1]["rerun"] == "pinsert trials --seed 11 --only 1 --vary none"
    with (tmp_path / "t" / "trials.csv").open() as f:
        rows = {int(r["index"]): r for r in csv.DictReader(f)}
    assert sorted(rows) == [0, 1, 2]
    assert (rows[0]["outcome"], rows[1]["outcome"]) == ("timed_out", "lost")
    assert rows[2]["outcome"] not in ("timed_out", "lost")
    assert not multiprocessing.active_children()
