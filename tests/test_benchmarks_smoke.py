"""`python -m benchmarks --quick --json` runs every figure and prints them in the documented shape.

Only the shape is checked: speeds are measured and reported (BENCHMARKS.md), never asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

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
