"""Helpers for the simulated cell's tests (not a test module)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pinsert.hal.cellconfig import open_cell
from pinsert.hal.interfaces import Cell, GripperState, MotionState, Vec3
from pinsert.hal.sim.oracle import Oracle

SIM_YAML = Path(__file__).resolve().parent.parent / "configs" / "cells" / "sim.yaml"


def open_sim(seed: int = 0, **overrides: Any) -> Cell:
    return open_cell(SIM_YAML, seed=seed, overrides={"sim": overrides} if overrides else None)


def run_until(cell: Cell, cond: Callable[[], bool], timeout: float = 10.0, dt: float = 0.001) -> float:
    """Advance the clock in ``dt`` steps until ``cond()``; return the time it became true."""
    t_end = cell.clock.now() + timeout
    while not cond():
        if cell.clock.now() > t_end:
            raise AssertionError(f"condition not met within {timeout} s of cell time")
        cell.clock.advance(dt)
    return cell.clock.now()


def idle(dev: Any) -> Callable[[], bool]:
    return lambda: dev.state() == MotionState.IDLE


def grasp_pin(cell: Cell, pin_type: str = "silver_064") -> None:
    st = cell.stations.poses()
    cell.stations.present_pin(pin_type)
    cell.robot.move_to(st.feeder)
    run_until(cell, lambda: idle(cell.robot)() and cell.stations.pin_ready())
    cell.gripper.close_fingers()
    run_until(cell, lambda: cell.gripper.state() == GripperState.CLOSED)
    cell.platform.zero()


def grasp_led(cell: Cell) -> None:
    st = cell.stations.poses()
    cell.robot.move_to(st.led_rest)
    run_until(cell, idle(cell.robot))
    cell.gripper.close_fingers()
    run_until(cell, lambda: cell.gripper.state() == GripperState.CLOSED)
    cell.platform.zero()


def load(cell: Cell, connector: str = "circular13") -> None:
    cell.stations.load_connector(connector)
    run_until(cell, lambda: cell.stations.fixture_state().value == "loaded", timeout=3.0, dt=0.01)


def set_grasp(oracle: Oracle, theta: float, c: float, length: float | None = None) -> None:
    """Overwrite the true grasp (tests only)."""
    g = oracle.world.grasp
    assert g is not None
    g.theta, g.c = theta, c
    if length is not None:
        g.length = length


def hover_over(cell: Cell, oracle: Oracle, hole: int, height: float, lateral: tuple[float, float] = (0.0, 0.0)) -> None:
    """Turn the pin vertical and put its tip ``height`` above a hole (plus a lateral error)."""
    g = oracle.grasp()
    assert g is not None
    cell.platform.axis.move_to(90.0 - g.theta)
    run_until(cell, idle(cell.platform.axis))
    hx, hy, hz = oracle.holes_world()[hole]
    target = Vec3(hx + lateral[0], hy + g.length + height, hz - g.c + lateral[1])
    cell.robot.move_to(target)
    run_until(cell, idle(cell.robot))
