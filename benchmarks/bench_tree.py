"""Tick cost of the real procedure tree, ``trees/insert_pin.yaml``, on the simulated cell.

    python -m benchmarks.bench_tree [--ticks 4000] [--repeat 3] [--json]

The same tree three ways, each run from the same seed for the same ticks (placing the
connector, locating the holes, the LED touch: every kind of node is ticked):

- loaded from YAML (``pinsert.bt.loader.load_tree``), tick log off;
- loaded from YAML, tick log on;
- built by hand in py_trees: fresh ``Sequence``/``Selector``/``Retry`` objects in the same
  structure, holding the same skill objects (the leaves' ports are set up as the loader set
  them: a hand-written tree would call ``setup_ports`` alike).

A tick's cost is the runner's loop time minus the simulated cell's time step (physics) and
minus the simulator's rendering (the camera renders lazily, inside a skill's tick): what is
left is the tree, the skills and the HAL calls. CPU time of the process
(``time.process_time``); best of ``--repeat``, interleaved.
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

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / "trees" / "insert_pin.yaml"
CELL = ROOT / "configs" / "cells" / "sim.yaml"


def hand_clone(node: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    """The same structure made of fresh py_trees composites and decorators around the same leaves."""
    if isinstance(node, py_trees.decorators.Retry):
        return py_trees.decorators.Retry(name=node.name, child=hand_clone(node.decorated),
                                         num_failures=node.num_failures)
    if isinstance(node, py_trees.decorators.Decorator):
        raise TypeError(f"no hand-built equivalent for decorator {type(node).__name__}")
    if isinstance(node, py_trees.composites.Composite):
        kids = [hand_clone(c) for c in list(node.children)]
        for c in kids:
            c.parent = None
        if isinstance(node, py_trees.composites.Sequence):
            return py_trees.composites.Sequence(name=node.name, memory=node.memory, children=kids)
        if isinstance(node, py_trees.composites.Selector):
            return py_trees.composites.Selector(name=node.name, memory=node.memory, children=kids)
        raise TypeError(f"no hand-built equivalent for composite {type(node).__name__}")
    node.parent = None
    return node


def per_tick(variant: str, ticks: int, seed: int) -> dict[str, float]:
    """Run one variant; return its per-tick costs in microseconds."""
    from pinsert.bt.loader import load_tree
    from pinsert.bt.runner import Runner
    from pinsert.bt.ticklog import TickLog
    from pinsert.hal.cellconfig import open_cell
    from pinsert.hal.sim import render

    py_trees.blackboard.Blackboard.clear()
    tree = load_tree(TREE)
    root = hand_clone(tree.root) if variant == "hand" else tree.root
    acc = {"render": 0.0, "advance": 0.0}
    orig_render = render.Renderer.render

    def timed_render(self: Any, *a: Any, **k: Any) -> Any:
        t0 = time.process_time()
        try:
            return orig_render(self, *a, **k)
        finally:
            acc["render"] += time.process_time() - t0

    render.Renderer.render = timed_render  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as tmp, open_cell(CELL, seed=seed) as cell:
            clock = cell.clock
            orig_wait = clock.wait_until

            def wait_until(t: float) -> None:
                t0 = time.process_time()
                orig_wait(t)
                acc["advance"] += time.process_time() - t0

            clock.wait_until = wait_until  # type: ignore[method-assign]
            tl = TickLog(Path(tmp) / "ticks.jsonl", nodes=tree.nodes) if variant == "log" else None
            runner = Runner(root, clock, 1000.0, cell=cell, max_ticks=ticks, ticklog=tl, own_cell=False)
            t0 = time.process_time()
            result = runner.run()
            total = time.process_time() - t0
            if tl is not None:
                tl.close()
    finally:
        render.Renderer.render = orig_render  # type: ignore[method-assign]
    n = max(result.ticks, 1)
    return {
        "ticks": result.ticks,
        "tick_us": (total - acc["advance"] - acc["render"]) / n * 1e6,
        "sim_step_us": acc["advance"] / n * 1e6,
        "render_us": acc["render"] / n * 1e6,
    }


def measure(ticks: int = 4000, repeat: int = 3, seed: int = 1) -> dict[str, Any]:
    """The figures of this benchmark (see the module docstring)."""
    runs: dict[str, list[dict[str, float]]] = {"yaml": [], "log": [], "hand": []}
    for _ in range(repeat):
        for variant in runs:
            runs[variant].append(per_tick(variant, ticks, seed))
    best = {v: min(r["tick_us"] for r in rs) for v, rs in runs.items()}
    med = {v: statistics.median(r["tick_us"] for r in rs) for v, rs in runs.items()}
    return {
        "tree": str(TREE.relative_to(ROOT)),
        "ticks": runs["yaml"][0]["ticks"],
        "repeat": repeat,
        "tick_us_yaml": best["yaml"],
        "tick_us_yaml_log_on": best["log"],
        "tick_us_hand_built": best["hand"],
        "yaml_vs_hand_ratio": best["yaml"] / best["hand"],
        "yaml_vs_hand_ratio_median": med["yaml"] / med["hand"],
        "ticklog_ratio": best["log"] / best["yaml"],
        "ticklog_ratio_median": med["log"] / med["yaml"],
        "sim_step_us": min(r["sim_step_us"] for r in runs["yaml"]),
        "sim_render_us_per_tick": min(r["render_us"] for r in runs["yaml"]),
        "goal_yaml_vs_hand": 1.1,
        "goal_ticklog": 1.2,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_tree", description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = measure(args.ticks, args.repeat, args.seed)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{out['tree']}, {out['ticks']} ticks on the simulated cell, best of {out['repeat']}:")
        print(f"  YAML, log off   {out['tick_us_yaml']:8.1f} us/tick")
        print(f"  YAML, log on    {out['tick_us_yaml_log_on']:8.1f} us/tick  ratio {out['ticklog_ratio']:.2f}x "
              "(goal <= 1.2x)")
        print(f"  built by hand   {out['tick_us_hand_built']:8.1f} us/tick  YAML/hand {out['yaml_vs_hand_ratio']:.3f}x "
              "(goal <= 1.1x)")
        print(f"  (simulator: step {out['sim_step_us']:.1f} us/tick, rendering {out['sim_render_us_per_tick']:.1f} "
              "us/tick, not counted)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
