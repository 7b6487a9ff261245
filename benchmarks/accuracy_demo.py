"""Accuracy of the demo job over many seeds (issue 5's acceptance figures).

    python -m benchmarks.accuracy_demo [--seeds 20] [--job configs/jobs/demo.yaml] [--workers 2] [--json]

Runs the job once per seed on the default simulated cell and prints: wires inserted, the
lateral error at insertion from ground truth (p50, p95, max), the largest true force, the
cycle time per pin (cell seconds) and the wall time per job.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.app.jobs import run_job

ROOT = Path(__file__).resolve().parent.parent


def _one(args: tuple[str, int, str]) -> dict[str, Any]:
    job, seed, out = args
    logging.disable(logging.WARNING)
    r = run_job(job, None, seed, Path(out) / f"seed{seed}", progress=False, ticklog=False)
    return r


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--job", default=str(ROOT / "configs/jobs/demo.yaml"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(a.workers) as ex:
        runs = list(ex.map(_one, [(a.job, s, tmp) for s in range(a.first, a.first + a.seeds)]))
    wires = [w for r in runs for w in r["wires"]]
    inserted = [w for w in wires if w["inserted"]]
    errs = np.array([w["lateral_error_mm"] for w in inserted if w["lateral_error_mm"] is not None])
    out = {
        "job": Path(a.job).name,
        "seeds": a.seeds,
        "wires": len(wires),
        "inserted": len(inserted),
        "lateral_error_mm": {
            "p50": float(np.percentile(errs, 50)) if errs.size else None,
            "p95": float(np.percentile(errs, 95)) if errs.size else None,
            "max": float(errs.max()) if errs.size else None,
        },
        "true_peak_force_n_max": max(r["summary"].get("true_peak_force_n", 0.0) for r in runs),
        "cycle_time_s_p50": float(np.median([w["cycle_time_s"] for w in inserted])) if inserted else None,
        "wall_time_per_job_s_p50": float(np.median([r["summary"]["wall_time_s"] for r in runs])),
        "failures": [(r["seed"], w["hole"], w["reason"]) for r in runs for w in r["wires"] if not w["inserted"]],
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        le = out["lateral_error_mm"]
        print(f"{out['job']}: {out['inserted']}/{out['wires']} wires inserted over {a.seeds} seeds")
        if errs.size:
            print(f"lateral error at insertion: p50 {le['p50']:.3f} mm, p95 {le['p95']:.3f} mm, max {le['max']:.3f} mm")
        print(f"largest true force: {out['true_peak_force_n_max']:.2f} N (limit 10 N)")
        if inserted:
            print(f"cycle time per pin: p50 {out['cycle_time_s_p50']:.2f} s of cell time; "
                  f"wall time per job: p50 {out['wall_time_per_job_s_p50']:.1f} s")
        for f in out["failures"]:
            print("failed:", *f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
