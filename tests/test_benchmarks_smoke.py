"""`python -m benchmarks --quick --json` runs every figure and prints them in the documented shape.

Only the shape is checked: speeds are measured and reported (BENCHMARKS.md), never asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the benchmarks run whole insertions (pytest -m "not slow" leaves them out)

ROOT = Path(__file__).resolve().parents[1]


def test_quick_suite_prints_every_figure_as_json() -> None:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout)
    assert set(r) >= {"machine", "1_tick", "2_vision", "3_servo_step", "4_cycle", "5_full13", "6_big_tree"}
    assert set(r["machine"]) >= {"nproc", "cpu", "python"}
    tick = r["1_tick"]["insert_pin"]
    for key in ("tick_us_yaml", "tick_us_yaml_log_on", "tick_us_hand_built", "yaml_vs_hand_ratio", "ticklog_ratio"):
        assert tick[key] > 0, key
    assert r["1_tick"]["synthetic"]["yaml_vs_hand_ratio"] > 0
    v = r["2_vision"]
    assert v["strip_us"] > 0 and v["holes_ms"] > 0
    assert set(v["strip_fraction_of_period"]) == set(v["holes_fraction_of_period"]) == {"30fps", "1000fps"}
    s = r["3_servo_step"]
    assert s["steps"] > 0 and s["compute_us_median"] > 0 and s["sim_render_us_median"] > 0
    assert set(s["by_skill"]) == {"DescendToStrip", "AdvanceToStrip", "SidestepToHole"}
    c = r["4_cycle"]
    assert c["inserted"] == 1 and c["wires"][0]["motion_bound_s"] > 0
    assert c["cycle_s_median"] > c["motion_bound_s_median"]  # a bound below the actual time
    assert r["5_full13"] is None  # --quick skips the 13-wire job
    assert r["6_big_tree"]["nodes"] >= 1000 and r["6_big_tree"]["load_s"] > 0


def test_motion_bound_times_each_move_at_top_speed() -> None:
    sys.path.insert(0, str(ROOT))
    from benchmarks.bench_procedure import axis_moves, motion_bound, trapezoid_time

    # 100 mm at 200 mm/s, 2000 mm/s^2: 0.5 s cruising + 0.1 s accelerating and braking
    assert trapezoid_time(100.0, 200.0, 2000.0) == 0.6
    assert abs(trapezoid_time(10.0, 200.0, 2000.0) - 2 * (10.0 / 2000.0) ** 0.5) < 1e-12  # never at top speed
    # a slow, hesitant path out and back: two moves, whatever the pauses on the way
    ts = [i * 0.01 for i in range(9)]
    xs = [0.0, 10.0, 10.0, 30.0, 60.0, 60.0, 40.0, 20.0, 20.0]
    moves = axis_moves(ts, xs)
    assert [round(m[2], 6) for m in moves] == [60.0, -40.0]
    limits = {"a": (200.0, 2000.0), "b": (20.0, 500.0)}
    alone = motion_bound({"a": xs}, ts, limits)
    assert abs(alone - (trapezoid_time(60, 200, 2000) + trapezoid_time(40, 200, 2000))) < 1e-12
    # a second axis moving at the same time costs nothing more unless it is the slower one
    ys = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]
    both = motion_bound({"a": xs, "b": ys}, ts, limits)
    assert abs(both - alone) < 1e-12


def test_trace_trial_splits_a_trial_with_the_truth(tmp_path: Path) -> None:
    """benchmarks.trace_trial reports each servo's end and the reference against the truth."""
    from benchmarks.trace_trial import trace
    from pinsert.app import trials

    spec = trials.make_specs(2, 2026, (), tmp_path, only=[1])[0]
    r = trace(spec)
    assert r["inserted"] and r["lateral_error_mm"] is not None
    # strip 1 twice: check_bend measures the pin there, then strip 1 is servoed again with the tip aimed
    assert [s["skill"] for s in r["servos"]] == ["DescendToStrip", "DescendToStrip", "AdvanceToStrip",
                                                 "SidestepToHole"]
    side = r["servos"][-1]
    assert abs(side["dx_mm"]) < 0.1 and abs(side["dz_mm"]) < 0.1
    assert r["reference"]["true_down_gain"] > 0
    # both strips read the same point of the pin (within a fraction of a pixel)
    d1, d2 = (s["reading"] - s["true_row"] for s in r["servos"][1:3])
    assert abs(d1 - d2) < 0.3
