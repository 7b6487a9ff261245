"""Issue 12, records: the real cause in results.json, stop signals, durable per-wire records (run.db)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from py_trees.common import Status

from pinsert.app.jobs import run_job
from pinsert.app.runstore import DB_NAME, RunStore
from pinsert.app.signals import Terminated, stop_on_signals

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "configs/jobs/demo.yaml"
DRIVERS = ROOT / "configs/cells/sim-over-drivers.yaml"


def _demo(tmp_path: Path, faults: list[dict[str, Any]] | None = None, **kw: Any) -> dict[str, Any]:
    overrides = {"sim": {"faults": faults}} if faults else None
    return run_job(DEMO, kw.pop("cell", None), 3, tmp_path, progress=False, ticklog=False, overrides=overrides, **kw)


def _every_wire_names(results: dict[str, Any], cause: str) -> None:
    s = results["summary"]
    assert s["outcome"] == "FAILURE" and cause in s["reason"], s
    for w in results["wires"]:
        assert not w["inserted"] and cause in w["reason"], w
        assert w["reason"] != "not attempted (run ended: failure)", w


def test_a_missing_connector_is_the_cause_of_every_wire(tmp_path):
    results = _demo(tmp_path, [{"kind": "connector_missing"}])
    _every_wire_names(results, "place_connector: the fixture is still empty")
    assert json.loads((tmp_path / "results.json").read_text()) == results


def test_a_failed_hole_search_is_the_cause_of_every_wire(tmp_path):
    results = _demo(tmp_path, [{"kind": "light_failure", "light": "back"}])
    _every_wire_names(results, "locate_holes: holes not located")


@pytest.mark.slow
def test_a_robot_alarm_is_the_cause_of_the_wire_it_stopped(tmp_path):
    seen: dict[str, float] = {}

    def alarm(runner: Any) -> None:
        running = {n.name for n in runner.root.iterate() if n.status == Status.RUNNING}
        if "onset" not in seen and "insert_to_detent" in running:
            seen["onset"] = runner.cell.clock.now()
            runner.cell.robot.x.ctl.pump.__self__.emulator.trigger_alarm(1)  # a hard limit: ALARM:1

    results = _demo(tmp_path, cell=DRIVERS, post_tick=[alarm])
    assert "onset" in seen
    s = results["summary"]
    assert s["outcome"] == "FAILURE" and "ALARM" in s["reason"], s
    assert all("ALARM" in w["reason"] for w in results["wires"] if not w["inserted"]), results["wires"]


@pytest.mark.slow
def test_a_lost_serial_port_is_the_cause_of_every_wire_left(tmp_path):
    def pull(runner: Any) -> None:
        if runner.cell.clock.now() >= 14.0 and not getattr(runner, "_pulled", False):
            runner._pulled = True
            runner.cell.robot.x.ctl.pump.__self__.emulator.disconnect()

    results = _demo(tmp_path, cell=DRIVERS, post_tick=[pull])
    s = results["summary"]
    assert s["outcome"] == "FAILURE" and "robot lost (serial port" in s["reason"], s
    assert all("robot lost (serial port" in w["reason"] for w in results["wires"] if not w["inserted"])


def test_stop_on_signals_raises_once_names_the_signal_and_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated, match="interrupted by SIGTERM"), stop_on_signals() as latch:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)
    assert latch.signum == signal.SIGTERM
    with stop_on_signals() as latch:
        latch.armed = False
        os.kill(os.getpid(), signal.SIGHUP)  # noted, not raised (the records are being written)
        time.sleep(0.05)
    assert latch.signum == signal.SIGHUP
    assert signal.getsignal(signal.SIGTERM) == before


def _wait_for_wire_done(db: Path, timeout: float = 240.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if db.exists():
            try:
                with sqlite3.connect(db) as c:
                    if c.execute("SELECT count(*) FROM wires WHERE state='done'").fetchone()[0] >= 1:
                        return
            except sqlite3.Error:
                pass
        time.sleep(0.2)
    raise AssertionError(f"no wire done in {db} after {timeout} s")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_stop_a_job_as_ctrl_c_does(tmp_path, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "run", "demo", "--out", str(out), "-q"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_wire_done(out / DB_NAME)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    name = signal.Signals(sig).name
    assert proc.returncode == 1, (proc.returncode, stderr)  # a controlled stop, not -15 / 143
    results = json.loads((out / "results.json").read_text())
    s = results["summary"]
    assert s["reason"] == f"interrupted by {name}", s
    assert s["inserted"] >= 1
    stopped = [w for w in results["wires"] if not w["inserted"]]
    assert stopped and all(name in w["reason"] for w in stopped), stopped
    end = json.loads((out / "ticks.jsonl").read_text().splitlines()[-1])
    assert end["end"]["reason"] == f"interrupted by {name}"
    assert "results:" in stdout


@pytest.mark.slow
def test_every_wire_is_in_run_db_as_it_ends_and_results_json_is_written_from_it(tmp_path):
    rows: list[list[dict[str, Any]]] = []

    def look(runner: Any) -> None:  # what a kill -9 at this tick would leave on disk
        if runner.ticks % 2000 == 0:
            with sqlite3.connect(tmp_path / DB_NAME) as c:
                rows.append([dict(zip(("hole", "state"), r, strict=True))
                             for r in c.execute("SELECT hole, state FROM wires ORDER BY seq")])

    results = _demo(tmp_path, post_tick=[look])
    assert results["summary"]["inserted"] == 3
    assert any(r and r[-1]["state"] == "in_progress" for r in rows)  # a wire is on disk while it runs
    assert any(len(r) >= 2 and r[0]["state"] == "done" for r in rows)  # and the one before it is done
    store = RunStore(tmp_path)
    wires = store.wires()
    assert [w["hole"] for w in wires] == [w["hole"] for w in results["wires"]]
    assert all(w["state"] == "done" and w["inserted"] for w in wires)
    world = store.last_world()
    assert world is not None and sorted(p["hole"] for p in world["pins"]) == sorted(w["hole"] for w in wires)
    assert all(p["depth_mm"] > 0 for p in world["pins"]) and world["connector"]["layout"]
    kinds = {k for (k,) in store.db.execute("SELECT DISTINCT kind FROM events")}
    assert {"wire_begin", "wire_end", "phase", "peak", "run_end", "world"} <= kinds, kinds
    # the world's state is recorded in the tick a pin is left in its hole, not only at the wire's end
    pins_by_change = [json.loads(d)["pins"] for (d,) in store.db.execute(
        "SELECT detail FROM events WHERE kind='world' ORDER BY id")]
    assert sorted(set(pins_by_change)) == [0, 1, 2, 3], pins_by_change
    assert store.meta()["state"] == "ended"
    store.close()


@pytest.mark.slow
def test_kill_9_loses_at_most_the_wire_in_progress(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "pinsert.app.cli", "run", "demo", "--out", str(out), "-q"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_wire_done(out / DB_NAME)
        time.sleep(2.0)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "results.json").exists()
    store = RunStore(out)
    assert store.db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    wires = store.wires()
    done = [w for w in wires if w["state"] == "done"]
    assert done and all(w["inserted"] for w in done), wires
    assert len([w for w in wires if w["state"] == "in_progress"]) <= 1
    world = store.last_world()
    assert world is not None
    in_holes = {p["hole"] for p in world["pins"]}
    assert {w["hole"] for w in done} <= in_holes and len(in_holes) <= len(done) + 1
    assert store.meta()["state"] == "running"  # never ended: the records say so
    store.close()


def test_a_stop_signal_waits_while_a_wire_record_is_written():
    """Journal.begin_wire/finish_wire hold SIGTERM back (signals.deferred): it raises after, never inside."""
    import os

    from pinsert.app.signals import Terminated, deferred, stop_on_signals

    order = []
    with stop_on_signals(), pytest.raises(Terminated):
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)  # arrives in the middle of the record
            time.sleep(0.05)
            order.append("record written")
        order.append("not reached: the signal raises as the block ends")
    assert order == ["record written"]
