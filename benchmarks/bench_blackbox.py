"""The black box's cost in a campaign of trials: disk and time per trial, with it on and off.

    python -m benchmarks.bench_blackbox [--n N] [--seed S] [--json] [--keep-dir DIR]

Three campaigns of the same ``N`` trials (same seed, so the same trials), side by side:

* ``all, on``: ``--keep all`` (every trial keeps its tick log, frames and black box);
* ``all, off``: ``--keep all`` on a copy of the cell config with ``options.blackbox.enabled:
  false``;
* ``failures, on``: the default ``--keep failures`` (a failed trial runs again with its tick
  log and black box; the others keep nothing).

The three run trial by trial in turn, in this one process (``run_trial``), so all three run
the same code even while the working tree changes; each goes first in turn. The CPU time of
each trial (with its rerun) is measured too: on a shared machine it varies less than the wall
time. For each: the wall time per trial (mean of the rows' ``wall_time_s``, one ``run_job``;
and per trial including a failure's rerun), the bytes on disk per trial (everything under
``trials/``, and the black box alone), how many trials failed, black box entries and the
largest black box. The outcomes of the two ``all`` campaigns must be identical (the black box
must not change a run): the script says whether they are. Speeds are measured, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _cell_without_blackbox(folder: Path) -> Path:
    """A copy of the cell ``sim`` whose ``options.blackbox.enabled`` is false."""
    from pinsert.base import resources

    text = resources.find("cell", "sim").read_text()
    marker = "options:"
    at = text.index("\n" + marker) + 1
    end = text.index("\n", at)
    out = folder / "sim-no-blackbox.yaml"
    out.write_text(text[: end + 1] + "  blackbox: {enabled: false}\n" + text[end + 1:])
    return out


def _du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


def _summary(name: str, keep: str, rows: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    trials = out / "trials"
    boxes = [d / "blackbox" for d in trials.iterdir() if (d / "blackbox").is_dir()] if trials.exists() else []
    entries = sum(len((b / "index.jsonl").read_text().splitlines()) for b in boxes if (b / "index.jsonl").exists())
    walls = [float(r["wall_time_s"]) for r in rows if r.get("wall_time_s") not in ("", None)]
    box_bytes = [_du(b) for b in boxes]
    n = max(len(rows), 1)
    return {
        "campaign": name,
        "keep": keep,
        "trials": len(rows),
        "failed": sum(1 for r in rows if r["outcome"] != "inserted"),
        "wall_per_trial_s": sum(walls) / len(walls) if walls else None,
        "run_wall_per_trial_s": sum(float(r["bench_wall_s"]) for r in rows) / n,
        "cpu_per_trial_s": sum(float(r["bench_cpu_s"]) for r in rows) / n,
        "disk_per_trial_bytes": _du(trials) / n,
        "blackbox_per_trial_bytes": sum(box_bytes) / n,
        "blackbox_entries": entries,
        "largest_blackbox_bytes": max(box_bytes, default=0),
        "outcomes": [(r["index"], r["outcome"], r["cause"], r["cell_time_s"]) for r in rows],
    }


def _campaigns(n: int, seed: int, base: Path) -> list[dict[str, Any]]:
    """The three campaigns, trial by trial in turn, in this process (so all three run the same code)."""
    import time

    from pinsert.app.trials import make_specs, run_trial
    from pinsert.app.trials.variations import parse_vary
    from pinsert.base import resources

    off = _cell_without_blackbox(base)
    tree = resources.find("tree", "harness")  # one copy of the trees for all three: the same trials
    shutil.copytree(tree.parent, base / "trees", dirs_exist_ok=True)
    tree = base / "trees" / tree.name
    names = parse_vary(None)
    configs = [("all, on", "all", None, base / "all-on"), ("all, off", "all", off, base / "all-off"),
               ("failures, on", "failures", None, base / "failures-on")]
    specs = {name: make_specs(n, seed, names, out, cell=cell, tree=tree, keep=keep)
             for name, keep, cell, out in configs}
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name, *_ in configs}
    for i in range(n):
        turn = configs[i % 3:] + configs[:i % 3]  # each goes first in turn (the first run of a trial pays more)
        for name, *_ in turn:
            t0, c0 = time.perf_counter(), time.process_time()
            row = run_trial(specs[name][i])
            row["bench_wall_s"] = time.perf_counter() - t0  # with a failure's rerun under --keep failures
            row["bench_cpu_s"] = time.process_time() - c0
            rows[name].append(row)
            print(f"trial {i} {name}: {row['outcome']} {row['cause'][:80]}", file=sys.stderr)
    return [_summary(name, keep, rows[name], out) for name, keep, _, out in configs]


def main(argv: list[str] | None = None) -> int:
    """Run the three campaigns; print the table (or JSON)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_blackbox", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="trials per campaign (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--keep-dir", metavar="DIR", help="run in DIR and leave it (default: a temporary folder)")
    args = ap.parse_args(argv)
    base = Path(args.keep_dir) if args.keep_dir else Path(tempfile.mkdtemp(prefix="bench_blackbox_"))
    base.mkdir(parents=True, exist_ok=True)
    try:
        results = _campaigns(args.n, args.seed, base)
    finally:
        if not args.keep_dir:
            shutil.rmtree(base, ignore_errors=True)
    same = results[0]["outcomes"] == results[1]["outcomes"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if args.json:
        print(json.dumps({"n": args.n, "seed": args.seed, "load_avg_1min_at_end": load,
                          "same_outcomes_on_and_off": same, "campaigns": results}, indent=1))
        return 0
    print(f"{args.n} trials a campaign, seed {args.seed}, in one process; load average {load}")
    head = ("campaign", "failed", "wall s/trial (run_job)", "wall s/trial (with rerun)", "CPU s/trial", "disk KB/trial",
            "black box KB/trial", "entries", "largest box KB")
    print(" | ".join(head))
    for r in results:
        print(" | ".join([
            r["campaign"], f"{r['failed']}/{r['trials']}", f"{r['wall_per_trial_s']:.2f}",
            f"{r['run_wall_per_trial_s']:.2f}", f"{r['cpu_per_trial_s']:.2f}", f"{r['disk_per_trial_bytes'] / 1e3:.1f}",
            f"{r['blackbox_per_trial_bytes'] / 1e3:.1f}", str(r["blackbox_entries"]),
            f"{r['largest_blackbox_bytes'] / 1e3:.1f}",
        ]))
    print(f"outcomes identical with the black box on and off (keep all): {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
