"""Rerun trials and split their error with the simulator's truth at the end of each servo.

    python -m benchmarks.trace_trial --seed 2026 --only 30,73,236 [--vary finish] [--frames DIR]

For each trial (the same one ``pinsert trials --seed S --only N`` runs), it prints where
the taught reference point lies against the face point under the LED (the LED's radius
taken as the cell config's 0.8 mm), at the end of ``descend_to_strip`` and
``advance_to_strip`` the servo's reading of the tip row
against the true tip's image row, and at the end of ``sidestep_to_hole`` the true tip minus
the hole in world ``xw`` and ``zw``. A fixed offset between reading and truth is harmless
when both strips show the same one (the procedure needs a fixed point of the pin); a
difference between them is a ``zw`` error at the hole.

With ``--frames DIR`` the raw camera frames each servo saw (its last 240) are written to
``DIR/trialN-K-Skill.npz`` with, per frame, the true tip's image and the servo's reading, to
run the vision on them again.

The truth comes from :mod:`pinsert.hal.sim.oracle`, which the skills cannot reach.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np
import py_trees

from pinsert.app import trials
from pinsert.app.jobs import run_job
from pinsert.app.trials.variations import trial_post_tick
from pinsert.hal.sim.oracle import oracle_for

SERVOS = ("DescendToStrip", "AdvanceToStrip", "SidestepToHole")


KEEP_FRAMES = 240
"""Frames kept per servo run with ``--frames`` (the last ones)."""


def _save_frames(frames_dir: Path, index: int, runs: list[tuple[str, list[dict[str, Any]]]]) -> None:
    """Write each servo run's frames, true tip images and readings (``--frames``)."""
    frames_dir.mkdir(parents=True, exist_ok=True)
    for k, (name, recs) in enumerate(runs):
        if not recs:
            continue
        np.savez_compressed(
            frames_dir / f"trial{index}-{k}-{name}.npz",
            images=np.stack([r["image"] for r in recs]),
            numbers=np.array([r["number"] for r in recs]),
            tip=np.array([r["tip"] for r in recs]),
            reading=np.array([np.nan if r["reading"] is None else r["reading"] for r in recs]),
        )


def trace(spec: trials.TrialSpec, frames_dir: Path | None = None) -> dict[str, Any]:
    """Run one trial; the truth at the end of each servo skill (and, with ``frames_dir``, its frames)."""
    job, sim = trials.prepare_trial(spec)
    ends: list[dict[str, Any]] = []
    taught: dict[str, Any] = {}
    last: dict[int, py_trees.common.Status] = {}
    runs: list[tuple[str, list[dict[str, Any]]]] = []
    current: dict[int, list[dict[str, Any]]] = {}

    def keep_frame(runner: Any, oracle: Any, node: Any, name: str) -> None:
        if frames_dir is None:
            return
        if last.get(id(node)) is not py_trees.common.Status.RUNNING or id(node) not in current:
            current[id(node)] = []
            runs.append((name, current[id(node)]))
        recs = current[id(node)]
        frame = runner.cell.camera.latest()
        if recs and recs[-1]["number"] == frame.number:
            return
        servo = getattr(node, "servo", None)
        recs.append({"image": frame.image.copy(), "number": frame.number, "tip": oracle.tip_image(),
                     "reading": None if servo is None else servo.last_value})
        del recs[:-KEEP_FRAMES]

    def probe(runner: Any) -> None:
        oracle = oracle_for(runner.cell)
        for node in runner.root.iterate():
            name = type(node).__name__
            if name in SERVOS and node.status is py_trees.common.Status.RUNNING:
                keep_frame(runner, oracle, node, name)
            if name == "LedTouch" and node.status is py_trees.common.Status.SUCCESS and "reference" not in taught:
                # The LED pin is back at the touch's xw, zw; the face's height is the holes'.
                ref = node.get_last_output("reference")
                led = np.array(oracle.tip_position())
                face_y = float(np.mean([p[1] for p in oracle.holes_world().values()]))
                cam = oracle.camera_model
                under = cam.project(np.array([[led[0], face_y, led[2]]]))[0]
                radius = 0.8
                down = (cam.project(np.array([[led[0], face_y, led[2]]]))[0][1]
                        - cam.project(np.array([[led[0], face_y + radius, led[2]]]))[0][1]) / radius
                taught["reference"] = {"row_minus_face_px": float(ref.image[1] - under[1]),
                                       "down_gain": ref.gains.down_px_per_mm, "true_down_gain": float(down)}
            if name not in SERVOS:
                continue
            status = node.status
            if status is py_trees.common.Status.SUCCESS and last.get(id(node)) is not status:
                tip_img = oracle.tip_image()
                rec: dict[str, Any] = {"skill": name, "reading": node.servo.last_value, "target": node.servo.target}
                if name == "SidestepToHole":
                    tip = np.array(oracle.tip_position())
                    hole = np.array(oracle.holes_world()[spec.hole])
                    rec.update(true_x=tip_img[0], dx_mm=float(tip[0] - hole[0]), dz_mm=float(tip[2] - hole[2]),
                               x_bias_px=getattr(node, "x_bias_px", float("nan")))
                else:
                    rec.update(true_row=tip_img[1])
                ends.append(rec)
            last[id(node)] = status

    py_trees.blackboard.Blackboard.clear()
    res = run_job(job, spec.cell, spec.seed, job.parent, progress=False, overrides={"sim": sim}, ticklog=False,
                  post_tick=[probe, *(trial_post_tick(spec) or [])])  # a bent pin, as the trial runs it
    wire = res["wires"][0]
    if frames_dir is not None:
        _save_frames(frames_dir, spec.index, runs)
    return {"index": spec.index, "hole": spec.hole, "values": spec.values, "inserted": wire["inserted"],
            "lateral_error_mm": wire["lateral_error_mm"], "servos": ends, **taught}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--only", required=True, help="comma-separated trial indices")
    ap.add_argument("--vary", default=None, help="as pinsert trials --vary (default: every variation)")
    ap.add_argument("--frames", type=Path, default=None, help="write each servo's raw frames here (npz)")
    args = ap.parse_args(argv)
    indices = [int(v) for v in args.only.split(",") if v.strip()]
    vary = trials.parse_vary(args.vary)
    with TemporaryDirectory() as tmp:
        for spec in trials.make_specs(max(indices) + 1, args.seed, vary, Path(tmp), only=indices):
            r = trace(spec, args.frames)
            lat = r["lateral_error_mm"]
            print(f"trial {r['index']} hole {r['hole']} {r['values']}: inserted {r['inserted']}, lateral "
                  f"{'-' if lat is None else f'{lat:.3f}'} mm")
            if "reference" in r:
                t = r["reference"]
                print(f"  {'LedTouch':16s} reference row - the face point under the LED "
                      f"{t['row_minus_face_px']:+.3f} px; vertical gain {t['down_gain']:.3f} px/mm "
                      f"(over the LED's radius: {t['true_down_gain']:.3f})")
            for s in r["servos"]:
                if s["skill"] == "SidestepToHole":
                    print(f"  {s['skill']:16s} true tip - hole: xw {s['dx_mm']:+.4f} mm, zw {s['dz_mm']:+.4f} mm "
                          f"(x bias taken out {s['x_bias_px']:+.3f} px)")
                else:
                    print(f"  {s['skill']:16s} reading {s['reading']:.3f} px, true tip row {s['true_row']:.3f} px: "
                          f"reading - truth {s['reading'] - s['true_row']:+.3f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
