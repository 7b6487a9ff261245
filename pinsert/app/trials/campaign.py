"""A run of trials: in this process, over worker processes or on a Dask cluster; the files it writes."""

from __future__ import annotations

import csv
import json
import logging
import math
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.app.about import git_state
from pinsert.app.trials.records import _fmt, write_csv
from pinsert.app.trials.stats import SUMMARY_KEYS, summarise
from pinsert.app.trials.supervise import WALL_LIMIT_S, classify, run_supervised
from pinsert.app.trials.trial import run_trial
from pinsert.app.trials.variations import (
    CSV_COLUMNS,
    TrialSpec,
    make_specs,
    parse_vary,
    rerun_command,
    trial_indices,
)
from pinsert.base import resources
from pinsert.base.errors import ConfigError, PinsertError

log = logging.getLogger(__name__)


@dataclass
class _Progress:
    """A status line at most every few seconds (plain lines without a TTY, at most every 5 %)."""

    total: int
    enabled: bool
    done: int = 0
    ok: int = 0
    t0: float = field(default_factory=time.monotonic)
    _last: float = 0.0
    _last_pct: int = -1

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.ok += row["outcome"] == "inserted"
        if not self.enabled:
            return
        now = time.monotonic()
        tty = sys.stderr.isatty()
        pct = 100 * self.done // self.total
        if self.done < self.total:
            if tty and now - self._last < 1.0:
                return
            if not tty and (pct // 5 == self._last_pct // 5 or now - self._last < 10.0):
                return
        self._last, self._last_pct = now, pct
        rate = self.done / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        text = (f"trials {self.done}/{self.total} ({pct} %): {self.ok} inserted, {self.done - self.ok} failed; "
                f"{rate * 60:.1f}/min, about {eta / 60:.0f} min left")
        sys.stderr.write(("\r" + text + " " * 8) if tty else text + "\n")
        if tty and self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _run_dask(specs: Sequence[TrialSpec], address: str, on_row: Callable[[dict[str, Any]], None]) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise PinsertError("--scheduler needs Dask: pip install 'pinsert[cluster]'") from None
    try:
        client = Client(address, timeout=5)
    except (OSError, TimeoutError) as exc:
        raise PinsertError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        futures = client.map(run_trial, list(specs), pure=False)
        for fut in as_completed(futures):
            on_row(fut.result())
    finally:
        client.close()


def run_trials(
    n: int,
    seed: int,
    *,
    vary: Sequence[str] | None = None,
    workers: int = 1,
    out_dir: str | Path = "runs/trials",
    scheduler: str | None = None,
    only: Sequence[int] | None = None,
    progress: bool = True,
    plots: bool = True,
    keep: str = "failures",
    cell: Path | None = None,
    tree: Path | None = None,
    wall_limit_s: float = WALL_LIMIT_S,
) -> dict[str, Any]:
    """Run trials; write ``trials.csv``, ``summary.json`` and plots to ``out_dir``; return the summary.

    Args:
        n: Number of trials (indices ``0..n-1``), ignored when ``only`` is given.
        seed: The run's seed (each trial's seed derives from it and the index).
        vary: Variation names (default: all of :data:`VARIATIONS`).
        workers: Worker processes (1: in this process).
        out_dir: Output directory.
        scheduler: A Dask scheduler address (``tcp://127.0.0.1:8786``) to run on instead.
        only: Run only these trial indices.
        progress: Show progress on stderr.
        plots: Write PNG plots (needs matplotlib).
        keep: Which trials keep their tick log and frames: ``failures``, ``all`` or ``none``.
        cell: The cell config (default: the cell ``sim`` on the search path).
        tree: The harness tree (default: the tree ``harness`` on the search path); its folder is copied to
            ``out_dir/trees`` first, and every trial reads the copy.
        wall_limit_s: Each trial's limit in wall time (s): a worker with no result by then
            (stopped, hung) is killed and its trial recorded ``timed_out``; a worker that dies is
            recorded ``lost``; the campaign goes on (:mod:`pinsert.app.trials.supervise`). The
            limit in cell time is the job's (:data:`~pinsert.app.trials.supervise.CELL_LIMIT_S`).

    Returns:
        The summary (:func:`summarise`) plus ``"seed"``, ``"vary"``, ``"wall_time_s"``,
        ``"failed_trials"`` (index and rerun command of each failure) and ``"files"``.

    Raises:
        ConfigError: bad arguments.
        PinsertError: the Dask scheduler cannot be reached.
    """
    names = parse_vary(vary if vary is None or isinstance(vary, str) else list(vary))
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if not 0 < wall_limit_s < math.inf:
        raise ConfigError(f"a trial's wall-time limit must be a finite number > 0 s, got {wall_limit_s!r}")
    trial_indices(n, only, keep)  # bad arguments leave no files behind
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tree = _snapshot_trees(tree or resources.find("tree", "harness"), out)
    specs = make_specs(n, seed, names, out, only=only, cell=cell, tree=tree, keep=keep)
    commit = git_state()  # the code the trials run: taken before they start, not after
    wall0 = time.perf_counter()
    rows, interrupted = _run_all(specs, out, lambda i: rerun_command(seed, i, names), progress,
                                 scheduler=scheduler, workers=workers, wall_limit_s=wall_limit_s)
    wall = time.perf_counter() - wall0
    run = {"seed": seed, "vary": list(names), "workers": workers, "scheduler": scheduler, "wall_time_s": wall}
    return _write_results(rows, out, names, plots, run, rerun=lambda i: rerun_command(seed, i, names),
                          interrupted=interrupted, commit=commit)


def _run_all(
    specs: Sequence[TrialSpec],
    out: Path,
    rerun: Callable[[int], str],
    progress: bool,
    *,
    scheduler: str | None,
    workers: int,
    wall_limit_s: float = WALL_LIMIT_S,
) -> tuple[list[dict[str, Any]], bool]:
    """Run the trials, each row written to ``trials.partial.csv`` as it ends; the rows, and whether interrupted.

    Raises:
        PinsertError: no trial ended.
    """
    rows: list[dict[str, Any]] = []
    bar = _Progress(len(specs), progress)
    partial = (out / "trials.partial.csv").open("w", newline="")
    writer = csv.DictWriter(partial, CSV_COLUMNS, extrasaction="ignore")
    writer.writeheader()

    def on_row(row: dict[str, Any]) -> None:
        row = classify(row)
        rows.append(row)
        writer.writerow({k: _fmt(row.get(k, "")) for k in CSV_COLUMNS})
        partial.flush()
        if row["outcome"] != "inserted":
            log.warning("trial %s failed: %s (rerun: %s)", row["index"], row["cause"], rerun(int(row["index"])))
        bar.update(row)

    interrupted = False
    try:
        if scheduler:
            _run_dask(specs, scheduler, on_row)
        else:
            run_supervised(specs, workers, on_row, wall_limit_s=wall_limit_s)
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted after %d of %d trials: summarising those", len(rows), len(specs))
    finally:
        partial.close()
    if not rows:
        raise PinsertError("interrupted before any trial ended") if interrupted else PinsertError("no trial ran")
    return rows, interrupted


def _write_results(
    rows: list[dict[str, Any]],
    out: Path,
    names: Sequence[str],
    plots: bool,
    run: dict[str, Any],
    *,
    rerun: Callable[[int], str],
    interrupted: bool,
    commit: str,
) -> dict[str, Any]:
    """Write ``trials.csv``, ``summary.json``, the plots and ``run.json``; return the report."""
    write_csv(out / "trials.csv", rows)
    (out / "trials.partial.csv").unlink(missing_ok=True)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    files = [str(out / "trials.csv"), str(out / "summary.json")]
    if plots:
        from pinsert.app.trials.plot import plot_trials

        files += [str(p) for p in plot_trials(rows, names, out)]
    failed = sorted((r for r in rows if r["outcome"] != "inserted"), key=lambda r: int(r["index"]))
    report = dict(summary)
    report.update(run)
    report.update(
        failed_trials=[{"index": int(r["index"]), "seed": int(r["seed"]), "cause": r["cause"],
                        "rerun": rerun(int(r["index"]))} for r in failed],
        files=files,
        interrupted=interrupted,
        commit=commit,
    )
    meta = {k: v for k, v in report.items() if k not in SUMMARY_KEYS}
    (out / "run.json").write_text(json.dumps(meta, indent=2))
    report["files"].append(str(out / "run.json"))
    return report


def _snapshot_trees(tree: Path, out: Path) -> Path:
    """Copy the tree's folder (with its ``lib/``) into ``out/trees``; return the copied tree.

    Every trial of a run then reads the same tree files, even when they are edited while a
    long run goes on (the copy also documents what ran).
    """
    src = tree.resolve().parent
    if not tree.exists():
        raise ConfigError(f"tree file '{tree}' not found")
    dest = out / "trees"
    shutil.rmtree(dest, ignore_errors=True)
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return (dest / tree.name).resolve()
