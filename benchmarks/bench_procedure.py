"""The procedure on the simulated cell: servo step compute, cycle time vs the motion bound, job wall time.

    python -m benchmarks.bench_procedure [--job configs/jobs/demo.yaml] [--full13] [--json]

3. One servo step's compute: the real servo skills (descend_to_strip, advance_to_strip,
   sidestep_to_hole) ticking on the simulated cell. Each tick of a servo skill is timed, and
   split into the simulator's rendering (the camera renders a frame lazily when a skill asks
   for it: that is the simulator's cost, not the cell's), the rest of the frame grab, the
   vision calls, the motion commands and the skill's own logic. A *servo step* is a tick that
   received a new frame. Goal: compute without rendering under 1 ms. Times are CPU time of
   the process (``time.process_time``), so that other work on a shared machine counts less.
4. Cycle time per pin (cell seconds, from the journal's wire start to its end) against the
   motion lower bound: every axis's actual path during the wire (HAL positions sampled every
   tick), split at each reversal of direction into single moves, each move timed at the
   axis's top speed and acceleration (trapezoid), moves of different axes that overlapped in
   time run together (the longest counts), all else in sequence. No servo slow-downs, no
   waiting for frames, no gripper or feeder time. Goal: ratio <= 1.3.
5. Wall time of the 13-wire job (``configs/jobs/full13.yaml``) and the frames the simulator
   rendered per wall second (``--full13``).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SERVO_SKILLS = ("DescendToStrip", "AdvanceToStrip", "SidestepToHole")


class _Timer:
    """Accumulates wall time of wrapped calls while a servo tick is open."""

    def __init__(self) -> None:
        self.open = False
        self.acc: dict[str, float] = {}

    def wrap(self, key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*a: Any, **k: Any) -> Any:
            if not self.open:
                return fn(*a, **k)
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.acc[key] = self.acc.get(key, 0.0) + time.process_time() - t0

        return wrapped


def _patch(timer: _Timer, steps: list[dict[str, float]]) -> Callable[[], None]:
    """Instrument the servo skills, the renderer, the camera, vision and motion commands."""
    from pinsert.hal.sim import devices, render
    from pinsert.perception import vision
    from pinsert.skills import procedure, support

    undo: list[tuple[Any, str, Any]] = []

    def patch(obj: Any, name: str, new: Any) -> None:
        undo.append((obj, name, getattr(obj, name)))
        setattr(obj, name, new)

    patch(render.Renderer, "render", timer.wrap("render", render.Renderer.render))
    patch(devices.SimCamera, "latest", timer.wrap("grab", devices.SimCamera.latest))
    for fn in ("find_pin", "measure_strip"):
        patch(vision, fn, timer.wrap("vision", getattr(vision, fn)))
    for fn in ("move_to", "jog", "stop_all"):
        patch(support.MotionOwner, fn, timer.wrap("command", getattr(support.MotionOwner, fn)))

    for cls_name in SERVO_SKILLS:
        cls = getattr(procedure, cls_name)
        orig = cls.step

        def timed_step(self: Any, _orig: Any = orig, _name: str = cls_name) -> Any:
            timer.open, timer.acc = True, {}
            frames0 = self.servo.frames
            t0 = time.process_time()
            try:
                return _orig(self)
            finally:
                total = time.process_time() - t0
                timer.open = False
                if self.servo.frames > frames0:
                    acc = timer.acc
                    render_s = acc.get("render", 0.0)
                    steps.append({
                        "skill": _name,  # type: ignore[dict-item]
                        "total": total,
                        "render": render_s,
                        "grab": acc.get("grab", 0.0) - render_s,
                        "vision": acc.get("vision", 0.0),
                        "command": acc.get("command", 0.0),
                    })

        patch(cls, "step", timed_step)

    def restore() -> None:
        for obj, name, old in reversed(undo):
            setattr(obj, name, old)

    return restore


# -- motion lower bound ----------------------------------------------------------------------


def trapezoid_time(distance: float, vmax: float, accel: float) -> float:
    """Shortest time to move ``distance`` from rest to rest at top speed ``vmax`` and ``accel``."""
    d = abs(distance)
    if d <= 0:
        return 0.0
    if d >= vmax * vmax / accel:
        return d / vmax + vmax / accel
    return 2.0 * math.sqrt(d / accel)


def axis_moves(ts: list[float], xs: list[float], eps: float = 1e-4) -> list[tuple[float, float, float]]:
    """Split one axis's sampled path into single-direction moves: ``(t_start, t_end, distance)``."""
    moves: list[tuple[float, float, float]] = []
    start_i: int | None = None
    direction = 0
    anchor = xs[0] if xs else 0.0
    for i in range(1, len(xs)):
        dx = xs[i] - xs[i - 1]
        if abs(dx) < eps * 0.01:
            continue
        s = 1 if dx > 0 else -1
        if start_i is None:
            start_i, direction, anchor = i - 1, s, xs[i - 1]
        elif s != direction:
            moves.append((ts[start_i], ts[i - 1], xs[i - 1] - anchor))
            start_i, direction, anchor = i - 1, s, xs[i - 1]
    if start_i is not None:
        # the last move ends where the axis last changed
        last = max(j for j in range(len(xs)) if j == 0 or abs(xs[j] - xs[j - 1]) >= eps * 0.01)
        moves.append((ts[start_i], ts[last], xs[last] - anchor))
    return [m for m in moves if abs(m[2]) >= eps]


def motion_bound(samples: dict[str, list[float]], ts: list[float], limits: dict[str, tuple[float, float]]) -> float:
    """The motion lower bound of a sampled path (see the module docstring)."""
    moves = []  # (start, end, axis, time at top speed)
    for name, xs in samples.items():
        vmax, accel = limits[name]
        for t0, t1, d in axis_moves(ts, xs):
            moves.append((t0, t1, name, trapezoid_time(d, vmax, accel)))
    moves.sort()
    total = 0.0
    cluster: list[tuple[float, float, str, float]] = []
    end = -math.inf

    def close() -> float:
        per_axis: dict[str, float] = {}
        for _, _, name, t in cluster:
            per_axis[name] = per_axis.get(name, 0.0) + t
        return max(per_axis.values()) if per_axis else 0.0

    for m in moves:
        if cluster and m[0] > end:
            total += close()
            cluster = []
        cluster.append(m)
        end = max(end, m[1]) if len(cluster) > 1 else m[1]
    total += close()
    return total


def _axis_limits(cell_file: Path) -> dict[str, tuple[float, float]]:
    """Top speed and acceleration of each axis from the cell config (defaults as the simulator's)."""
    from pinsert.base import yamlio

    d = yamlio.load_mapping(cell_file)
    sim = d.get("backends", {}).get("sim", {})
    defaults = {"robot.x": (200.0, 2000.0), "robot.y": (50.0, 2000.0), "robot.z": (200.0, 2000.0),
                "wrist.x": (20.0, 500.0), "wrist.z": (20.0, 500.0), "platform": (180.0, 3600.0)}
    out = {}
    for name, (v, a) in defaults.items():
        sec = sim
        for part in name.split("."):
            sec = sec.get(part, {}) if isinstance(sec, dict) else {}
        out[name] = (float(sec.get("max_speed", v)), float(sec.get("accel", a)))
    return out


def _running_leaf(root: Any) -> str:
    """The name of the deepest running behaviour (the skill that has the cell)."""
    node = root
    while True:
        kids = [c for c in getattr(node, "children", None) or [] if c.status.value == "RUNNING"]
        if not kids:
            decorated = getattr(node, "decorated", None)
            if decorated is not None and decorated.status.value == "RUNNING":
                node = decorated
                continue
            return str(node.name)
        node = kids[0]


def _find_journal(root: Any) -> Any:
    for node in root.iterate():
        j = getattr(node, "journal", None)
        if j is not None:
            return j
    return None


def run_instrumented(job: Path, seed: int, cell_file: Path) -> dict[str, Any]:
    """Run a job with the servo instrumented and the axes sampled; return figures 3 and 4."""
    import py_trees

    from pinsert.app.jobs import run_job

    timer = _Timer()
    steps: list[dict[str, float]] = []
    restore = _patch(timer, steps)
    ts: list[float] = []
    samples: dict[str, list[float]] = {k: [] for k in
                                       ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")}
    state: dict[str, Any] = {"journal": None}
    running: list[str] = []

    def observe(runner: Any) -> None:
        c = runner.cell
        p = c.robot.position()
        ts.append(c.clock.now())
        samples["robot.x"].append(p.x)
        samples["robot.y"].append(p.y)
        samples["robot.z"].append(p.z)
        samples["wrist.x"].append(c.wrist.x.position())
        samples["wrist.z"].append(c.wrist.z.position())
        samples["platform"].append(c.platform.axis.position())
        running.append(_running_leaf(runner.root))
        if state["journal"] is None:
            state["journal"] = _find_journal(runner.root)

    py_trees.blackboard.Blackboard.clear()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_job(job, cell_file, seed, tmp, progress=False, ticklog=False, post_tick=[observe])
            wall = time.perf_counter() - t0
    finally:
        restore()
    journal = state["journal"]
    limits = _axis_limits(cell_file)
    wires = []
    for entry in journal.wires if journal is not None else []:
        if not entry.inserted or entry.finished_at is None:
            continue
        i0 = next(i for i, t in enumerate(ts) if t >= entry.started_at)
        i1 = max(i for i, t in enumerate(ts) if t <= entry.finished_at)
        window = {k: v[i0:i1 + 1] for k, v in samples.items()}
        bound = motion_bound(window, ts[i0:i1 + 1], limits)
        cycle = entry.finished_at - entry.started_at
        per_skill: dict[str, float] = {}
        for i in range(i0, i1):
            per_skill[running[i]] = per_skill.get(running[i], 0.0) + ts[i + 1] - ts[i]
        top = dict(sorted(((k, round(v, 3)) for k, v in per_skill.items()), key=lambda kv: -kv[1])[:8])
        wires.append({"hole": entry.hole, "cycle_s": cycle, "motion_bound_s": bound,
                      "ratio": cycle / bound if bound > 0 else None, "time_by_skill_s": top})

    def us(key: str, rows: list[dict[str, float]]) -> float | None:
        vals = [r[key] for r in rows]
        return statistics.median(vals) * 1e6 if vals else None

    compute = [r["total"] - r["render"] for r in steps]
    by_skill = {}
    for name in SERVO_SKILLS:
        rows = [r for r in steps if r["skill"] == name]
        if rows:
            by_skill[name] = {"steps": len(rows), "compute_us_median": statistics.median(
                r["total"] - r["render"] for r in rows) * 1e6}
    rendered = [r["render"] for r in steps if r["render"] > 0]
    ratios = [w["ratio"] for w in wires if w["ratio"] is not None]
    return {
        "job": str(job),
        "seed": seed,
        "inserted": res["summary"]["inserted"],
        "total": res["summary"]["total"],
        "wall_s_instrumented": wall,
        "servo_step": {
            "steps": len(steps),
            "compute_us_median": statistics.median(compute) * 1e6 if compute else None,
            "compute_us_p95": sorted(compute)[int(0.95 * (len(compute) - 1))] * 1e6 if compute else None,
            "skill_logic_us_median": statistics.median(
                r["total"] - r["render"] - r["grab"] - r["vision"] - r["command"] for r in steps) * 1e6
            if steps else None,
            "grab_us_median": us("grab", steps),
            "vision_us_median": us("vision", steps),
            "command_us_median": us("command", steps),
            "sim_render_us_median": statistics.median(rendered) * 1e6 if rendered else None,
            "by_skill": by_skill,
            "goal_us": 1000.0,
        },
        "cycle": {
            "time_by_skill_s": _merge([w["time_by_skill_s"] for w in wires]),
            "wires": wires,
            "cycle_s_median": statistics.median(w["cycle_s"] for w in wires) if wires else None,
            "motion_bound_s_median": statistics.median(w["motion_bound_s"] for w in wires) if wires else None,
            "ratio_median": statistics.median(ratios) if ratios else None,
            "goal_ratio": 1.3,
        },
    }


def _merge(tables: list[dict[str, float]]) -> dict[str, float]:
    """Median seconds per skill over wires (a skill absent from a wire counts 0)."""
    keys = {k for t in tables for k in t}
    med = {k: statistics.median(t.get(k, 0.0) for t in tables) for k in keys}
    return dict(sorted(((k, round(v, 3)) for k, v in med.items()), key=lambda kv: -kv[1]))


def run_full13(seed: int, cell_file: Path) -> dict[str, Any]:
    """Wall time of the 13-wire job and the simulator's rendered frames per wall second."""
    import py_trees

    from pinsert.app.jobs import run_job
    from pinsert.hal.sim import devices

    cam = devices.SimCamera
    count = {"renders": 0}
    orig = cam._frame

    def frame(self: Any, k: int) -> Any:
        before = self.renders
        out = orig(self, k)
        count["renders"] += self.renders - before
        return out

    cam._frame = frame
    py_trees.blackboard.Blackboard.clear()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            cpu0 = time.process_time()
            res = run_job(ROOT / "configs" / "jobs" / "full13.yaml", cell_file, seed, tmp, progress=False)
            wall = time.perf_counter() - t0
            cpu = time.process_time() - cpu0
    finally:
        cam._frame = orig
    s = res["summary"]
    return {
        "seed": seed,
        "inserted": s["inserted"],
        "total": s["total"],
        "wall_s": wall,
        "cpu_s": cpu,
        "cell_s": s["cell_time_s"],
        "realtime_factor": s["cell_time_s"] / wall,
        "frames_rendered": count["renders"],
        "frames_rendered_per_wall_s": count["renders"] / wall,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_procedure", description=__doc__.splitlines()[0])
    ap.add_argument("--job", type=Path, default=ROOT / "configs" / "jobs" / "demo.yaml")
    ap.add_argument("--cell", type=Path, default=ROOT / "configs" / "cells" / "sim.yaml")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--full13", action="store_true", help="also run the 13-wire job (figure 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = {"procedure": run_instrumented(args.job, args.seed, args.cell)}
    if args.full13:
        out["full13"] = run_full13(args.seed, args.cell)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
