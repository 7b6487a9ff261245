"""``pinsert trials``: Monte Carlo robustness trials on the simulated cell (:mod:`pinsert.app.trials`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from pinsert.app.commands.base import EXIT_FAILED, EXIT_OK, Command, UsageError, err, fresh_dir


def _parse_only(text: str | None) -> list[int] | None:
    if text is None:
        return None
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            out.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
        except ValueError:
            raise UsageError(f"--only takes trial indices like 137 or 3,5,10-12, got '{text}'") from None
    return out


def _f(v: Any, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def _print_report(report: dict[str, Any], seed: int, out: Path) -> None:
    lat, cyc = report["lateral_error_mm"], report["cycle_time_s"]
    lo, hi = report["ci95"]
    print(f"{report['n']} trials (seed {seed}, varying {', '.join(report['vary']) or 'nothing'}): "
          f"success {100 * report['success_rate']:.2f} % (95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)")
    print(f"lateral error mm: p50 {_f(lat['p50'])}  p95 {_f(lat['p95'])}  p99 {_f(lat['p99'])}  max {_f(lat['max'])}")
    print(f"cycle time s: p50 {_f(cyc['p50'], '.2f')}  p95 {_f(cyc['p95'], '.2f')};  "
          f"peak force max {_f(report['peak_force_n']['max'], '.2f')} N;  wall {report['wall_time_s']:.0f} s")
    print(f"wrong hole: {report.get('wrong_hole', 0)};  true peak over the limit: "
          f"{report.get('force_over_limit', 0)} trials")
    for cause, count in report["failures"].items():
        print(f"  failed {count}x: {cause}")
    if report.get("by_variation"):
        from pinsert.app.trials.stats import split_table

        print(split_table(report))
    for t in report["failed_trials"][:20]:
        print(f"  trial {t['index']}: {t['cause']}  (rerun: {t['rerun']})")
    if len(report["failed_trials"]) > 20:
        print(f"  ... and {len(report['failed_trials']) - 20} more (see trials.csv)")
    print(f"results: {out / 'trials.csv'}, {out / 'summary.json'}")


def run(args: argparse.Namespace) -> int:
    """Run the trials (or summarise a CSV again); print the summary and where it was written."""
    from pinsert.app import trials
    from pinsert.base import resources

    if args.from_csv:
        src = Path(args.from_csv)
        dest = Path(args.out) if args.out else src.parent
        summary = trials.summarise_csv(src, dest, plots=not args.no_plots)
        print(json.dumps(summary, indent=2))
        err(f"results: {dest / 'summary.json'}")
        return EXIT_OK
    only = _parse_only(args.only)
    trials.trial_indices(args.n, only, args.keep)  # bad arguments: refused before a directory is made
    trials.parse_vary(args.vary)
    default = Path("runs") / (f"trials-seed{args.seed}" + (f"-only{args.only}" if only is not None else ""))
    out = fresh_dir(Path(args.out) if args.out else None, default)
    report = trials.run_trials(
        args.n, args.seed, vary=args.vary, workers=args.workers, out_dir=out, scheduler=args.scheduler,
        only=only, progress=not args.quiet and not args.json, plots=not args.no_plots, keep=args.keep,
        cell=resources.find("cell", args.cell) if args.cell else None, wall_limit_s=args.trial_wall_limit,
    )
    if args.json:
        print(json.dumps({k: report[k] for k in trials.SUMMARY_KEYS}, indent=2))
        err(f"results: {out / 'trials.csv'}, {out / 'summary.json'}")
        return EXIT_OK if not report["failed_trials"] else EXIT_FAILED
    _print_report(report, args.seed, out)
    if report.get("interrupted"):
        print(f"interrupted: these are the {report['n']} trials that ended")
        return EXIT_FAILED
    return EXIT_OK if not report["failed_trials"] else EXIT_FAILED


def _arguments(t: argparse.ArgumentParser) -> None:
    t.add_argument("--n", type=int, default=100, metavar="N", help="number of trials (default 100)")
    t.add_argument("--seed", type=int, default=0, metavar="S", help="the run's seed (default 0)")
    t.add_argument("--vary", metavar="NAMES",
                   help="comma-separated: light_level, light_direction, finish, pin_length, frame_rate, noise, "
                   "defocus, light_ratio, panel, opening_depth, chamfer, bent_pin, or all (default), none")
    t.add_argument("--workers", type=int, default=1, metavar="K", help="worker processes (default 1)")
    t.add_argument("--out", metavar="DIR",
                   help="output directory, new or empty (default runs/trials-seedS, or a fresh name beside it)")
    t.add_argument("--json", action="store_true", help="print the JSON summary only")
    t.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (tcp://host:port)")
    t.add_argument("--only", metavar="INDICES", help="run only these trials (e.g. 137 or 3,5,10-12)")
    t.add_argument("--cell", metavar="CELL", help="simulated cell config: a file or a name (default sim)")
    t.add_argument("--keep", choices=["failures", "all", "none"], default="failures",
                   help="which trials keep their tick log and frames (default failures)")
    t.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    t.add_argument("--trial-wall-limit", type=float, default=600.0, metavar="S",
                   help="a trial with no result after S s of wall time (a stopped or hung worker) is killed and "
                   "recorded timed_out (default 600)")
    t.add_argument("--from-csv", metavar="CSV",
                   help="run nothing: summarise and plot the trials of CSV again (e.g. a stopped run's "
                   "trials.partial.csv) into --out (default: beside the CSV)")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress display")


COMMAND = Command(
    name="trials",
    help="Monte Carlo robustness trials on the simulated cell",
    description="Run N randomised insertions (one wire each, a random hole) on the simulated cell, "
    "varying the brief's uncertainties plus lighting, pin finish, pin length, frame rate, camera noise, "
    "defocus, light ratio, back panel, hole opening depth and chamfer, and bent pins; write "
    "trials.csv, summary.json (with the figures split by each variation) and plots. Each trial has its own "
    "seed: rerun one with --only INDEX.",
    arguments=_arguments,
    run=run,
)
