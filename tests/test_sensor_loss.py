"""Issue 12, section 2: losing a sensor, the camera or a port stops the cell and ends the job.

The guard alone on the simulated cell (every simulated device fault; the stop in the tick it
trips; the latch; no false trip on a healthy cell), then whole jobs through ``run_job``
(marked slow) and through ``pinsert run`` (the exit status).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from py_trees.common import Status
from sim_util import SIM_YAML, open_sim

from pinsert.app.cli import main
from pinsert.app.jobs import run_job
from pinsert.base.errors import ConfigError, DeviceFault
from pinsert.hal.health import DeviceHealthGuard, DeviceLost, HealthLimits, robust_noise
from pinsert.hal.interfaces import Cell, MotionState
from pinsert.hal.sim.oracle import oracle_for

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "configs/jobs/demo.yaml"
TICK = 0.001


def _axes(cell: Cell) -> list[Any]:
    return [cell.robot.x, cell.robot.y, cell.robot.z, cell.wrist.x, cell.wrist.z, cell.platform.axis]


def _move_everything(cell: Cell) -> None:
    cell.robot.x.jog(20.0)
    cell.robot.z.jog(-20.0)
    cell.wrist.x.jog(5.0)
    cell.wrist.z.jog(5.0)
    cell.platform.axis.jog(30.0)


def _tick_until_trip(cell: Cell, guard: DeviceHealthGuard, seconds: float) -> float | None:
    """Tick (the guard, then 1 ms of cell time) until it trips; the trip's time, or None."""
    end = cell.clock.now() + seconds
    while cell.clock.now() < end:
        try:
            guard()
        except DeviceLost:
            return float(cell.clock.now())
        cell.clock.advance(TICK)
    return None


def _fault_flag(cell: Cell) -> None:
    sensor = cell.forces[1]

    def latest() -> Any:
        raise DeviceFault(sensor.name, "fault flag set (bridge open)")

    sensor.latest = latest  # type: ignore[method-assign]


FORCE_FAULTS = [
    # kind, what the reason says, the longest detection delay (cell s)
    ({"kind": "force_silent", "sensor": 1}, "force1 stale", 0.012),
    ({"kind": "force_stuck", "sensor": 2}, "force2 frozen", 0.030),
    ({"kind": "force_noisy", "sensor": 1, "noise": 1.0}, "force1 noisy", 0.030),
    ({"kind": "force_noisy", "sensor": 2, "noise": 0.6}, "force2 noisy", 0.030),
    ({"kind": "force_stuck", "sensor": 1, "value": 45.0}, "force1 implausible", 0.002),
    (_fault_flag, "force2 faulted (force2: fault flag set", 0.002),
]


@pytest.mark.parametrize(("fault", "says", "within"), FORCE_FAULTS)
def test_a_dead_force_sensor_stops_every_axis_in_the_tick_it_is_seen_and_latches(fault, says, within):
    with open_sim(seed=2) as cell:
        guard = DeviceHealthGuard(cell)
        cell.clock.advance(0.2)
        _move_everything(cell)
        assert _tick_until_trip(cell, guard, 0.1) is None  # healthy and moving: no trip
        onset = cell.clock.now()
        fault(cell) if callable(fault) else oracle_for(cell).inject(fault)
        t = _tick_until_trip(cell, guard, 0.5)
        assert t is not None, f"{fault} never detected"
        assert t - onset <= within + 1e-9, f"detected after {t - onset:.4f} s"
        # stopped in that same tick: no axis is still being driven
        assert all(a.state() is not MotionState.MOVING for a in _axes(cell)), [a.state() for a in _axes(cell)]
        assert guard.tripped is not None and says in guard.tripped and "all motion stopped" in guard.tripped
        cell.clock.advance(0.2)
        assert all(abs(a.velocity()) < 1e-9 for a in _axes(cell))
        # latched: a later call stops again and raises again, whatever the device does now
        cell.robot.x.jog(10.0)
        with pytest.raises(DeviceLost, match=says.split(" (")[0]):
            guard()
        assert cell.robot.x.state() is not MotionState.MOVING


def test_a_healthy_cell_in_contact_and_at_rest_never_trips():
    with open_sim(seed=5) as cell:
        guard = DeviceHealthGuard(cell)
        cell.back_light.set(True)
        _move_everything(cell)
        assert _tick_until_trip(cell, guard, 1.0) is None
        for a in _axes(cell):
            a.stop()
        assert _tick_until_trip(cell, guard, 1.0) is None


def test_a_gauge_that_declares_no_noise_is_not_called_frozen_at_rest():
    with open_sim(seed=5, force={"noise": 0.0}) as cell:
        guard = DeviceHealthGuard(cell)
        assert guard.noise == [0.0, 0.0]
        assert _tick_until_trip(cell, guard, 0.5) is None


def test_without_a_declared_noise_a_gauge_repeating_one_reading_is_frozen():
    with open_sim(seed=5) as cell:
        for sensor in cell.forces:
            sensor.describe = lambda: {"backend": "undeclared"}  # type: ignore[method-assign]
        guard = DeviceHealthGuard(cell)
        assert guard.noise == [None, None]
        assert _tick_until_trip(cell, guard, 0.3) is None
        oracle_for(cell).inject({"kind": "force_stuck", "sensor": 1})
        assert _tick_until_trip(cell, guard, 0.1) is not None
        assert guard.tripped is not None and "force1 frozen (20 readings in 20 ms all read" in guard.tripped


@pytest.mark.parametrize(("fault", "trips"), [
    ({"kind": "dropped_frames", "duration": 0.05}, False),   # a dropped frame: the tree's to handle
    ({"kind": "dropped_frames", "duration": 0.4}, False),    # a gap: latest() times out for 0.3 s, then frames again
    ({"kind": "dropped_frames"}, True),                      # gone
    ({"kind": "black_frames", "duration": 0.3}, False),
    ({"kind": "black_frames"}, True),
])
def test_a_dropped_frame_is_recoverable_a_camera_that_is_gone_ends_the_run(fault, trips):
    with open_sim(seed=1) as cell:
        guard = DeviceHealthGuard(cell)
        cell.clock.advance(0.3)
        onset = cell.clock.now()
        oracle_for(cell).inject(fault)
        t = _tick_until_trip(cell, guard, 2.0)
        if not trips:
            assert t is None, guard.tripped
            return
        assert t is not None and guard.tripped is not None
        assert "camera gone" in guard.tripped
        lim = guard.limits
        # the camera's own timeout (0.1 s), then camera_gone_s, seen at the next look
        assert t - onset <= 0.1 + lim.camera_gone_s + 2 * lim.camera_check_s + 1e-6, t - onset


class _Link:
    def __init__(self) -> None:
        self.connected = True
        self.port = "/dev/ttyUSB0"
        self.fault: str | None = None


def test_a_lost_serial_port_ends_the_run_at_the_next_tick():
    with open_sim(seed=1) as cell:
        link = _Link()
        cell.robot.x.ctl = link  # type: ignore[attr-defined]  # what the GRBL driver's axes carry
        guard = DeviceHealthGuard(cell)
        _move_everything(cell)
        assert _tick_until_trip(cell, guard, 0.05) is None
        link.connected, link.fault = False, "serial port lost: read failed: [Errno 5] Input/output error"
        t0 = cell.clock.now()
        assert _tick_until_trip(cell, guard, 0.05) == t0
        assert guard.tripped is not None and guard.tripped.startswith(
            "device fault: robot lost (serial port '/dev/ttyUSB0': serial port lost: read failed")
        assert all(a.state() is not MotionState.MOVING for a in _axes(cell))


def test_robust_noise_sees_noise_not_ramps_or_steps():
    rng = np.random.default_rng(0)
    t = np.arange(40)
    noise = rng.standard_normal(40) * 0.05
    assert robust_noise(noise) == pytest.approx(0.05, rel=0.5)
    ramp_and_step = noise + 0.04 * t + np.where(t > 20, 3.0, 0.0)
    assert robust_noise(ramp_and_step) == pytest.approx(robust_noise(noise), rel=0.3)
    assert robust_noise(np.full(40, 9.5)) == 0.0


@pytest.mark.parametrize("bad", [{"window_s": math.nan}, {"camera_gone_s": math.inf}, {"frozen_fraction": 1.5},
                                 {"min_samples": 1}])
def test_health_limits_cannot_be_switched_off(bad):
    with pytest.raises(ConfigError):
        HealthLimits(**bad)


# -- whole jobs -------------------------------------------------------------------------------


def _job(tmp_path: Path, fault: Any, when: float = 14.0) -> tuple[dict[str, Any], dict[str, Any]]:
    """The demo job (seed 3) with ``fault`` injected at ``when``; (results, what a probe saw after it)."""
    seen: dict[str, Any] = {"after": [], "recovery": []}

    def probe(runner: Any) -> None:
        now = runner.cell.clock.now()
        if callable(fault) and "onset" not in seen and now >= when:
            seen["onset"] = now
            fault(runner.cell)
        if now >= when:
            seen["after"].append((now, max(abs(a.velocity()) for a in _axes(runner.cell))))
            running = [n.name for n in runner.root.iterate() if n.status == Status.RUNNING]
            seen["recovery"] += [n for n in running if n in ("Touch again", "Regrasp", "Servo again")]

    overrides = None if callable(fault) else {"sim": {"faults": [{**fault, "start": when}]}}
    results = run_job(DEMO, None, 3, tmp_path, progress=False, ticklog=False, overrides=overrides, post_tick=[probe])
    return results, seen


JOB_FAULTS = [
    ({"kind": "force_silent", "sensor": 1}, "force1 stale", 0.012),
    ({"kind": "force_stuck", "sensor": 1}, "force1 frozen", 0.030),
    ({"kind": "force_noisy", "sensor": 2, "noise": 1.0}, "force2 noisy", 0.030),
    (_fault_flag, "force2 faulted", 0.002),
    ({"kind": "dropped_frames"}, "camera gone", 0.1 + 0.5 + 0.2),
    ({"kind": "black_frames"}, "camera gone", 0.5 + 0.2),
]


@pytest.mark.slow
@pytest.mark.parametrize(("fault", "says", "within"), JOB_FAULTS)
def test_a_dead_device_ends_the_job_naming_it_on_every_wire(tmp_path, fault, says, within):
    results, seen = _job(tmp_path, fault)
    s = results["summary"]
    assert s["outcome"] == "FAILURE" and says in s["reason"] and "all motion stopped" in s["reason"], s
    assert s["inserted"] == 0
    for w in results["wires"]:
        assert says in w["reason"], w
    trip = float(s["reason"].rsplit(" at ", 1)[1].split(" s;")[0])
    assert trip - 14.0 <= within + 1e-6, trip
    # the run ended at the trip: the tree never ticked again (so no recovery branch ran after it)
    assert s["cell_time_s"] <= trip + 2 * TICK + 1e-9, (s["cell_time_s"], trip)
    assert not seen["recovery"], seen["recovery"]


@pytest.mark.slow
def test_a_short_frame_gap_is_recovered_and_the_job_goes_on(tmp_path):
    results, _ = _job(tmp_path, {"kind": "dropped_frames", "duration": 0.05})
    assert results["summary"]["inserted"] == 3, results["wires"]


@pytest.mark.slow
def test_pinsert_run_exits_1_when_a_sensor_dies(tmp_path, capsys):
    text = SIM_YAML.read_text().replace("connectors_dir: ../connectors",
                                        f"connectors_dir: {SIM_YAML.parent.parent / 'connectors'}")
    old = "    faults: []"
    assert old in text
    cell = tmp_path / "cell.yaml"
    cell.write_text(text.replace(old, "    faults: [{kind: force_stuck, sensor: 2, start: 14.0}]", 1))
    assert main(["run", "demo", "--cell", str(cell), "--out", str(tmp_path / "out"), "--quiet", "--no-log"]) == 1
    assert "force2 frozen" in (tmp_path / "out" / "results.json").read_text()


@pytest.mark.slow
def test_a_lost_serial_port_in_the_led_touch_is_not_retried(tmp_path):
    seen: dict[str, Any] = {"recovery": []}

    def pull_the_plug(runner: Any) -> None:
        running = [n.name for n in runner.root.iterate() if n.status == Status.RUNNING]
        if "onset" not in seen and "led_touch" in running:
            seen["onset"] = runner.cell.clock.now()
            # the effector's USB cable pulled out (before: "Touch again" ran on the dead port for 5 s)
            runner.cell.wrist.x.ctl.pump.__self__.emulator.disconnect()
        elif "onset" in seen:
            seen["recovery"] += [n for n in running if n == "Touch again"]

    cell = ROOT / "configs/cells/sim-over-drivers.yaml"
    results = run_job(DEMO, cell, 3, tmp_path, progress=False, ticklog=False, post_tick=[pull_the_plug])
    s = results["summary"]
    assert "onset" in seen
    assert s["outcome"] == "FAILURE" and "wrist lost (serial port" in s["reason"], s
    assert all("wrist lost" in w["reason"] for w in results["wires"]), results["wires"]
    assert not seen["recovery"]
    assert s["cell_time_s"] - seen["onset"] < 0.1, (s["cell_time_s"], seen["onset"])
