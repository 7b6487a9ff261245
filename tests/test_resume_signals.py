"""Issue 12: stop signals after the first are noted, not fatal, until ``results.json`` is written."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = textwrap.dedent("""
    import os, signal, sys
    from pinsert.app import jobs, runstore

    real_write = runstore.write_json_atomically

    def write_under_fire(path, value):  # a signal at the worst moment: while the results are written
        if path.name == "results.json":
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGHUP)
        real_write(path, value)

    runstore.write_json_atomically = write_under_fire

    def term_at(runner):  # the first SIGTERM in the middle of the first wire, a second one 20 ms later
        if runner.ticks in (14000, 14020):
            os.kill(os.getpid(), signal.SIGTERM)

    r = jobs.run_job("configs/jobs/demo.yaml", out_dir=sys.argv[1], progress=False, ticklog=False, blackbox=False,
                     post_tick=[term_at])
    print("REASON", r["summary"]["reason"])
""")


def test_repeated_stop_signals_do_not_lose_the_results(tmp_path):
    # before: a signal after the run's stop, while results.json was written, met the default handler:
    # exit 143 and no results.json
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "REASON interrupted by SIGTERM" in proc.stdout, proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["summary"]["reason"] == "interrupted by SIGTERM"
    assert "noted, not raised" in proc.stderr  # the later signals were seen and said so
