"""The benchmark suite of issue 7: every figure measured side by side in one run.

    python -m benchmarks [--json] [--quick] [--seed N]

1. tick cost: the real tree (``trees/insert_pin.yaml``) loaded from YAML vs the same
   structure built by hand in py_trees, and tick log on vs off (``bench_tree``); the same on
   a 49-node synthetic tree that keeps every branch ticking (``bench_core``);
2. vision per frame: strip test with centroid (us) and full hole analysis (ms), each against
   the frame period at 30 and 1,000 frames/s (``bench_vision``);
3. one servo step's compute on the simulated cell, without the simulator's rendering (reported
   beside it) (``bench_procedure``);
4. cycle time per pin in cell seconds vs the motion lower bound (``bench_procedure``);
5. wall time of the 13-wire job and the frames the simulator rendered per second
   (``bench_procedure --full13``; skipped with ``--quick``);
6. load and validate a 1,000-node tree (``bench_core``).

``--quick`` runs every figure but 5 on small counts (a smoke run: its numbers are rough).
Speeds are measured and reported, never asserted. See BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks import bench_core, bench_procedure, bench_tree, bench_vision

ROOT = Path(__file__).resolve().parents[1]


def _json_of(main: Callable[[list[str]], int], argv: list[str]) -> Any:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main([*argv, "--json"])
    return json.loads(buf.getvalue())


def machine() -> dict[str, Any]:
    """What the figures ran on."""
    cpu = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"nproc": os.cpu_count(), "cpu": cpu or platform.processor(), "python": platform.python_version(),
            "platform": platform.platform(), "load_avg_1min_at_start": load}


def _one_wire_job(tmp: Path) -> Path:
    job = tmp / "one_wire.yaml"
    job.write_text(
        "pinsert_job: 1\njob: one_wire\nconnector: circular13\n"
        f"tree: {json.dumps(str(ROOT / 'trees' / 'harness.yaml'))}\n"
        "pin: {type: silver_064, protrusion_mm: [10, 40]}\nwires:\n  - {wire: W1, hole: 1}\n"
    )
    return job


def run(quick: bool, seed: int) -> dict[str, Any]:
    """Measure every figure; return them as one dict."""
    t0 = time.perf_counter()
    out: dict[str, Any] = {"machine": machine(), "quick": quick}

    core = _json_of(bench_core.main, ["--ticks", "300", "--repeat", "1"] if quick else [])
    tree = bench_tree.measure(ticks=600 if quick else 4000, repeat=1 if quick else 3, seed=seed)
    out["1_tick"] = {
        "insert_pin": tree,
        "synthetic": {k: core[k] for k in ("tree_nodes", "tick_us_log_off", "tick_us_log_on", "ticklog_ratio",
                                           "tick_us_hand_built", "yaml_vs_hand_ratio",
                                           "yaml_vs_hand_ratio_median")},
        "goal_yaml_vs_hand": 1.1,
        "goal_ticklog": 1.2,
    }

    vis = _json_of(bench_vision.main, ["--repeat", "50" if quick else "2000"])
    strip_us = vis["measure_strip_tip_in"]["best_us"]
    holes_us = vis["analyse_backlit"]["best_us"]
    out["2_vision"] = {
        "strip_us": strip_us,
        "strip_us_median": vis["measure_strip_tip_in"]["median_us"],
        "strip_no_pin_us": vis["measure_strip_no_pin"]["best_us"],
        "holes_ms": holes_us / 1e3,
        "holes_ms_median": vis["analyse_backlit"]["median_us"] / 1e3,
        "find_pin_us": vis["find_pin"]["best_us"],
        "strip_fraction_of_period": {"30fps": strip_us / (1e6 / 30), "1000fps": strip_us / (1e6 / 1000)},
        "holes_fraction_of_period": {"30fps": holes_us / (1e6 / 30), "1000fps": holes_us / (1e6 / 1000)},
        "goals": {"strip_us": 50.0, "holes_ms": 5.0},
    }

    with tempfile.TemporaryDirectory() as tmp:
        job = _one_wire_job(Path(tmp)) if quick else ROOT / "configs" / "jobs" / "demo.yaml"
        proc = bench_procedure.run_instrumented(job, seed, ROOT / "configs" / "cells" / "sim.yaml")
    out["3_servo_step"] = proc["servo_step"]
    out["4_cycle"] = {**proc["cycle"], "job": Path(proc["job"]).name, "inserted": proc["inserted"],
                      "total": proc["total"]}
    out["5_full13"] = None if quick else bench_procedure.run_full13(seed, ROOT / "configs" / "cells" / "sim.yaml")
    out["6_big_tree"] = {"nodes": core["big_tree_nodes"], "validate_s": core["big_tree_validate_s"],
                         "load_s": core["big_tree_load_s"], "goal_s": 1.0}
    out["suite_wall_s"] = time.perf_counter() - t0
    return out


def _f(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def report(r: dict[str, Any]) -> str:
    """The figures as text, one line each, with their goals."""
    m = r["machine"]
    t, s = r["1_tick"]["insert_pin"], r["1_tick"]["synthetic"]
    v, st, c = r["2_vision"], r["3_servo_step"], r["4_cycle"]
    lines = [
        f"machine: {m['nproc']} x {m['cpu']}, Python {m['python']}, load {_f(m['load_avg_1min_at_start'], '.1f')}"
        + ("  (--quick: rough numbers)" if r["quick"] else ""),
        "1. tick cost",
        f"   insert_pin.yaml: YAML {t['tick_us_yaml']:.1f} us/tick, by hand {t['tick_us_hand_built']:.1f}: "
        f"{t['yaml_vs_hand_ratio']:.3f}x (goal <= 1.1x); tick log on {t['tick_us_yaml_log_on']:.1f}: "
        f"{t['ticklog_ratio']:.2f}x (goal <= 1.2x)",
        f"   {s['tree_nodes']}-node synthetic tree: YAML/hand {s['yaml_vs_hand_ratio']:.3f}x, "
        f"tick log {s['ticklog_ratio']:.2f}x",
        "2. vision per frame",
        f"   strip test with centroid {v['strip_us']:.1f} us (goal <= 50): "
        f"{100 * v['strip_fraction_of_period']['30fps']:.3f} % "
        f"of a 30 fps period, {100 * v['strip_fraction_of_period']['1000fps']:.1f} % at 1,000 fps",
        f"   hole analysis {v['holes_ms']:.2f} ms (goal <= 5): {100 * v['holes_fraction_of_period']['30fps']:.1f} % "
        f"of a 30 fps period, {100 * v['holes_fraction_of_period']['1000fps']:.0f} % at 1,000 fps",
        "3. servo step compute (tick + grab + vision + command, no rendering)",
        f"   median {_f(st['compute_us_median'], '.0f')} us, p95 {_f(st['compute_us_p95'], '.0f')} us over "
        f"{st['steps']} steps (goal < 1000); vision {_f(st['vision_us_median'], '.0f')}, grab "
        f"{_f(st['grab_us_median'], '.0f')}, skill {_f(st['skill_logic_us_median'], '.0f')}; simulator render "
        f"{_f(st['sim_render_us_median'], '.0f')} us/frame",
        "   by skill: " + ", ".join(f"{k} {b['compute_us_median']:.0f} us ({b['steps']})"
                                    for k, b in st["by_skill"].items()),
        "4. cycle time per pin",
        f"   {_f(c['cycle_s_median'], '.2f')} s vs motion bound {_f(c['motion_bound_s_median'], '.2f')} s: "
        f"{_f(c['ratio_median'], '.2f')}x (goal <= 1.3x); {c['inserted']}/{c['total']} inserted ({c['job']})",
        "   time by skill (median s per pin): " + ", ".join(f"{k} {x:.2f}" for k, x in
                                                       list(c["time_by_skill_s"].items())[:6]),
    ]
    f13 = r["5_full13"]
    if f13 is None:
        lines.append("5. 13-wire job: skipped (--quick)")
    else:
        lines.append(f"5. 13-wire job: {f13['wall_s']:.1f} s wall ({f13['cell_s']:.1f} s cell, "
                     f"{f13['realtime_factor']:.1f}x real time), {f13['inserted']}/{f13['total']} inserted; "
                     f"{f13['frames_rendered']} frames rendered, {f13['frames_rendered_per_wall_s']:.0f}/s")
    b = r["6_big_tree"]
    lines.append(f"6. {b['nodes']}-node tree: validate {b['validate_s'] * 1e3:.0f} ms, load {b['load_s'] * 1e3:.0f} ms "
                 "(goal < 1000 ms)")
    lines.append(f"suite: {r['suite_wall_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--quick", action="store_true", help="small counts, no 13-wire job (a smoke run)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the simulated runs (default 1)")
    args = ap.parse_args(argv)
    r = run(args.quick, args.seed)
    print(json.dumps(r, indent=2) if args.json else report(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
