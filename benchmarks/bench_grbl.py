"""GRBL driver timings against the GRBL emulator on a pseudo-terminal (wall clock).

    python -m benchmarks.bench_grbl [--runs N] [--json]

1. open: ``GrblController.open()`` (banner, ``$$``, ``$I``, two status reports), with the
   banner already sent and with a controller that needs the soft reset first (pyserial's
   open flushes the input, so both wait the driver's 0.5 s for a banner, then soft-reset);
2. a 10 mm ``move_to`` from call to IDLE, beside the trapezoid's own time at ``$110``/``$120``;
3. a stop from 50 mm/s: ``stop()`` to IDLE, and the distance run after the call beside v^2/2a;
4. a jog cancel to a true rest: ``stop()`` to IDLE with jogs waiting in GRBL's RX buffer
   (``line_time`` 30 ms a line) and without, checking the axis is still 0.3 s later.

Speeds are measured and reported, never asserted (the emulator and the driver share two cores
with whatever else runs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

from pinsert.hal.drivers.grbl import AxisSpec, GrblAxis, GrblController
from pinsert.hal.emulators.grbl_emulator import GrblEmulator
from pinsert.hal.interfaces import MotionState

SETTINGS = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 2000.0, 121: 2000.0, 122: 2000.0, 10: 3}
"""100 mm/s, 2,000 mm/s^2, status with Bf:."""


def _wait(cond: Callable[[], bool], timeout: float = 10.0) -> float:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError("condition not met")
        time.sleep(0.0005)
    return time.perf_counter()


def _open(boot: bool) -> float:
    with GrblEmulator(SETTINGS, boot=boot) as emu:
        ctl = GrblController(emu.port, timeout=1.0, poll_hz=100)
        t0 = time.perf_counter()
        ctl.open()
        dt = time.perf_counter() - t0
        ctl.close()
    return dt


def _session(line_time: float = 0.0) -> tuple[GrblEmulator, GrblController, GrblAxis]:
    emu = GrblEmulator(SETTINGS)
    emu.line_time = line_time
    ctl = GrblController(emu.port, timeout=1.0, poll_hz=100)
    ctl.open()
    return emu, ctl, GrblAxis(ctl, "x", AxisSpec("X"))


def _move_10mm() -> float:
    emu, ctl, ax = _session()
    try:
        t0 = time.perf_counter()
        ax.move_to(-10.0)
        t1 = _wait(lambda: ax.state() == MotionState.IDLE and abs(ax.position() + 10.0) < 1e-3)
        return t1 - t0
    finally:
        ctl.close()
        emu.close()


def _stop(speed: float, line_time: float) -> dict[str, float]:
    emu, ctl, ax = _session(line_time)
    try:
        ax.jog(-speed)
        _wait(lambda: emu.mpos[0] < -speed * speed / (2 * 2000.0) - 5.0)  # at speed
        x0 = emu.mpos[0]
        t0 = time.perf_counter()
        ax.stop()
        t1 = _wait(lambda: ax.state() == MotionState.IDLE)
        rest = emu.mpos[0]
        time.sleep(0.3)
        return {"stop_s": t1 - t0, "after_mm": abs(rest - x0), "moved_later_mm": abs(emu.mpos[0] - rest)}
    finally:
        ctl.close()
        emu.close()


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "max": max(values)}


def run(runs: int) -> dict[str, Any]:
    """Measure every figure ``runs`` times."""
    out: dict[str, Any] = {}
    out["open_banner_s"] = _stats([_open(True) for _ in range(runs)])
    out["open_soft_reset_s"] = _stats([_open(False) for _ in range(runs)])
    v, a = SETTINGS[110] / 60, SETTINGS[120]
    t_acc = v / a
    out["move_10mm_bound_s"] = 2 * t_acc + (10.0 - v * t_acc) / v if v * t_acc < 10.0 else 2 * (10.0 / a) ** 0.5
    out["move_10mm_s"] = _stats([_move_10mm() for _ in range(runs)])
    stops = [_stop(50.0, 0.0) for _ in range(runs)]
    out["stop_50_s"] = _stats([s["stop_s"] for s in stops])
    out["stop_50_after_mm"] = _stats([s["after_mm"] for s in stops])
    out["stop_50_bound_mm"] = 50.0 * 50.0 / (2 * a)
    busy = [_stop(50.0, 0.03) for _ in range(runs)]
    out["cancel_rx_waiting_s"] = _stats([s["stop_s"] for s in busy])
    out["cancel_rx_waiting_moved_later_mm"] = max(s["moved_later_mm"] for s in busy + stops)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    r = run(args.runs)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"GRBL driver vs emulator (pty, wall clock), {args.runs} runs, median / max")
    ob = r["open_banner_s"]
    print(f"  open, banner waiting        {ob['median'] * 1e3:8.1f} / {ob['max'] * 1e3:.1f} ms")
    print(f"  open, soft reset first      {r['open_soft_reset_s']['median'] * 1e3:8.1f} / "
          f"{r['open_soft_reset_s']['max'] * 1e3:.1f} ms")
    mv = r["move_10mm_s"]
    print(f"  10 mm move_to, call->IDLE   {mv['median'] * 1e3:8.1f} / {mv['max'] * 1e3:.1f} ms "
          f"(trapezoid at 100 mm/s, 2000 mm/s^2: {r['move_10mm_bound_s'] * 1e3:.1f} ms)")
    st = r["stop_50_s"]
    print(f"  stop from 50 mm/s           {st['median'] * 1e3:8.1f} / {st['max'] * 1e3:.1f} ms, "
          f"{r['stop_50_after_mm']['median']:.3f} / {r['stop_50_after_mm']['max']:.3f} mm after the call "
          f"(v^2/2a {r['stop_50_bound_mm']:.3f} mm)")
    print(f"  jog cancel, jogs in RX      {r['cancel_rx_waiting_s']['median'] * 1e3:8.1f} / "
          f"{r['cancel_rx_waiting_s']['max'] * 1e3:.1f} ms to a true rest "
          f"(moved after IDLE: {r['cancel_rx_waiting_moved_later_mm']:.4f} mm max)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
