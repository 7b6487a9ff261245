"""The ``pinsert`` command.

Exit status: 0 success, 1 the tree (or job) failed, 2 bad input (a wrong file, option or
device; the message says where), 3 pinsert itself failed (a bug: please report it). A user's
mistake never shows a Python traceback; set ``PINSERT_DEBUG=1`` to see one for a bug.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location, PinsertError
from pinsert.base.resources import SOURCE_ROOT

log = logging.getLogger(__name__)

ROOT = SOURCE_ROOT
"""The project's root in a checkout (trees/ and configs/ live there)."""

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_BUG = 0, 1, 2, 3


class UsageError(PinsertError):
    """The command line asks for something impossible."""


def _project_file(rel: str) -> Path | None:
    """``rel`` in the current directory, else in the project's checkout, else None."""
    for base in (Path.cwd(), ROOT):
        p = base / rel
        if p.exists():
            return p
    return None


def _err(text: str) -> None:
    print(text, file=sys.stderr)


# --------------------------------------------------------------------------------------------
# validate
# --------------------------------------------------------------------------------------------


def cmd_validate(args: argparse.Namespace) -> int:
    """Check tree files; print every problem; 2 if any."""
    from pinsert.bt.loader import validate

    bad = 0
    for f in args.files:
        errors = _validate_job(Path(f)) if Path(f).exists() and _is_job(Path(f)) else validate(f)
        if errors:
            bad += 1
            for e in errors:
                _err(str(e))
        else:
            print(f"{f}: ok")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def _validate_job(path: Path) -> list[ConfigError]:
    """A job file: the job itself, then its tree with the inputs the job gives it."""
    from pinsert.bt.loader import validate

    try:
        jobs = importlib.import_module("pinsert.app.jobs")
        job = jobs.load_job(path)
    except ConfigError as exc:
        return list(exc.errors)
    except ModuleNotFoundError as exc:
        if exc.name != "pinsert.app.jobs":
            raise
        return [ConfigError("this is a harness job, and this pinsert cannot read jobs yet", Location(str(path)))]
    return validate(job.tree, inputs=job.tree_inputs())


# --------------------------------------------------------------------------------------------
# skills
# --------------------------------------------------------------------------------------------


def _type_name(t: Any) -> str:
    from pinsert.bt.loader import type_name

    return type_name(t)


def describe_skill(name: str, cls: Any) -> dict[str, Any]:
    """What ``pinsert skills --json`` prints for one skill."""
    from pinsert.bt.skill import REQUIRED

    params = []
    for pname, p in getattr(cls, "PARAMETERS", {}).items():
        entry: dict[str, Any] = {"name": pname, "type": _type_name(p.type), "required": p.default is REQUIRED}
        entry["default"] = None if p.default is REQUIRED else p.default
        if p.doc:
            entry["doc"] = p.doc
        if p.choices is not None:
            entry["choices"] = list(p.choices)
        if p.min is not None:
            entry["min"] = p.min
        if p.max is not None:
            entry["max"] = p.max
        params.append(entry)

    def ports(table: dict[str, Any], direction: str) -> list[dict[str, Any]]:
        out = []
        for pname, info in table.items():
            e: dict[str, Any] = {"name": pname, "direction": direction, "type": _type_name(info.data_type)}
            e["required"] = bool(info.required) and not info.has_default
            if info.has_default:
                e["default"] = info.default_value
            if info.description:
                e["doc"] = info.description
            out.append(e)
        return out

    summary = cls.summary() if hasattr(cls, "summary") else ""
    return {
        "name": name,
        "summary": summary,
        "parameters": params,
        "inputs": ports(cls.input_ports(), "in"),
        "outputs": ports(cls.output_ports(), "out"),
    }


def cmd_skills(args: argparse.Namespace) -> int:
    """List every registered skill."""
    from pinsert.base.registry import RegistryError
    from pinsert.bt.registry import SKILLS

    described, failed = [], []
    for name in SKILLS.names():
        try:
            described.append(describe_skill(name, SKILLS.get(name)))
        except RegistryError as exc:
            failed.append(str(exc))
    if args.json:
        print(json.dumps(described, indent=2, default=str))
    else:
        for d in described:
            print(f"{d['name']} - {d['summary']}")
            for p in d["parameters"]:
                default = "required" if p["required"] else f"= {p['default']!r}"
                doc = f"  {p['doc']}" if p.get("doc") else ""
                print(f"    param {p['name']}: {p['type']} {default}{doc}")
            for p in d["inputs"] + d["outputs"]:
                req = "" if p["required"] or p["direction"] == "out" else " (optional)"
                doc = f"  {p['doc']}" if p.get("doc") else ""
                print(f"    {p['direction']:<3}   {p['name']}: {p['type']}{req}{doc}")
    for f in failed:
        _err(f"pinsert: {f}")
    return EXIT_BAD_INPUT if failed else EXIT_OK


# --------------------------------------------------------------------------------------------
# run
# --------------------------------------------------------------------------------------------


def _parse_set(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--set takes NAME=VALUE, got '{item}'")
        try:
            out[name.strip()] = yamlio.loads(text, f"--set {name}")
        except ConfigError as exc:
            raise UsageError(f"--set {name}: {exc.message}") from None
    return out


def _is_job(path: Path) -> bool:
    data = yamlio.load(path)
    return isinstance(data, dict) and "job" in data


def cmd_run(args: argparse.Namespace) -> int:
    """Run a tree on a cell, or a harness job."""
    target: Path
    explicit = args.target is not None
    if explicit:
        target = Path(args.target)
    else:
        found = _project_file("configs/jobs/demo.yaml") or _project_file("trees/demo.yaml")
        if found is None:
            raise UsageError("no TREE_OR_JOB given, and neither configs/jobs/demo.yaml nor trees/demo.yaml exists here")
        target = found
    if not target.exists():
        raise ConfigError(f"no such file: {target}")
    if _is_job(target):
        return _run_job(target, args)
    return _run_tree(target, args, default_cell=explicit)


def _run_job(target: Path, args: argparse.Namespace) -> int:
    try:
        jobs = importlib.import_module("pinsert.app.jobs")
    except ModuleNotFoundError as exc:
        if exc.name != "pinsert.app.jobs":
            raise
        _err(f"pinsert: {target} is a harness job, and this pinsert cannot run jobs yet (no pinsert.app.jobs)")
        return EXIT_BAD_INPUT
    if args.set:
        raise UsageError("--set gives tree inputs; a job supplies its tree's inputs itself")
    results = jobs.run_job(target, args.cell, args.seed, args.out, progress=not args.quiet)
    fmt = getattr(jobs, "format_table", None)
    if fmt is not None and isinstance(results, dict):
        from rich.console import Console

        Console().print(fmt(results))
    summary = results.get("summary", {}) if isinstance(results, dict) else {}
    if args.out or summary:
        out = Path(args.out) if args.out else None
        if out is not None:
            print(f"results: {out / 'results.json'}; tick log: {out / 'ticks.jsonl'}")
    inserted, total = summary.get("inserted"), summary.get("total")
    return EXIT_OK if inserted is not None and inserted == total else EXIT_FAILED


def _run_tree(target: Path, args: argparse.Namespace, *, default_cell: bool) -> int:
    from pinsert.base.clock import SimClock
    from pinsert.bt.loader import load_tree
    from pinsert.bt.runner import Runner
    from pinsert.bt.show import summary
    from pinsert.bt.ticklog import TickLog, read

    inputs = _parse_set(args.set)
    tree = load_tree(target, inputs=inputs)
    cell_path: Path | None = None
    if args.cell:
        cell_path = Path(args.cell)
    elif default_cell and not args.no_cell:
        cell_path = _project_file("configs/cells/sim.yaml")
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / (f"{target.stem}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    )
    cell: Any = None
    if cell_path is not None:
        from pinsert.hal.cellconfig import open_cell

        cell = open_cell(cell_path, seed=args.seed)
        clock = cell.clock
        tick_hz = float(cell.options.get("tick_hz", 1000.0))
    else:
        clock = SimClock()
        tick_hz = 1000.0
    if args.tick_hz:
        tick_hz = args.tick_hz
    meta = {
        "tree": str(target),
        "cell": str(cell_path) if cell_path else "",
        "seed": args.seed,
        "inputs": tree.inputs,
    }
    ticklog = None if args.no_log else TickLog(out / "ticks.jsonl", nodes=tree.nodes, meta=meta)
    try:
        runner = Runner(
            tree.root,
            clock,
            tick_hz,
            cell=cell,
            max_ticks=args.ticks,
            max_time=args.time,
            ticklog=ticklog,
        )
        result = runner.run()
    finally:
        if ticklog is not None:
            ticklog.close()
        if cell is not None:
            cell.close()
    where = f" on {cell_path}" if cell_path else " (no cell, simulated clock)"
    print(
        f"{target}{where}: {result.status.value} ({result.reason}) after {result.ticks} ticks, "
        f"{result.time:.3f} s of clock time"
    )
    if ticklog is not None:
        if not result.ok:
            print(summary(read(ticklog.path)))
        print(f"tick log: {ticklog.path} (pinsert show {ticklog.path} [--tick N])")
    return EXIT_OK if result.ok else EXIT_FAILED


# --------------------------------------------------------------------------------------------
# show, hal
# --------------------------------------------------------------------------------------------


def cmd_show(args: argparse.Namespace) -> int:
    """Summarise a tick log, or print the tree at one tick."""
    from pinsert.bt.show import render_tree, summary
    from pinsert.bt.ticklog import read

    data = read(args.log)
    if args.tick is None:
        print(summary(data))
        return EXIT_OK
    if not data.records:
        raise UsageError(f"{args.log} holds no ticks")
    first, last = data.records[0]["tick"], data.records[-1]["tick"]
    if not first <= args.tick <= last:
        raise UsageError(f"--tick {args.tick} is outside the log (ticks {first} to {last})")
    print(render_tree(data, args.tick))
    return EXIT_OK


def cmd_hal(args: argparse.Namespace) -> int:
    """``pinsert hal check CELL [--move]``: delegated to pinsert.app.halcheck."""
    try:
        halcheck = importlib.import_module("pinsert.app.halcheck")
    except ModuleNotFoundError as exc:
        if exc.name != "pinsert.app.halcheck":
            raise
        _err("pinsert: 'hal check' is not available in this pinsert yet (no pinsert.app.halcheck)")
        return EXIT_BAD_INPUT
    argv = [args.cell, "--seed", str(args.seed)] + (["--move"] if args.move else [])
    return int(halcheck.main(argv) or 0)


# --------------------------------------------------------------------------------------------
# trials
# --------------------------------------------------------------------------------------------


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


def cmd_trials(args: argparse.Namespace) -> int:
    """Monte Carlo robustness trials on the simulated cell (pinsert.app.trials)."""
    from pinsert.app import trials

    if args.from_csv:
        src = Path(args.from_csv)
        dest = Path(args.out) if args.out else src.parent
        summary = trials.summarise_csv(src, dest, plots=not args.no_plots)
        print(json.dumps(summary, indent=2))
        return EXIT_OK
    only = _parse_only(args.only)
    out = Path(args.out) if args.out else Path("runs") / (
        f"trials-seed{args.seed}" + (f"-only{args.only}" if only is not None else ""))
    report = trials.run_trials(
        args.n,
        args.seed,
        vary=args.vary,
        workers=args.workers,
        out_dir=out,
        scheduler=args.scheduler,
        only=only,
        progress=not args.quiet and not args.json,
        plots=not args.no_plots,
        keep=args.keep,
        cell=Path(args.cell) if args.cell else None,
    )
    if args.json:
        print(json.dumps({k: report[k] for k in trials.SUMMARY_KEYS}, indent=2))
        return EXIT_OK if not report["failed_trials"] else EXIT_FAILED
    lat, cyc = report["lateral_error_mm"], report["cycle_time_s"]

    def f(v: Any, spec: str = ".3f") -> str:
        return "-" if v is None else format(v, spec)

    lo, hi = report["ci95"]
    print(f"{report['n']} trials (seed {args.seed}, varying {', '.join(report['vary']) or 'nothing'}): "
          f"success {100 * report['success_rate']:.2f} % (95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)")
    print(f"lateral error mm: p50 {f(lat['p50'])}  p95 {f(lat['p95'])}  p99 {f(lat['p99'])}  max {f(lat['max'])}")
    print(f"cycle time s: p50 {f(cyc['p50'], '.2f')}  p95 {f(cyc['p95'], '.2f')};  "
          f"peak force max {f(report['peak_force_n']['max'], '.2f')} N;  wall {report['wall_time_s']:.0f} s")
    for cause, count in report["failures"].items():
        print(f"  failed {count}x: {cause}")
    for t in report["failed_trials"][:20]:
        print(f"  trial {t['index']}: {t['cause']}  (rerun: {t['rerun']})")
    if len(report["failed_trials"]) > 20:
        print(f"  ... and {len(report['failed_trials']) - 20} more (see trials.csv)")
    print(f"results: {out / 'trials.csv'}, {out / 'summary.json'}")
    if report.get("interrupted"):
        print(f"interrupted: these are the {report['n']} trials that ended")
        return EXIT_FAILED
    return EXIT_OK if not report["failed_trials"] else EXIT_FAILED


# --------------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    p = argparse.ArgumentParser(
        prog="pinsert",
        description="Run behaviour trees on an uncalibrated, vision- and force-guided pin-insertion cell.",
        epilog="exit status: 0 success, 1 the tree or job failed, 2 bad input, 3 a bug in pinsert",
    )
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    v = sub.add_parser(
        "validate", help="check tree or job files without running them", description="Check tree or job files."
    )
    v.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="tree files, or job files (their tree is checked with the job's inputs)",
    )
    v.set_defaults(func=cmd_validate)

    s = sub.add_parser("skills", help="list every skill", description="List every registered skill.")
    s.add_argument("--json", action="store_true", help="print a JSON list of objects")
    s.set_defaults(func=cmd_skills)

    r = sub.add_parser(
        "run",
        help="run a tree or a harness job",
        description="Run a tree on a cell (default configs/cells/sim.yaml), or a harness job. With no "
        "argument: configs/jobs/demo.yaml, else the demo tree trees/demo.yaml (no cell).",
    )
    r.add_argument("target", nargs="?", metavar="TREE_OR_JOB", help="a tree file or a job file")
    r.add_argument("--cell", metavar="CELL", help="cell config file (default configs/cells/sim.yaml if present)")
    r.add_argument("--no-cell", action="store_true", help="run the tree with no cell, on a simulated clock")
    r.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the simulated cell (default 0)")
    r.add_argument("--out", metavar="DIR", help="where the tick log and results go (default runs/NAME-TIME)")
    r.add_argument("--ticks", type=int, metavar="N", help="stop after N ticks")
    r.add_argument("--time", type=float, metavar="S", help="stop after S seconds of clock time")
    r.add_argument("--tick-hz", type=float, metavar="HZ", help="tick rate (default: the cell's, else 1000)")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="give a tree input")
    r.add_argument("--no-log", action="store_true", help="write no tick log")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    r.set_defaults(func=cmd_run)

    sh = sub.add_parser(
        "show",
        help="summarise a tick log, or show the tree at one tick",
        description="Summarise a tick log, or print the tree and blackboard at one tick.",
    )
    sh.add_argument("log", metavar="LOG", help="a tick log (ticks.jsonl)")
    sh.add_argument("--tick", type=int, metavar="N", help="print the tree as it stood after tick N")
    sh.set_defaults(func=cmd_show)

    h = sub.add_parser("hal", help="check a cell's devices", description="Hardware checks.")
    hsub = h.add_subparsers(dest="hal_command", metavar="ACTION")
    hsub.required = True
    hc = hsub.add_parser(
        "check",
        help="open every device of a cell and check it answers",
        description="Open every device of CELL and check it answers.",
    )
    hc.add_argument("cell", metavar="CELL", help="cell config file")
    hc.add_argument("--move", action="store_true", help="also make small, safe moves")
    hc.add_argument("--seed", type=int, default=0, metavar="N", help="seed of simulated devices (default 0)")
    hc.set_defaults(func=cmd_hal)

    t = sub.add_parser(
        "trials",
        help="Monte Carlo robustness trials on the simulated cell",
        description="Run N randomised insertions (one wire each, a random hole) on the simulated cell, "
        "varying the brief's uncertainties plus lighting, pin finish, pin length and frame rate; write "
        "trials.csv, summary.json and plots. Each trial has its own seed: rerun one with --only INDEX.",
    )
    t.add_argument("--n", type=int, default=100, metavar="N", help="number of trials (default 100)")
    t.add_argument("--seed", type=int, default=0, metavar="S", help="the run's seed (default 0)")
    t.add_argument("--vary", metavar="NAMES",
                   help="comma-separated: light_level, light_direction, finish, pin_length, frame_rate, "
                   "or all (default), none")
    t.add_argument("--workers", type=int, default=1, metavar="K", help="worker processes (default 1)")
    t.add_argument("--out", metavar="DIR", help="output directory (default runs/trials-seedS)")
    t.add_argument("--json", action="store_true", help="print the JSON summary only")
    t.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (tcp://host:port)")
    t.add_argument("--only", metavar="INDICES", help="run only these trials (e.g. 137 or 3,5,10-12)")
    t.add_argument("--cell", metavar="CELL", help="simulated cell config (default configs/cells/sim.yaml)")
    t.add_argument("--keep", choices=["failures", "all", "none"], default="failures",
                   help="which trials keep their tick log and frames (default failures)")
    t.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    t.add_argument("--from-csv", metavar="CSV",
                   help="run nothing: summarise and plot the trials of CSV again (e.g. a stopped run's "
                   "trials.partial.csv) into --out (default: beside the CSV)")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    t.set_defaults(func=cmd_trials)
    return p


_HANDLER: logging.Handler | None = None


def _configure_logging(verbose: int) -> None:
    global _HANDLER
    root = logging.getLogger()
    if _HANDLER is not None:
        root.removeHandler(_HANDLER)
    handler = _HANDLER = logging.StreamHandler(sys.stderr)
    handler.setLevel(logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    if verbose:
        logging.getLogger("pinsert").setLevel(handler.level)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinsert`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    _configure_logging(args.verbose)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        for e in exc.errors:
            _err(str(e))
        return EXIT_BAD_INPUT
    except PinsertError as exc:
        _err(f"pinsert: {exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _err("pinsert: interrupted")
        return EXIT_FAILED
    except Exception as exc:
        if os.environ.get("PINSERT_DEBUG"):
            raise
        _err(f"pinsert: internal error: {type(exc).__name__}: {exc}")
        _err("this is a bug in pinsert; run again with PINSERT_DEBUG=1 to see where")
        return EXIT_BUG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
