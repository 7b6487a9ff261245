"""Trials in worker processes that cannot hang a campaign: one process a trial, each watched.

A pool (``ProcessPoolExecutor``) waits for ever on a stopped worker (SIGSTOP) and, when one
is killed, breaks as a whole: the campaign was called "interrupted" and the lost trial was
not named. Here every trial runs in its own forked process, which sends its row back on a
pipe; the campaign watches each one and

- a worker that ended without a row (killed, crashed) is a ``lost`` trial, named with its
  exit (``SIGKILL``), and the campaign goes on;
- a worker with no row after ``wall_limit_s`` of wall time (stopped, hung) is killed and
  the trial is ``timed_out``;
- a trial that reached its cell-time limit (the job's ``time limit``) is ``timed_out`` too.

Each such row keeps the trial's index and seed; the campaign's report gives its rerun
command (``pinsert trials --seed S --only I``) like any failed trial's.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pinsert.app.trials.trial import run_trial
from pinsert.app.trials.variations import CSV_COLUMNS, TrialSpec
from pinsert.base.errors import ConfigError

log = logging.getLogger(__name__)

WALL_LIMIT_S = 600.0
"""A trial's default limit in wall time (s): a one-wire trial takes seconds to a minute."""

CELL_LIMIT_S = 240.0
"""A trial's limit in cell time (s): ``run_job``'s default for a one-wire job (120 s a wire + 120 s)."""


@dataclass
class _Running:
    spec: TrialSpec
    proc: Any
    conn: multiprocessing.connection.Connection
    started: float


def _child(spec: TrialSpec, conn: multiprocessing.connection.Connection) -> None:
    """A worker: run the trial, send ``("row", row)`` or ``("config", message)``; Ctrl-C is the parent's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        conn.send(("row", run_trial(spec)))
    except ConfigError as exc:
        conn.send(("config", str(exc)))
    except BaseException as exc:  # a bug in a trial: an outcome of that trial, the campaign goes on
        conn.send(("row", _row(spec, "error", f"error: {type(exc).__name__}: {exc}", 0.0)))
    finally:
        conn.close()


def _row(spec: TrialSpec, outcome: str, cause: str, wall: float) -> dict[str, Any]:
    row: dict[str, Any] = {c: "" for c in CSV_COLUMNS}
    row.update(index=spec.index, seed=spec.seed, hole=spec.hole, **spec.values)
    row.update(outcome=outcome, cause=cause, wall_time_s=wall)
    return row


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"ended by {signal.Signals(-code).name}"
        except ValueError:
            return f"ended by signal {-code}"
    return f"exited with status {code}"


def classify(row: dict[str, Any]) -> dict[str, Any]:
    """A trial that failed on its cell-time limit is ``timed_out`` (the cause says which limit)."""
    if row.get("outcome") == "failed" and "time limit" in str(row.get("cause", "")):
        row["outcome"] = "timed_out"
        row["cause"] = f"timed out: {CELL_LIMIT_S:g} s of cell time"
    return row


def _preload() -> None:
    """Import what every trial imports, once, before the first fork (each forked trial then starts with it).

    About 0.3 s of CPU a trial otherwise. Importing runs no trial and draws no random number:
    the trials' outcomes do not change (``benchmarks/bench_throughput.py`` compares rows).
    """
    import pinsert.app.jobs
    import pinsert.bt.loader
    import pinsert.bt.runner
    import pinsert.hal.cellconfig
    import pinsert.hal.sim.backend
    import pinsert.skills  # noqa: F401


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def run_supervised(
    specs: Sequence[TrialSpec],
    workers: int,
    on_row: Callable[[dict[str, Any]], None],
    *,
    wall_limit_s: float = WALL_LIMIT_S,
    poll_s: float = 0.5,
) -> None:
    """Run every trial in its own process, at most ``workers`` at once; ``on_row`` for each, whatever happens.

    Raises:
        ConfigError: a trial found the tree or the cell broken (the campaign stops: every
            trial would).
        KeyboardInterrupt: Ctrl-C (the running workers are killed first).
    """
    ctx = _context()
    if ctx.get_start_method() == "fork":
        _preload()
    pending = list(specs)
    running: list[_Running] = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                spec = pending.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(spec, child), name=f"trial-{spec.index}", daemon=True)
                proc.start()
                child.close()
                running.append(_Running(spec, proc, parent, time.monotonic()))
            waits = [r.conn for r in running] + [r.proc.sentinel for r in running]
            multiprocessing.connection.wait(waits, timeout=poll_s)
            for r in list(running):
                row = _collect(r, wall_limit_s)
                if row is not None:
                    running.remove(r)
                    on_row(row)
    finally:
        for r in running:
            _kill(r)


def _collect(r: _Running, wall_limit_s: float) -> dict[str, Any] | None:
    """The trial's row if it has ended one way or another (None: still running)."""
    wall = time.monotonic() - r.started
    if r.conn.poll():
        try:
            kind, value = r.conn.recv()
        except (EOFError, OSError):
            kind, value = "lost", None
        if kind == "config":
            raise ConfigError(value)
        if kind == "row":
            r.proc.join(5.0)
            r.conn.close()
            return classify(value)
    if kind_lost := not r.proc.is_alive():
        r.proc.join()
        cause = f"lost: worker pid {r.proc.pid} {_exit_text(r.proc.exitcode)} before the trial ended"
    elif wall > wall_limit_s:
        _kill(r)
        cause = f"timed out: no result after {wall_limit_s:g} s of wall time (worker pid {r.proc.pid} killed)"
    else:
        return None
    log.error("trial %d: %s", r.spec.index, cause)
    r.conn.close()
    return _row(r.spec, "lost" if kind_lost else "timed_out", cause, wall)


def _kill(r: _Running) -> None:
    """Kill a worker (stopped or not) and reap it."""
    if r.proc.is_alive():
        with contextlib.suppress(ProcessLookupError):
            os.kill(r.proc.pid, signal.SIGKILL)  # works on a stopped process too
    r.proc.join(5.0)
