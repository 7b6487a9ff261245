"""The black box's cost in a campaign of trials: disk and time per trial, with it on and off.

    python -m benchmarks.bench_blackbox [--n N] [--seed S] [--workers K] [--json]

Three campaigns of the same ``N`` trials (same seed, so the same trials), side by side:

* ``all, on``: ``--keep all`` (every trial keeps its tick log, frames and black box);
* ``all, off``: ``--keep all`` on a copy of the cell config with ``options.blackbox.enabled:
  false``;
* ``failures, on``: the default ``--keep failures`` (a failed trial runs again with its tick
  log and black box; the others keep nothing).

For each: the wall time per trial (mean of ``trials.csv``'s ``wall_time_s``, and the
campaign's wall time over N), the bytes on disk per trial (everything under ``trials/``, and
the black box alone), how many trials failed, black box entries and the largest black box.
The outcomes of the two ``all`` campaigns must be identical (the black box must not change a
run): the script says whether they are. Speeds are measured, never asserted.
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


def _campaign(name: str, n: int, seed: int, workers: int, keep: str, cell: Path | None, out: Path,
              tree: Path) -> dict[str, Any]:
    import csv

    from pinsert.app.trials import run_trials

    summary = run_trials(n, seed, workers=workers, out_dir=out, progress=False, plots=False, keep=keep, cell=cell,
                         tree=tree)
    rows = list(csv.DictReader((out / "trials.csv").open()))
    trials = out / "trials"
    boxes = [d / "blackbox" for d in trials.iterdir() if (d / "blackbox").is_dir()] if trials.exists() else []
    entries = sum(len((b / "index.jsonl").read_text().splitlines()) for b in boxes if (b / "index.jsonl").exists())
    walls = [float(r["wall_time_s"]) for r in rows if r.get("wall_time_s")]
    box_bytes = [_du(b) for b in boxes]
    return {
        "campaign": name,
        "keep": keep,
        "trials": len(rows),
        "failed": sum(1 for r in rows if r["outcome"] != "inserted"),
        "wall_per_trial_s": sum(walls) / len(walls) if walls else None,
        "campaign_wall_per_trial_s": float(summary["wall_time_s"]) / max(len(rows), 1),
        "disk_per_trial_bytes": _du(trials) / max(len(rows), 1),
        "blackbox_per_trial_bytes": sum(box_bytes) / max(len(rows), 1),
        "blackbox_entries": entries,
        "largest_blackbox_bytes": max(box_bytes, default=0),
        "outcomes": [(r["index"], r["outcome"], r["cause"]) for r in rows],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the three campaigns; print the table (or JSON)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_blackbox", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="trials per campaign (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--keep-dir", metavar="DIR", help="run in DIR and leave it (default: a temporary folder)")
    args = ap.parse_args(argv)
    base = Path(args.keep_dir) if args.keep_dir else Path(tempfile.mkdtemp(prefix="bench_blackbox_"))
    base.mkdir(parents=True, exist_ok=True)
    try:
        off = _cell_without_blackbox(base)
        from pinsert.base import resources

        tree = resources.find("tree", "harness")  # one copy of the trees for all three: the same trials
        shutil.copytree(tree.parent, base / "trees", dirs_exist_ok=True)
        tree = base / "trees" / tree.name
        results = [
            _campaign("all, on", args.n, args.seed, args.workers, "all", None, base / "all-on", tree),
            _campaign("all, off", args.n, args.seed, args.workers, "all", off, base / "all-off", tree),
            _campaign("failures, on", args.n, args.seed, args.workers, "failures", None, base / "failures-on", tree),
        ]
    finally:
        if not args.keep_dir:
            shutil.rmtree(base, ignore_errors=True)
    same = results[0]["outcomes"] == results[1]["outcomes"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if args.json:
        print(json.dumps({"n": args.n, "seed": args.seed, "workers": args.workers, "load_avg_1min_at_end": load,
                          "same_outcomes_on_and_off": same, "campaigns": results}, indent=1))
        return 0
    print(f"{args.n} trials a campaign, seed {args.seed}, {args.workers} worker(s); load average {load}")
    head = ("campaign", "failed", "wall s/trial", "campaign s/trial", "disk KB/trial", "black box KB/trial",
            "entries", "largest box KB")
    print(" | ".join(head))
    for r in results:
        print(" | ".join([
            r["campaign"], f"{r['failed']}/{r['trials']}", f"{r['wall_per_trial_s']:.2f}",
            f"{r['campaign_wall_per_trial_s']:.2f}", f"{r['disk_per_trial_bytes'] / 1e3:.1f}",
            f"{r['blackbox_per_trial_bytes'] / 1e3:.1f}", str(r["blackbox_entries"]),
            f"{r['largest_blackbox_bytes'] / 1e3:.1f}",
        ]))
    print(f"outcomes identical with the black box on and off (keep all): {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
