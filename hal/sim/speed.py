"""Measure the simulated cell's speed: physics steps per wall second, cell time per wall time.

Run ``python -m pinsert.hal.sim.speed [SEED]``. It performs one scripted insertion (load the
connector, grasp a pin, measure it with the beams, turn it vertical, move over hole 1 from
the oracle's truth, descend until the detent's hard stop) ticking the clock at 1 kHz as the
runner does, and reports the time spent. Nothing here is a skill: it uses the truth.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from pinsert.base.resources import installed
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.interfaces import Cell, GripperState, MotionState, Vec3
from pinsert.hal.sim.oracle import oracle_for

SIM_YAML = installed("cell", "sim")


def _until(cell: Cell, cond: Any, timeout: float = 20.0) -> None:
    end = cell.clock.now() + timeout
    while not cond() and cell.clock.now() < end:
        cell.clock.advance(0.001)


def measure_insertion(seed: int = 0, config: Path = SIM_YAML) -> dict[str, float]:
    """One scripted insertion at 1 kHz ticks; returns cell seconds, wall seconds and rates."""
    w0 = time.perf_counter()
    with open_cell(config, seed=seed) as cell:
        o = oracle_for(cell)
        st = cell.stations.poses()
        cell.stations.load_connector("circular13")
        cell.stations.present_pin("silver_064")
        cell.robot.move_to(st.feeder)
        _until(cell, lambda: cell.robot.state() == MotionState.IDLE and cell.stations.pin_ready())
        cell.gripper.close_fingers()
        _until(cell, lambda: cell.gripper.state() == GripperState.CLOSED)
        cell.platform.zero()
        cell.platform.arm_beams()
        cell.platform.axis.move_to(180.0)
        _until(cell, lambda: cell.platform.axis.state() == MotionState.IDLE)
        g = o.grasp()
        assert g is not None
        cell.platform.axis.move_to(90.0 - g.theta)
        _until(cell, lambda: cell.platform.axis.state() == MotionState.IDLE)
        hx, hy, hz = o.holes_world()[1]
        cell.robot.move_to(Vec3(hx, hy + g.length + 3.0, hz - g.c))
        _until(cell, lambda: cell.robot.state() == MotionState.IDLE)
        for f in cell.forces:
            f.tare()
        t_contact0 = cell.clock.now()
        w_contact0 = time.perf_counter()
        cell.robot.y.jog(-5.0)
        _until(cell, lambda: cell.forces[0].latest().force + cell.forces[1].latest().force > 9.0)
        cell.robot.y.stop()
        w_contact = time.perf_counter() - w_contact0
        t_contact = cell.clock.now() - t_contact0
        cell.gripper.open()
        _until(cell, lambda: cell.gripper.state() == GripperState.OPEN)
        cell.camera.latest()
        cell_time = cell.clock.now()
        inserted = len(o.inserted())
    wall = time.perf_counter() - w0
    step = 0.001
    return {
        "cell_s": cell_time,
        "wall_s": wall,
        "speedup": cell_time / wall,
        "steps_per_wall_s": cell_time / step / wall,
        "descent_cell_s": t_contact,
        "descent_wall_s": w_contact,
        "descent_steps_per_wall_s": t_contact / step / w_contact,
        "inserted": float(inserted),
    }


def main(argv: list[str] | None = None) -> int:
    """Print the measurement."""
    args = sys.argv[1:] if argv is None else argv
    seed = int(args[0]) if args else 0
    r = measure_insertion(seed)
    for k, v in r.items():
        sys.stdout.write(f"{k:26s} {v:12.3f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
