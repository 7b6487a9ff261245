"""Detection latency and recorded reason of each device fault in the demo job (not a test).

    .venv/bin/python tests/measure_device_faults.py [NAME ...]

Each fault starts the first time ``SKILL`` runs (wire 1's ``move_above_reference``, seed 3;
the GRBL ports in the LED touch, on ``sim-over-drivers``). Printed per fault: its onset, when
the device-health guard tripped (``never`` without it), the last tick an axis moved, the end
of the run, the job's outcome and reason, and every wire's reason.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

from py_trees.common import Status

from pinsert.app.jobs import run_job
from pinsert.base.errors import DeviceFault
from pinsert.hal.sim.oracle import oracle_for

ROOT = Path(__file__).resolve().parent.parent


def _flag(cell: Any) -> None:
    sensor = cell.forces[0]

    def latest() -> Any:
        raise DeviceFault(sensor.name, "fault flag set (bridge open)")

    sensor.latest = latest


def _unplug(role: str) -> Any:
    def pull(cell: Any) -> None:
        axis = cell.wrist.x if role == "effector" else cell.robot.x
        axis.ctl.pump.__self__.emulator.disconnect()

    return pull


FAULTS: dict[str, tuple[Any, str, str | None]] = {
    "force_silent": ({"kind": "force_silent", "sensor": 1}, "move_above_reference", None),
    "force_stuck": ({"kind": "force_stuck", "sensor": 1}, "move_above_reference", None),
    "force_noisy": ({"kind": "force_noisy", "sensor": 1, "noise": 1.0}, "move_above_reference", None),
    "force_stuck_50N": ({"kind": "force_stuck", "sensor": 1, "value": 50.0}, "move_above_reference", None),
    "fault_flag": (_flag, "move_above_reference", None),
    "dropped_frames_long": ({"kind": "dropped_frames"}, "move_above_reference", None),
    "dropped_frames_short": ({"kind": "dropped_frames", "duration": 0.05}, "move_above_reference", None),
    "black_frames": ({"kind": "black_frames"}, "move_above_reference", None),
    "lost_port_effector": (_unplug("effector"), "led_touch", "sim-over-drivers.yaml"),
    "lost_port_robot": (_unplug("robot"), "led_touch", "sim-over-drivers.yaml"),
}


def _axes(cell: Any) -> tuple[Any, ...]:
    r, w, p = cell.robot, cell.wrist, cell.platform
    return (r.x, r.y, r.z, w.x, w.z, p.axis)


def measure(name: str) -> None:
    """Run the demo job with fault ``name`` and print what happened."""
    fault, skill, cell_file = FAULTS[name]
    seen: dict[str, Any] = {"recovery": 0}

    def hook(runner: Any) -> None:
        cell = runner.cell
        now = cell.clock.now()
        running = [n.name for n in runner.root.iterate() if n.status == Status.RUNNING]
        if "onset" not in seen and skill in running:
            seen["onset"] = now
            fault(cell) if callable(fault) else oracle_for(cell).inject(fault)
        elif "onset" in seen:
            seen["recovery"] += "Touch again" in running
            try:
                if max(abs(a.velocity()) for a in _axes(cell)) > 1e-9:
                    seen["last_moving"] = now
            except Exception:  # a device on a lost port may not answer
                pass

    cell = ROOT / "configs/cells" / cell_file if cell_file else None
    res = run_job(ROOT / "configs/jobs/demo.yaml", cell, 3, Path(tempfile.mkdtemp()), progress=False,
                  ticklog=False, post_tick=[hook])
    s = res["summary"]
    onset = seen.get("onset", float("nan"))
    tripped = s["reason"].startswith("device fault")
    trip = float(s["reason"].rsplit(" at ", 1)[1].split(" s;")[0]) if tripped else None
    print(f"{name}: onset {onset:.3f} s; detected {'never' if trip is None else f'+{trip - onset:.3f} s'}; "
          f"last axis motion {seen.get('last_moving', onset):.3f} s; run end {s['cell_time_s']:.3f} s "
          f"(+{s['cell_time_s'] - onset:.3f} s); ticks in 'Touch again' after onset {seen['recovery']}; "
          f"outcome {s['outcome']}: {s['reason']!r}; inserted {s['inserted']}/{s['total']}")
    for w in res["wires"]:
        print(f"    {w['wire']} hole {w['hole']}: {'inserted' if w['inserted'] else w['reason']}")
    sys.stdout.flush()


if __name__ == "__main__":
    for fault_name in sys.argv[1:] or list(FAULTS):
        measure(fault_name)
