"""``pinsert show --follow`` of a run that is killed (kill -9): it ends with the summary, it does not wait for ever."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "trees" / "demo.yaml"


def test_follow_ends_with_a_summary_when_the_run_is_killed(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "run", str(DEMO), "--no-cell",
                            "--set", "cycles=100000000", "--out", str(out), "-q"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    log = out / "ticks.jsonl"
    try:
        deadline = time.monotonic() + 120
        while not (log.is_file() and log.stat().st_size > 0):
            assert time.monotonic() < deadline, "the run wrote no tick log"
            assert run.poll() is None, "the run ended before it could be killed"
            time.sleep(0.1)
        follower = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "show", str(log), "--follow"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO, text=True)
        time.sleep(1.0)
    finally:
        run.kill()  # kill -9: no end record is written
        run.wait()
    shown, err = follower.communicate(timeout=180)
    assert follower.returncode == 0, err
    assert "has ended without writing its end record: killed or crashed" in shown
    assert "outcome:" in shown  # and the summary of what it wrote follows
    assert "Traceback" not in err


def test_give_up_is_a_finite_number_of_seconds(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "pinsert.app.cli", "show", str(tmp_path / "x.jsonl"), "--follow",
                           "--give-up", "nan"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 2 and "a finite number of seconds > 0, got 'nan'" in proc.stderr
