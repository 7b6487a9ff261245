"""One trial: a one-wire job written into the trial's folder, run, and turned into a CSV row."""

from __future__ import annotations

import json
import logging
import shutil
import threading
import time
from pathlib import Path
from typing import Any

from pinsert.app.trials.variations import CSV_COLUMNS, TrialSpec, trial_connector, trial_overrides, trial_post_tick
from pinsert.base.errors import ConfigError, PinsertError

log = logging.getLogger(__name__)

FORCE_LIMIT_N = 10.0
"""The force the cell must never exceed (BRIEF), N; a trial above it is a failure."""


def _job_text(spec: TrialSpec, pin_type: str) -> str:
    return (
        "pinsert_job: 1\n"
        f"job: trial{spec.index}\n"
        f"connector: {trial_connector(spec)}\n"
        f"tree: {json.dumps(spec.tree)}\n"
        "order: as_given\n"
        f"pin: {{type: {pin_type}, protrusion_mm: [10, 40]}}\n"
        "wires:\n"
        f"  - {{wire: W1, hole: {spec.hole}}}\n"
    )


_ONE_AT_A_TIME = threading.Lock()
"""py_trees' blackboard is process-global: trials in threads of one process (a Dask worker
with several threads) take turns."""


def prepare_trial(spec: TrialSpec) -> tuple[Path, dict[str, Any]]:
    """Write a trial's job file into its directory; the file and the simulator overrides to run it with."""
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim, pin_type = trial_overrides(spec)
    job_file = out / "job.yaml"
    job_file.write_text(_job_text(spec, pin_type))
    return job_file, sim


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """Run one trial; return its CSV row (a dict of :data:`CSV_COLUMNS`).

    Never raises for a failed insertion: a failure is an outcome with a cause. A
    configuration or HAL error (a :class:`PinsertError`) is recorded as outcome ``error``.
    Trials in threads of one process run one at a time (the blackboard is process-global).
    """
    with _ONE_AT_A_TIME:
        return _run_trial(spec)


def _run_trial(spec: TrialSpec) -> dict[str, Any]:
    """One trial; with ``keep="failures"`` it runs without a tick log, and a failure runs again with one.

    The rerun is the same trial (same seed, same values): its tick log and frames show how it
    failed. A rerun that ends differently is reported (``rerun_differs``): pinsert is meant
    to be deterministic for a seed.
    """
    job_file, sim = prepare_trial(spec)
    out = job_file.parent
    row = _run_once(spec, job_file, sim, ticklog=spec.keep == "all")
    if spec.keep == "failures" and row["outcome"] != "inserted":
        again = _run_once(spec, job_file, sim, ticklog=True)
        if (again["outcome"], again["cause"]) != (row["outcome"], row["cause"]):
            log.warning("trial %d ended differently when rerun with a tick log: %s / %s", spec.index,
                        row["cause"], again["cause"] or again["outcome"])
            row["rerun_differs"] = again["cause"] or again["outcome"]
    elif spec.keep != "all":
        shutil.rmtree(out / "frames", ignore_errors=True)
    return row


def _run_once(spec: TrialSpec, job_file: Path, sim: dict[str, Any], *, ticklog: bool) -> dict[str, Any]:
    import py_trees

    from pinsert.app.jobs import run_job

    row: dict[str, Any] = {c: "" for c in CSV_COLUMNS}
    row.update(index=spec.index, seed=spec.seed, hole=spec.hole, **spec.values)
    wall0 = time.perf_counter()
    py_trees.blackboard.Blackboard.clear()
    try:
        res = run_job(job_file, spec.cell, spec.seed, job_file.parent, progress=False, overrides={"sim": sim},
                      ticklog=ticklog, post_tick=trial_post_tick(spec),
                      blackbox=None if ticklog else False,  # a kept run keeps its black box (as the cell says)
                      skip_idle=True)  # the same outcome tick for tick: tests/test_skip_idle_trials.py
    except ConfigError:
        raise  # a broken tree or cell is not an outcome of the trial: the run stops
    except PinsertError as exc:
        row.update(outcome="error", cause=f"error: {exc}", wall_time_s=time.perf_counter() - wall0)
        return row
    wall = time.perf_counter() - wall0
    wire = res["wires"][0]
    summ = res["summary"]
    if summ.get("reason") == "interrupted":
        raise KeyboardInterrupt
    if "true_peak_force_n" not in summ:
        raise ConfigError(f"trials need a simulated cell (no ground truth from {spec.cell})")
    peak = float(summ.get("true_peak_force_n", wire["peak_force_n"]))
    lat = wire["lateral_error_mm"]
    if wire.get("outcome") == "wrong_hole":
        outcome, cause = "wrong_hole", str(wire["reason"])
    elif not wire["inserted"]:
        outcome, cause = "failed", str(wire["reason"] or summ.get("reason") or "unknown")
    elif lat is None:
        outcome, cause = "failed", "reported inserted, but no pin went in (truth)"
    elif peak > FORCE_LIMIT_N:
        outcome, cause = "failed", f"force limit exceeded ({peak:.2f} N > {FORCE_LIMIT_N:g} N)"
    else:
        outcome, cause = "inserted", ""
    row.update(outcome=outcome, cause=cause, entered_hole=wire.get("entered_hole"), lateral_error_mm=lat,
               peak_force_n=peak,
               cycle_time_s=wire["cycle_time_s"], cell_time_s=summ["cell_time_s"], wall_time_s=wall,
               rejected_pins=summ.get("rejected_pins", ""))
    return row
