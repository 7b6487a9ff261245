"""Core framework costs, measured side by side in one run.

    python -m benchmarks.bench_core [--ticks N] [--json]

1. Tick log: CPU time per tick of a ~50-node tree with the tick log on and off.
2. Loader: the same tree loaded from YAML and built by hand in py_trees, ticked by the same
   runner (goal: YAML <= 1.1x hand-built).
3. Load and validate time of a 1,000-node tree (goal: < 1 s).

Speeds are measured and reported here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import py_trees

from pinsert.base.clock import SimClock
from pinsert.bt.loader import load_tree, validate
from pinsert.bt.runner import Runner
from pinsert.bt.ticklog import TickLog
from pinsert.skills.common import CheckValue, Count, SetValue, Wait

BRANCHES = 12


def tree_yaml(branches: int = BRANCHES) -> str:
    """A tree of 1 + 4 * branches nodes that keeps most of them ticking every tick."""
    lines = [
        "pinsert_tree: 1",
        "root:",
        "  sequence:",
        '    - {skill: set_value, name: Arm, ports: {value: true, out: "{armed}"}}',
        "    - parallel:",
    ]
    for i in range(branches):
        lines += [
            "        - reactive_sequence:",
            f'            - {{skill: check_value, name: Ok{i}, ports: {{value: "{{armed}}", expected: true}}}}',
            f'            - {{skill: count, name: Count{i}, ports: {{count: "{{c{i}}}"}}}}',
            f"            - {{skill: wait, name: Wait{i}, params: {{seconds: 1000.0}}}}",
        ]
    return "\n".join(lines) + "\n"


def hand_built(branches: int = BRANCHES) -> py_trees.behaviour.Behaviour:
    """The same structure as :func:`tree_yaml`, written directly with py_trees and the skills."""
    arm = SetValue(name="Arm")
    py_trees.blackboard.Blackboard.set("/_hand/const", True)
    arm.setup_ports({"value": "/_hand/const", "out": "/hand_armed"}, "/")
    kids = []
    for i in range(branches):
        ok = CheckValue(name=f"Ok{i}")
        ok.setup_ports({"value": "/hand_armed", "expected": "/_hand/const"}, "/")
        count = Count(name=f"Count{i}")
        count.setup_ports({"count": f"/hand_c{i}"}, "/")
        wait = Wait(name=f"Wait{i}", seconds=1000.0)
        wait.setup_ports({}, "/")
        kids.append(py_trees.composites.Sequence(name="ReactiveSequence", memory=False, children=[ok, count, wait]))
    par = py_trees.composites.Parallel(
        name="Parallel", policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True), children=kids
    )
    return py_trees.composites.Sequence(name="Sequence", memory=True, children=[arm, par])


def per_tick(root: py_trees.behaviour.Behaviour, ticks: int, ticklog: TickLog | None = None) -> float:
    """CPU seconds per tick over ``ticks`` ticks (simulated clock at 1 kHz)."""
    runner = Runner(root, SimClock(), 1000.0, max_ticks=ticks, ticklog=ticklog)
    t0 = time.process_time()  # CPU time of this process: other work on the machine counts less
    result = runner.run()
    elapsed = time.process_time() - t0
    assert result.ticks == ticks, result
    return elapsed / ticks


def big_tree_yaml(instances: int = 40) -> str:
    """A ~1,000-node tree: a main sequence of 40 instances of a 26-node subtree (with remaps)."""
    lines = ["pinsert_tree: 1", "main: top", "subtrees:", "  top:", "    root:", "      sequence:"]
    for i in range(instances - 1):
        lines.append(f'        - {{subtree: unit, name: U{i}, remap: {{flag: "{{flag}}", out: "{{o{i}}}"}}}}')
    lines.append('        - {subtree: unit, name: Last, remap: {flag: "{flag}", out: "{last}"}}')
    lines += [
        "  unit:",
        "    ports: {flag: {type: any, direction: inout}, out: {type: int, direction: out}}",
        "    root:",
        "      sequence:",
        '        - {skill: set_value, ports: {value: true, out: "{flag}"}}',
        "        - retry: 2",
        "          child:",
        "            reactive_sequence:",
        '              - {skill: check_value, ports: {value: "{flag}", expected: true}}',
        '              - {skill: count, ports: {count: "{out}"}}',
        "        - fallback:",
    ]
    for _ in range(6):
        lines += [
            "            - timeout: 1.0",
            "              child:",
            "                sequence:",
            "                  - {skill: wait, params: {seconds: 0.001}}",
        ]
    lines += ['        - {skill: log_message, params: {message: "unit done"}}']
    return "\n".join(lines) + "\n"


def best(fn: Any, repeat: int) -> float:
    """The fastest of ``repeat`` runs of ``fn()`` (returns what it measures)."""
    return min(fn() for _ in range(repeat))


def main(argv: list[str] | None = None) -> int:
    """Measure and print the three costs."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_core", description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=3000, help="ticks per measurement (default 3000)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per figure; the best counts (default 5)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        tree_file = Path(tmp) / "fifty.yaml"
        tree_file.write_text(tree_yaml())
        node_count = load_tree(tree_file).node_count

        def yaml_tick(log: bool = False) -> float:
            py_trees.blackboard.Blackboard.clear()
            tree = load_tree(tree_file)
            tl = TickLog(Path(tmp) / "ticks.jsonl", nodes=tree.nodes) if log else None
            return per_tick(tree.root, args.ticks, tl)

        def hand_tick() -> float:
            py_trees.blackboard.Blackboard.clear()
            return per_tick(hand_built(), args.ticks)

        # interleave the variants so that drift of the machine affects them alike
        off, on, hand = [], [], []
        for _ in range(args.repeat):
            off.append(yaml_tick())
            on.append(yaml_tick(log=True))
            hand.append(hand_tick())
        log_bytes = (Path(tmp) / "ticks.jsonl").stat().st_size

        big = Path(tmp) / "big.yaml"
        big.write_text(big_tree_yaml())

        def timed(fn: Any) -> float:
            py_trees.blackboard.Blackboard.clear()
            t0 = time.perf_counter()
            fn()
            return time.perf_counter() - t0

        big_nodes = load_tree(big).node_count
        validate_s = best(lambda: timed(lambda: validate(big)), args.repeat)
        load_s = best(lambda: timed(lambda: load_tree(big)), args.repeat)

    figures = {
        "tree_nodes": node_count,
        "ticks": args.ticks,
        "tick_us_log_off": min(off) * 1e6,
        "tick_us_log_on": min(on) * 1e6,
        "ticklog_ratio": min(on) / min(off),
        "ticklog_bytes_per_tick": log_bytes / args.ticks,
        "tick_us_hand_built": min(hand) * 1e6,
        "yaml_vs_hand_ratio": min(off) / min(hand),
        "yaml_vs_hand_ratio_median": statistics.median(off) / statistics.median(hand),
        "big_tree_nodes": big_nodes,
        "big_tree_validate_s": validate_s,
        "big_tree_load_s": load_s,
    }
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print(f"{node_count}-node tree, {args.ticks} ticks a run, best of {args.repeat} (simulated clock, 1 kHz):")
    print(f"  tick log off          {figures['tick_us_log_off']:8.1f} us/tick")
    print(
        f"  tick log on           {figures['tick_us_log_on']:8.1f} us/tick   "
        f"ratio {figures['ticklog_ratio']:.2f}x, {figures['ticklog_bytes_per_tick']:.0f} bytes/tick"
    )
    print(
        f"  built by hand         {figures['tick_us_hand_built']:8.1f} us/tick   "
        f"YAML/hand {figures['yaml_vs_hand_ratio']:.3f}x (median {figures['yaml_vs_hand_ratio_median']:.3f}x; "
        "goal <= 1.1x)"
    )
    print(f"{big_nodes}-node tree: validate {validate_s * 1e3:.0f} ms, load {load_s * 1e3:.0f} ms (goal < 1000 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
