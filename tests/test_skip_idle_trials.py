"""Skipping idle ticks gives the same trials: every wire's record, tick for tick (issue 16).

The same trials run twice in this process, ticking the tree every period and with
``skip_idle``; their CSV rows and their ``results.json`` (every wire's record, the events,
the summary) must be equal but for wall times. The trials include a bent pin (a fault
injected by a post-tick handler), a failed insertion, and faults of the simulated cell at
the worst moment for a skipped wait: an axis that stalls while a station move waits for it,
and a gauge that goes silent while the robot travels.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import py_trees
import pytest

from pinsert.app.jobs import run_job
from pinsert.app.trials.trial import prepare_trial
from pinsert.app.trials.variations import VARIATIONS, make_specs, trial_post_tick

pytestmark = pytest.mark.slow


def _without_wall_times(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_wall_times(v) for k, v in value.items() if "wall" not in k}
    if isinstance(value, list):
        return [_without_wall_times(v) for v in value]
    return value


def _run_both(tmp_path: Path, index: int, faults: list[dict[str, Any]] | None = None) -> tuple[Any, Any]:
    out = []
    for skip in (False, True):
        shutil.rmtree(tmp_path / "trial", ignore_errors=True)  # the same folder: results name their files
        spec = make_specs(index + 1, 2026, tuple(VARIATIONS), tmp_path / "trial", only=[index], keep="none")[0]
        job_file, sim = prepare_trial(spec)
        if faults is not None:
            sim = {**sim, "faults": faults}
        py_trees.blackboard.Blackboard.clear()
        res = run_job(job_file, spec.cell, spec.seed, job_file.parent, progress=False, overrides={"sim": sim},
                      ticklog=False, post_tick=trial_post_tick(spec), skip_idle=skip)
        out.append(_without_wall_times(json.loads(json.dumps(res))))
    return out[0], out[1]


@pytest.mark.parametrize("index", [0, 5])
def test_a_trial_gives_the_same_records_with_and_without_skipped_ticks(tmp_path: Path, index: int) -> None:
    plain, skipping = _run_both(tmp_path, index)
    assert plain["wires"] and skipping == plain


@pytest.mark.parametrize("faults", [
    [{"kind": "axis_stall", "axis": "robot.x", "start": 1.7}],
    [{"kind": "force_silent", "sensor": 2, "start": 2.3}],
])
def test_a_fault_during_a_skipped_wait_is_met_at_the_same_tick(tmp_path: Path, faults: list[dict[str, Any]]) -> None:
    plain, skipping = _run_both(tmp_path, 1, faults)
    assert plain["summary"]["outcome"] != "inserted"
    assert skipping == plain
