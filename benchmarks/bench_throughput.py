"""Trials a minute with and without issue 16's speed-ups, side by side in one process.

    python -m benchmarks.bench_throughput [--n 4] [--seed 2026] [--json]

The same trials (``pinsert trials``' specs for ``--seed``, all variations, ``keep=none``) run
in this process twice, interleaved trial by trial:

- **old**: what the code did before issue 16's throughput work: the tree ticked every
  period (no ``skip_idle``), the contact guard and the bent-pin handler walking the whole
  tree for the running skills, a gauge's ``history()`` through ``ForceChannel.recent`` and an
  axis's ``state()`` through ``axis_reading``;
- **new**: as the code runs trials now.

Each trial's CSV row must be the same in both (wall times aside); a difference is reported
(``rows_identical``). Trials a minute are given from the process's CPU time
(``time.process_time``: the machine is shared; the ratio is the figure to trust) and from wall
time. Nothing is asserted about speed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pinsert.bt.runner as runner_module
from pinsert.app.trials.trial import run_trial
from pinsert.app.trials.variations import VARIATIONS, make_specs
from pinsert.hal.sim import devices
from pinsert.hal.sim.devices import SimAxis


@contextlib.contextmanager
def old_code() -> Iterator[None]:
    """Put back what the code did before the speed-ups (see the module docstring)."""
    plain = runner_module.Runner

    class OldRunner(plain):  # type: ignore[misc, valid-type]
        running_leaves = None  # the contact guard walks root.iterate() again

        def __init__(self, *a: Any, **k: Any) -> None:
            k["skip_idle"] = False
            super().__init__(*a, **k)

    fast_history, fast_state = devices.recent_samples, SimAxis.state

    def old_state(self: SimAxis) -> Any:
        return self._w().axis_reading(self._axis)[2]

    runner_module.Runner = OldRunner  # type: ignore[misc]
    devices.recent_samples = lambda ch, since: ch.recent(since)
    SimAxis.state = old_state  # type: ignore[method-assign]
    try:
        yield
    finally:
        runner_module.Runner = plain  # type: ignore[misc]
        devices.recent_samples = fast_history
        SimAxis.state = fast_state  # type: ignore[method-assign]


def _row(spec: Any) -> tuple[dict[str, Any], float, float]:
    c0, w0 = time.process_time(), time.perf_counter()
    row = run_trial(spec)
    return {k: v for k, v in row.items() if "wall" not in k}, time.process_time() - c0, time.perf_counter() - w0


def measure(n: int = 4, seed: int = 2026) -> dict[str, Any]:
    """Run ``n`` trials each way, interleaved; the figures (see the module docstring)."""
    cpu = {"old": 0.0, "new": 0.0}
    wall = {"old": 0.0, "new": 0.0}
    differ: list[int] = []
    outcomes: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            rows = {}
            for mode in ("old", "new") if i % 2 == 0 else ("new", "old"):
                spec = make_specs(i + 1, seed, tuple(VARIATIONS), Path(tmp) / mode, only=[i], keep="none")[0]
                with old_code() if mode == "old" else contextlib.nullcontext():
                    rows[mode], c, w = _row(spec)
                cpu[mode] += c
                wall[mode] += w
            if rows["old"] != rows["new"]:
                differ.append(i)
            outcomes.append(str(rows["new"]["outcome"]))
    per_min = {m: 60.0 * n / cpu[m] for m in cpu}
    per_min_wall = {m: 60.0 * n / wall[m] for m in wall}
    return {
        "trials": n,
        "seed": seed,
        "outcomes": outcomes,
        "rows_identical": not differ,
        "rows_differing": differ,
        "cpu_s_per_trial_old": cpu["old"] / n,
        "cpu_s_per_trial_new": cpu["new"] / n,
        "trials_per_cpu_min_old": per_min["old"],
        "trials_per_cpu_min_new": per_min["new"],
        "speedup_cpu": cpu["old"] / cpu["new"],
        "trials_per_wall_min_old": per_min_wall["old"],
        "trials_per_wall_min_new": per_min_wall["new"],
        "speedup_wall": wall["old"] / wall["new"],
    }


def main(argv: list[str] | None = None) -> int:
    """Print the figures."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_throughput", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.n < 1:
        print("--n must be at least 1", file=sys.stderr)
        return 2
    out = measure(args.n, args.seed)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{out['trials']} trials (seed {out['seed']}), each run the old way and the new, interleaved:")
    print(f"  old  {out['cpu_s_per_trial_old']:6.2f} CPU s a trial = {out['trials_per_cpu_min_old']:6.1f} a CPU minute"
          f"  ({out['trials_per_wall_min_old']:.1f} a wall minute)")
    print(f"  new  {out['cpu_s_per_trial_new']:6.2f} CPU s a trial = {out['trials_per_cpu_min_new']:6.1f} a CPU minute"
          f"  ({out['trials_per_wall_min_new']:.1f} a wall minute)")
    print(f"  speed-up {out['speedup_cpu']:.2f}x CPU, {out['speedup_wall']:.2f}x wall; rows identical: "
          f"{out['rows_identical']} {out['rows_differing'] or ''}; outcomes {', '.join(out['outcomes'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
