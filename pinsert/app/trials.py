"""Monte Carlo robustness trials: many randomised insertions on the simulated cell.

A *trial* is one harness job with a single wire into a random hole of the 13-hole
connector (the cell teaches its reference, then inserts that wire). The simulated world
already draws the fixture pose, the grasp and the pin's protrusion from its seed; a trial
also varies the quantities of :data:`VARIATIONS` (lighting, pin finish, pin length, frame
rate), through ``open_cell(..., overrides={"sim": ...})`` and the job's pin type.

Every trial has its own seed, derived from the run's seed and the trial's index
(:func:`trial_seed`), so any one trial can be rerun alone::

    pinsert trials --n 2000 --seed 7 --workers 2 --out runs/trials
    pinsert trials --seed 7 --only 137 --out runs/t137     # the same trial 137, alone

:func:`run_trials` writes ``trials.csv`` (one row a trial), ``summary.json`` (the keys of
:func:`summarise`) and PNG plots of error and success against each varied quantity
(:mod:`pinsert.app.trials_plot`). Trials run in parallel over processes, or on a Dask
distributed cluster (``scheduler="tcp://host:port"``; needs ``pip install 'pinsert[cluster]'``).
The trials never influence what the skills know: only the run report reads the oracle.
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import csv
import json
import logging
import math
import shutil
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.base.errors import ConfigError, PinsertError
from pinsert.base.resources import SOURCE_ROOT

log = logging.getLogger(__name__)

ROOT = SOURCE_ROOT
"""The project's root (trees/ and configs/ live here in a checkout)."""

FORCE_LIMIT_N = 10.0
"""The force the cell must never exceed (BRIEF), N; a trial above it is a failure."""

__all__ = [
    "CSV_COLUMNS",
    "SUMMARY_KEYS",
    "VARIATIONS",
    "TrialSpec",
    "Variation",
    "make_specs",
    "percentile",
    "read_csv",
    "rerun_command",
    "run_trial",
    "run_trials",
    "summarise",
    "summarise_csv",
    "trial_seed",
    "wilson",
]


# --------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %).

    Args:
        successes: Number of successes, ``0 <= successes <= n``.
        n: Number of trials.
        z: Normal quantile (1.96 for 95 %).

    Returns:
        ``(lo, hi)`` within ``[0, 1]``; ``(0.0, 1.0)`` when ``n`` is 0.

    Raises:
        ValueError: ``successes`` outside ``[0, n]``.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n], got {successes} of {n}")
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        lo = 0.0
    if successes == n:
        hi = 1.0
    return (lo, hi)


def percentile(values: Iterable[float], q: float) -> float | None:
    """The ``q``-th percentile (0-100, linear interpolation as numpy's default), None if empty.

    Raises:
        ValueError: ``q`` outside ``[0, 100]``.
    """
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile q must lie in [0, 100], got {q}")
    data = sorted(float(v) for v in values if v is not None and math.isfinite(v))
    if not data:
        return None
    pos = (len(data) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(data) - 1)
    return data[lo] + (data[hi] - data[lo]) * (pos - lo)


# --------------------------------------------------------------------------------------------
# what a trial varies
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variation:
    """One randomised quantity of a trial.

    Attributes:
        name: The name given to ``--vary`` and the CSV column.
        doc: What it is, with its unit and range.
        sample: Draws a value from a numpy Generator.
        apply: Writes a value into ``(sim_overrides, job)``; ``job`` holds ``pin_type``.
        numeric: Whether the value is a number (plots bin it) or a category.
    """

    name: str
    doc: str
    sample: Callable[[np.random.Generator], Any]
    apply: Callable[[Any, dict[str, Any], dict[str, Any]], None]
    numeric: bool = True


def _set(d: dict[str, Any], path: Sequence[str], value: Any) -> None:
    for key in path[:-1]:
        d = d.setdefault(key, {})
    d[path[-1]] = value


def _apply_finish(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    job["pin_type"] = f"{value}_064"


def _apply_length(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    # The job (what the skills are told) keeps the full range [10, 40]; only the world knows L.
    job["pin_length_mm"] = float(value)


VARIATIONS: dict[str, Variation] = {
    v.name: v
    for v in (
        Variation("light_level", "front light level, fraction 0.25-1.0",
                  lambda r: float(r.uniform(0.25, 1.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "level"), float(v))),
        Variation("light_direction", "front light azimuth about yw, deg -30..+30 (0 = camera side)",
                  lambda r: float(r.uniform(-30.0, 30.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "azimuth"), float(v))),
        Variation("finish", "pin finish, silver or gold", lambda r: str(r.choice(["silver", "gold"])),
                  _apply_finish, numeric=False),
        Variation("pin_length", "pin protrusion from the fingertips, mm 10-40",
                  lambda r: float(r.uniform(10.0, 40.0)), _apply_length),
        Variation("frame_rate", "camera frame rate, frames/s 30-120",
                  lambda r: float(r.uniform(30.0, 120.0)),
                  lambda v, s, j: _set(s, ("camera", "frame_rate"), float(v))),
    )
}
"""Every quantity a trial can vary, by name (all of them by default)."""

HOLES = tuple(range(1, 14))
"""The holes of the brief's connector (``circular13``): each trial picks one at random."""

SUMMARY_KEYS = ("n", "success_rate", "ci95", "lateral_error_mm", "failures", "cycle_time_s", "peak_force_n")
"""The keys of the JSON summary (issue 7), in order."""

CSV_COLUMNS = [
    "index", "seed", "hole", *VARIATIONS, "outcome", "cause", "lateral_error_mm", "peak_force_n",
    "cycle_time_s", "cell_time_s", "wall_time_s", "rerun_differs",
]
"""The columns of ``trials.csv`` (a variation not varied is left empty)."""


def parse_vary(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """The variation names of ``--vary`` (comma-separated; ``all``, ``none`` or None).

    Raises:
        ConfigError: an unknown name (the message lists the known ones).
    """
    if text is None:
        return tuple(VARIATIONS)
    items = [t.strip() for t in (text.split(",") if isinstance(text, str) else text) if t.strip()]
    if items in (["all"], []):
        return tuple(VARIATIONS) if items == ["all"] else ()
    if items == ["none"]:
        return ()
    for name in items:
        if name not in VARIATIONS:
            raise ConfigError(f"unknown variation '{name}'; known: {', '.join(VARIATIONS)} (or all, none)")
    return tuple(dict.fromkeys(items))


def trial_seed(seed: int, index: int) -> int:
    """The world seed of trial ``index`` of a run with ``seed`` (independent streams, 31 bits)."""
    state = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(index)]).generate_state(1)
    return int(state[0]) & 0x7FFFFFFF


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs (picklable: it travels to worker processes).

    Attributes:
        index: The trial's index in its run.
        seed: The world seed (:func:`trial_seed`).
        hole: The hole the wire goes into.
        values: The varied quantities, by variation name.
        out_dir: The trial's own directory (job file, results, tick log, frames).
        cell: The cell config file.
        tree: The harness tree file.
        keep: ``"failures"``: a failed trial runs again with a tick log (kept with its frames);
            ``"all"``: every trial keeps its tick log and frames; ``"none"``: no tick log.
    """

    index: int
    seed: int
    hole: int
    values: dict[str, Any]
    out_dir: str
    cell: str
    tree: str
    keep: str = "failures"


def make_specs(
    n: int,
    seed: int,
    vary: Sequence[str],
    out_dir: Path,
    *,
    only: Sequence[int] | None = None,
    cell: Path | None = None,
    tree: Path | None = None,
    keep: str = "failures",
) -> list[TrialSpec]:
    """The trials of a run: indices ``0..n-1`` (or ``only``), each from its own random stream.

    A trial's hole and varied values depend only on ``(seed, index)``, never on ``n`` or on
    which variations are varied, so ``--only 137`` reproduces trial 137 exactly.

    Raises:
        ConfigError: ``n`` < 1, an index outside ``[0, n)`` when ``n`` is given, a bad ``keep``.
    """
    if keep not in ("failures", "all", "none"):
        raise ConfigError(f"keep must be failures, all or none, got '{keep}'")
    if only is None:
        if n < 1:
            raise ConfigError(f"--n must be at least 1, got {n}")
        indices: Sequence[int] = range(n)
    else:
        indices = list(only)
        bad = [i for i in indices if i < 0]
        if bad:
            raise ConfigError(f"trial indices must be >= 0, got {bad}")
    cell_file = (cell or ROOT / "configs" / "cells" / "sim.yaml").resolve()
    tree_file = (tree or ROOT / "trees" / "harness.yaml").resolve()
    if not cell_file.exists():
        raise ConfigError(f"cell config '{cell_file}' not found")
    if not tree_file.exists():
        raise ConfigError(f"tree file '{tree_file}' not found")
    specs = []
    for i in indices:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(i), 1]))
        hole = int(rng.choice(HOLES))
        drawn = {name: v.sample(rng) for name, v in VARIATIONS.items()}  # always all: streams stay aligned
        values = {name: drawn[name] for name in vary}
        specs.append(TrialSpec(i, trial_seed(seed, i), hole, values, str(out_dir / "trials" / f"t{i:05d}"),
                               str(cell_file), str(tree_file), keep))
    return specs


def rerun_command(seed: int, index: int, vary: Sequence[str]) -> str:
    """The command that reruns one trial alone."""
    extra = "" if tuple(vary) == tuple(VARIATIONS) else f" --vary {','.join(vary) or 'none'}"
    return f"pinsert trials --seed {seed} --only {index}{extra}"


# --------------------------------------------------------------------------------------------
# one trial
# --------------------------------------------------------------------------------------------


def _job_text(spec: TrialSpec, pin_type: str) -> str:
    return (
        "pinsert_job: 1\n"
        f"job: trial{spec.index}\n"
        "connector: circular13\n"
        f"tree: {json.dumps(spec.tree)}\n"
        "order: as_given\n"
        f"pin: {{type: {pin_type}, protrusion_mm: [10, 40]}}\n"
        "wires:\n"
        f"  - {{wire: W1, hole: {spec.hole}}}\n"
    )


def trial_overrides(spec: TrialSpec) -> tuple[dict[str, Any], str]:
    """The simulator overrides and the job's pin type for a trial's varied values."""
    sim: dict[str, Any] = {}
    job: dict[str, Any] = {"pin_type": "silver_064"}
    for name, value in spec.values.items():
        VARIATIONS[name].apply(value, sim, job)
    if "pin_length_mm" in job:
        length = job["pin_length_mm"]
        _set(sim, ("pin_types", job["pin_type"], "protrusion"), [length, length])
    return sim, str(job["pin_type"])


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
                      ticklog=ticklog)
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
    if not wire["inserted"]:
        outcome, cause = "failed", str(wire["reason"] or summ.get("reason") or "unknown")
    elif lat is None:
        outcome, cause = "failed", "reported inserted, but no pin went in (truth)"
    elif peak > FORCE_LIMIT_N:
        outcome, cause = "failed", f"force limit exceeded ({peak:.2f} N > {FORCE_LIMIT_N:g} N)"
    else:
        outcome, cause = "inserted", ""
    row.update(outcome=outcome, cause=cause, lateral_error_mm=lat, peak_force_n=peak,
               cycle_time_s=wire["cycle_time_s"], cell_time_s=summ["cell_time_s"], wall_time_s=wall)
    return row


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------


def cause_key(cause: str) -> str:
    """A failure cause without its per-trial numbers, so that alike failures count together."""
    import re

    return re.sub(r"-?\d+(\.\d+)?", "#", cause).strip() or "unknown"


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The JSON summary of issue 7 over trial rows.

    Returns:
        ``{"n", "success_rate", "ci95": [lo, hi], "lateral_error_mm": {"p50", "p95", "p99", "max"},
        "failures": {cause: count}, "cycle_time_s": {"p50", "p95"}, "peak_force_n": {"max"}}``;
        a statistic of no value (no insertion) is None.
    """
    n = len(rows)
    ok = [r for r in rows if r["outcome"] == "inserted"]
    lo, hi = wilson(len(ok), n)
    lat = [float(r["lateral_error_mm"]) for r in ok]
    cyc = [float(r["cycle_time_s"]) for r in ok]
    peaks = [float(r["peak_force_n"]) for r in rows if r["peak_force_n"] not in ("", None)]
    fails = Counter(cause_key(str(r["cause"])) for r in rows if r["outcome"] != "inserted")
    return {
        "n": n,
        "success_rate": len(ok) / n if n else 0.0,
        "ci95": [lo, hi],
        "lateral_error_mm": {
            "p50": percentile(lat, 50), "p95": percentile(lat, 95), "p99": percentile(lat, 99),
            "max": max(lat) if lat else None,
        },
        "failures": dict(fails.most_common()),
        "cycle_time_s": {"p50": percentile(cyc, 50), "p95": percentile(cyc, 95)},
        "peak_force_n": {"max": max(peaks) if peaks else None},
    }


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write the trial rows (sorted by index) as CSV with :data:`CSV_COLUMNS`."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in sorted(rows, key=lambda r: int(r["index"])):
            w.writerow({k: _fmt(r.get(k, "")) for k in CSV_COLUMNS})


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Trial rows from a ``trials.csv`` (or the ``trials.partial.csv`` of a run that was stopped).

    Raises:
        ConfigError: the file is missing or is not a trials CSV.
    """
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            missing = {"index", "outcome", "cause", "lateral_error_mm", "peak_force_n", "cycle_time_s"} - set(
                reader.fieldnames or [])
            if missing:
                raise ConfigError(f"{path} is not a trials CSV (no column {', '.join(sorted(missing))})")
            rows: list[dict[str, Any]] = []
            for raw in reader:
                row: dict[str, Any] = dict(raw)
                for k, v in raw.items():
                    if k in ("outcome", "cause", "finish", "rerun_differs") or v in ("", None):
                        continue
                    try:
                        row[k] = float(v) if k not in ("index", "seed", "hole") else int(v)
                    except ValueError:
                        raise ConfigError(f"{path}: column {k} of trial {raw.get('index')} is not a number: "
                                          f"'{v}'") from None
                if row.get("lateral_error_mm") == "":
                    row["lateral_error_mm"] = None
                rows.append(row)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    return rows


def summarise_csv(path: Path, out_dir: Path, *, plots: bool = True) -> dict[str, Any]:
    """Summary and plots again from a trials CSV: ``summary.json`` and PNGs in ``out_dir``."""
    rows = read_csv(path)
    if not rows:
        raise ConfigError(f"{path} holds no trials")
    vary = [name for name in VARIATIONS if any(r.get(name) not in ("", None) for r in rows)]
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if plots:
        from pinsert.app.trials_plot import plot_trials

        plot_trials(rows, vary, out_dir)
    return summary


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.9g}"
    return "" if v is None else v


# --------------------------------------------------------------------------------------------
# a run of trials
# --------------------------------------------------------------------------------------------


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


def _run_local(specs: Sequence[TrialSpec], workers: int, on_row: Callable[[dict[str, Any]], None]) -> None:
    if workers <= 1:
        for s in specs:
            on_row(run_trial(s))
        return
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers)
    try:
        futures = [pool.submit(run_trial, s) for s in specs]
        for fut in concurrent.futures.as_completed(futures):
            on_row(fut.result())
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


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
        cell: The cell config (default ``configs/cells/sim.yaml``).
        tree: The harness tree (default ``trees/harness.yaml``); its folder is copied to
            ``out_dir/trees`` first, and every trial reads the copy.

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
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tree = _snapshot_trees(tree or ROOT / "trees" / "harness.yaml", out)
    specs = make_specs(n, seed, names, out, only=only, cell=cell, tree=tree, keep=keep)
    rows: list[dict[str, Any]] = []
    bar = _Progress(len(specs), progress)
    partial = (out / "trials.partial.csv").open("w", newline="")
    writer = csv.DictWriter(partial, CSV_COLUMNS, extrasaction="ignore")
    writer.writeheader()

    def on_row(row: dict[str, Any]) -> None:
        rows.append(row)
        writer.writerow({k: _fmt(row.get(k, "")) for k in CSV_COLUMNS})
        partial.flush()
        if row["outcome"] != "inserted":
            log.warning("trial %s failed: %s (rerun: %s)", row["index"], row["cause"],
                        rerun_command(seed, int(row["index"]), names))
        bar.update(row)

    commit = _git_state()  # the code the trials run: taken before they start, not after
    wall0 = time.perf_counter()
    interrupted = False
    try:
        if scheduler:
            _run_dask(specs, scheduler, on_row)
        else:
            _run_local(specs, workers, on_row)
    except (KeyboardInterrupt, concurrent.futures.process.BrokenProcessPool):
        interrupted = True
        log.warning("interrupted after %d of %d trials: summarising those", len(rows), len(specs))
    finally:
        partial.close()
    if not rows:
        raise PinsertError("interrupted before any trial ended") if interrupted else PinsertError("no trial ran")
    wall = time.perf_counter() - wall0
    write_csv(out / "trials.csv", rows)
    (out / "trials.partial.csv").unlink(missing_ok=True)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    files = [str(out / "trials.csv"), str(out / "summary.json")]
    if plots:
        from pinsert.app.trials_plot import plot_trials

        files += [str(p) for p in plot_trials(rows, names, out)]
    failed = sorted((r for r in rows if r["outcome"] != "inserted"), key=lambda r: int(r["index"]))
    report = dict(summary)
    report.update(
        seed=seed,
        vary=list(names),
        workers=workers,
        scheduler=scheduler,
        wall_time_s=wall,
        failed_trials=[{"index": int(r["index"]), "seed": int(r["seed"]), "cause": r["cause"],
                        "rerun": rerun_command(seed, int(r["index"]), names)} for r in failed],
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


def _git_state() -> str:
    """The checkout's commit, with ``+dirty`` when it has local changes ("" outside a checkout)."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=10, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+dirty" if head and dirty else "")


def spec_dict(spec: TrialSpec) -> dict[str, Any]:
    """A trial spec as a plain dict (for logs and reports)."""
    return asdict(spec)
