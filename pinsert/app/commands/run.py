"""``pinsert run [TREE_OR_JOB]``: run a tree on a cell, or a harness job.

Names are found on the search path of :mod:`pinsert.base.resources` (the project folder,
``PINSERT_PATH``, the installed defaults): ``pinsert run`` alone runs the job ``demo``,
``pinsert run full13`` the job ``configs/jobs/full13.yaml``, ``pinsert run insert_pin`` the
tree ``trees/insert_pin.yaml``. Every run says where it wrote its results, and never writes
into a directory that already holds files.
"""

from __future__ import annotations

import argparse
import datetime
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pinsert.app.commands.base import EXIT_FAILED, EXIT_OK, Command, UsageError, fresh_dir
from pinsert.app.commands.validate import is_job
from pinsert.app.commands.view import port_number
from pinsert.base import resources, yamlio
from pinsert.base.errors import ConfigError


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """The tree inputs of ``--set NAME=VALUE`` options (each value read as YAML).

    Raises:
        UsageError: an item is not ``NAME=VALUE``, or its value is not YAML.
    """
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


def find_target(name: str | None) -> Path:
    """The file to run: an existing path, else a job, else a tree of that name on the search path.

    Raises:
        ConfigError: nothing of that name (the message lists where it looked).
    """
    if name is None:
        return resources.find("job", resources.DEFAULT_JOB)
    path = Path(name)
    if path.is_file():
        return path
    if path.suffix in (".yaml", ".yml") and (path.is_absolute() or path.parent != Path()):
        raise ConfigError(f"no such file: {path}")
    try:
        return resources.find("job", name)
    except ConfigError as job_error:
        try:
            return resources.find("tree", name)
        except ConfigError as tree_error:
            raise ConfigError(f"no such file: {name}; and {job_error.message}; and {tree_error.message}") from None


def run(args: argparse.Namespace) -> int:
    """Run a tree on a cell, or a harness job."""
    target = find_target(args.target)
    if getattr(args, "view", None) is not None:  # --view: the run followed in the browser (pinsert view)
        from pinsert.app.view.live import follow_run

        return follow_run(target, args, lambda: _run_job(target, args) if is_job(target) else _run_tree(target, args),
                          print)
    if is_job(target):
        return _run_job(target, args)
    return _run_tree(target, args)


def _run_job(target: Path, args: argparse.Namespace) -> int:
    from pinsert.app.jobs import load_job, run_job

    if args.no_cell:
        raise UsageError("--no-cell: a job runs on a cell (give --cell CELL; the default is sim)")
    if args.set:
        raise UsageError("--set gives tree inputs; a job supplies its tree's inputs itself")
    if args.substitute:
        raise UsageError("--substitute replaces the skills of a tree, not a job: run the tree")
    job = load_job(target)
    cell = resources.find("cell", args.cell) if args.cell else None
    if args.resume:
        if args.out:
            raise UsageError("--resume RUN_DIR continues in RUN_DIR: leave out --out")
        out = Path(args.resume)
    else:
        out = fresh_dir(Path(args.out) if args.out else None, Path("runs") / f"{job.name}-seed{args.seed}")
    from pinsert.app.groot2 import serving
    from pinsert.app.signals import stop_on_signals

    # a stop signal after the run's own (run_job's) handlers are gone is noted, not fatal: the table is printed
    # and the exit status is the run's (before, a third SIGTERM 100 ms after the first ended it with 143)
    with stop_on_signals() as after:
        with serving(getattr(args, "groot2", None), job.tree, print) as groot2:  # --groot2: watch it live
            results = run_job(target, cell, args.seed, out, progress=not args.quiet, ticklog=not args.no_log,
                              max_ticks=args.ticks, max_time=args.time, tick_hz=args.tick_hz, resume=args.resume,
                              post_tick=[*groot2, *_view_control(args)], blackbox=False if args.no_blackbox else None)
            after.armed = False
        return _report(results, out, args)


def _report(results: dict[str, Any], out: Path, args: argparse.Namespace) -> int:
    """Print a job's table and where its files are; its exit status."""
    from rich.console import Console

    from pinsert.app.results import format_table

    Console().print(format_table(results))
    summary = results["summary"]
    if summary["reason"] in ("tick limit", "time limit"):
        print(f"stopped by the {summary['reason']} (--ticks / --time)")
    files = [f"results: {out / 'results.json'}"]
    if not args.no_log:
        log = max(out.glob("ticks*.jsonl"), key=lambda p: p.stat().st_mtime, default=out / "ticks.jsonl")
        files.append(f"tick log: {log} (pinsert show {log} [--tick N])")
    files.append(f"records: {out / 'run.db'}")
    print(f"wrote {out}: " + "; ".join(files))
    done = summary["inserted"] == summary["total"] and summary["outcome"] != "FAILURE"  # a safety stop fails it
    return EXIT_OK if done else EXIT_FAILED


def _run_tree(target: Path, args: argparse.Namespace) -> int:
    import py_trees

    from pinsert.bt.loader import load_tree
    from pinsert.bt.show import summary
    from pinsert.bt.ticklog import TickLog, read

    # A process may run many trees (tests, a notebook): nothing of an earlier run may leak into this one
    # (a skill's input still holding the last run's value, e.g. locate_holes' previous analysis).
    py_trees.blackboard.Blackboard.clear()
    tree = load_tree(target, inputs=parse_set(args.set))
    substitutions = _substitute(tree, args.substitute) if args.substitute else None
    if args.no_cell:
        from pinsert.bt.loader import refuse_cell_skills

        refuse_cell_skills(tree)
    cell_path = None if args.no_cell else resources.find("cell", args.cell or "sim")
    ticklog = None
    if not args.no_log:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = fresh_dir(Path(args.out) if args.out else None, Path("runs") / f"{target.stem}-{stamp}")
        from pinsert.app.logheader import run_meta

        meta = {**run_meta(tree, cell_path, args.seed), "tree": str(target)}
        ticklog = TickLog(out / "ticks.jsonl", nodes=tree.nodes, meta=meta)
    from pinsert.app.signals import stop_on_signals

    try:
        with stop_on_signals():  # SIGTERM / SIGHUP: a controlled stop, as Ctrl-C
            result = _tick(tree, cell_path, args, ticklog, substitutions)
    finally:
        if ticklog is not None:
            ticklog.close()
    where = f" on {cell_path}" if cell_path else " (no cell, simulated clock)"
    print(
        f"{target}{where}: {result.status.value} ({result.reason}) after {result.ticks} ticks, "
        f"{result.time:.3f} s of clock time"
    )
    if ticklog is None:
        print("wrote nothing (--no-log)")
    else:
        if not result.ok:
            print(summary(read(ticklog.path)))
        print(f"tick log: {ticklog.path} (pinsert show {ticklog.path} [--tick N])")
    return EXIT_OK if result.ok else EXIT_FAILED


def _substitute(tree: Any, rules_file: str) -> Any:
    """``--substitute RULES.yaml``: replace the tree's skills by the rules' doubles; the applied rules."""
    from pinsert.bt.substitute import apply, describe, load_rules

    rules = apply(tree, load_rules(rules_file))
    print(f"{rules_file}: {len(rules.substituted)} skills substituted")
    for line in describe(rules):
        print(f"  {line}")
    return rules


def _tick(tree: Any, cell_path: Path | None, args: argparse.Namespace, ticklog: Any, substitutions: Any = None) -> Any:
    """Run the loaded tree on the cell (or on a bare simulated clock); the runner's result."""
    from pinsert.base.clock import SimClock
    from pinsert.bt.runner import Runner

    cell: Any = None
    if cell_path is not None:
        from pinsert.hal.cellconfig import open_cell

        cell = open_cell(cell_path, seed=args.seed)
        clock = cell.clock
        tick_hz = float(cell.options.get("tick_hz", 1000.0))
    else:
        clock = SimClock()
        tick_hz = 1000.0
    from pinsert.app.groot2 import serving
    from pinsert.app.trace import open_trace

    trace = None
    try:
        box = _blackbox(tree, cell, clock, args, ticklog)
        trace = open_trace(box, ticklog.path.parent) if box is not None else None  # the run's signals
        with serving(getattr(args, "groot2", None), tree.path, print) as groot2:  # --groot2: watch it live
            runner = Runner(tree.root, clock, args.tick_hz or tick_hz, cell=cell, max_ticks=args.ticks,
                            max_time=args.time, ticklog=ticklog,
                            pre_tick=[*_guards(cell), *([substitutions.pre_tick] if substitutions is not None else [])],
                            post_tick=[*groot2, *_view_control(args), *([trace] if trace is not None else [])],
                            setup=box is None,
                            on_stop=[box.run_stopped] if box is not None else [])
            if box is not None:
                box.tick = lambda: runner.ticks
            return runner.run()
    finally:
        if trace is not None:
            trace.close()
        if cell is not None:
            cell.close()


def _view_control(args: argparse.Namespace) -> list[Any]:
    """``--view``: the handlers of the page's run controller (pause, step, breakpoints); none without it."""
    control = getattr(args, "view_control", None)
    return [] if control is None else control.handlers()


def _guards(cell: Any) -> list[Any]:
    """The safety handlers a job installs (device health, force watchdog, contact guard); none without a cell."""
    if cell is None:
        return []
    from pinsert.app.jobs import _handlers

    return list(_handlers(cell))


def _blackbox(tree: Any, cell: Any, clock: Any, args: argparse.Namespace, ticklog: Any) -> Any:
    """The run's black box (beside the tick log), with the tree set up on its tapped cell; None when off."""
    if cell is None or ticklog is None or getattr(args, "no_blackbox", False):
        return None
    import py_trees

    from pinsert.app.blackbox import open_blackbox

    box = open_blackbox(cell, ticklog.path.parent)
    if box is not None:  # the skills see the cell through the black box's tap
        py_trees.trees.setup(tree.root, cell=box.cell_for_skills(cell), clock=clock, blackbox=box)
    return box


def _tick_rate(text: str) -> float:
    """``--tick-hz``: a finite number > 0 (argparse turns the error into exit status 2)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"a finite number of ticks a second > 0, got '{text}'")
    return value


def _arguments(r: argparse.ArgumentParser) -> None:
    r.add_argument("target", nargs="?", metavar="TREE_OR_JOB",
                   help="a job or tree: a file, or a name on the search path (default: the job demo)")
    r.add_argument("--cell", metavar="CELL", help="cell config: a file or a name (default sim)")
    r.add_argument("--no-cell", action="store_true", help="run a tree with no cell, on a simulated clock")
    r.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the simulated cell (default 0)")
    r.add_argument("--out", metavar="DIR", help="a new or empty directory for the results and the tick log "
                   "(default runs/JOB-seedN or runs/TREE-TIME, or a fresh name beside it)")
    r.add_argument("--ticks", type=int, metavar="N", help="stop after N ticks")
    r.add_argument("--time", type=float, metavar="S", help="stop after S seconds of clock time")
    r.add_argument("--tick-hz", type=_tick_rate, metavar="HZ", help="tick rate (default: the cell's, else 1000)")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="give a tree input")
    r.add_argument("--no-log", action="store_true", help="write no tick log")
    r.add_argument("--no-blackbox", action="store_true", help="keep no black box of failed skills "
                   "(RUN_DIR/blackbox/; on by default, bounded by the cell config's options.blackbox)")
    r.add_argument("--resume", metavar="RUN_DIR", help="continue the stopped job recorded in RUN_DIR (its run.db): "
                   "the wires in are left alone, the cell is checked against the records first")
    r.add_argument("--substitute", metavar="RULES.yaml", help="a tree only: replace skills by scripted test doubles "
                   "(docs/testing-skills.md, 'Testing a tree's recovery logic')")
    r.add_argument("--groot2", nargs="?", const="1667", metavar="[HOST:]PORT",
                   help="serve the run to Groot2 (BT.CPP's Groot2Publisher protocol, ZeroMQ) on PORT and PORT+1 "
                   "(default 1667, loopback; pip install 'pinsert[groot2]')")
    r.add_argument("--view", nargs="?", type=port_number, const=8765, metavar="PORT",
                   help="follow the run in the browser on 127.0.0.1:PORT (default 8765; 0: any free port)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress display")


COMMAND = Command(
    name="run",
    help="run a tree or a harness job",
    description="Run a job, or a tree on a cell (default: the simulated cell sim). A name is looked up in "
    "the project folder (configs/jobs/, trees/), then PINSERT_PATH, then pinsert's own files; with no "
    "argument: the job demo.",
    arguments=_arguments,
    run=run,
)
