"""The run controller (pinsert.app.view.control): breakpoints, stepping, fault injection; no browser.

The run ticks in a thread; the test is the operator. What a pause stopped at is checked
against the run's own records (the tick log read back) and, on the simulated cell, against the
simulator's truth (the oracle), not against the controller's own idea of it.
"""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from pinsert.app.view.control import ControlError, ControlServer, RunController
from pinsert.base.clock import SimClock, WallClock
from pinsert.bt.runner import Runner, RunResult
from pinsert.bt.ticklog import TickLog, read


class Wait(py_trees.behaviour.Behaviour):
    """RUNNING until ``until`` seconds of the clock, then ``outcome``; declares ``tick_needed`` (skip_idle)."""

    def __init__(self, name: str, until: float, outcome: Status) -> None:
        super().__init__(name=name)
        self.until = until
        self.outcome = outcome
        self.clock: Any = None

    def setup(self, **kwargs: Any) -> None:
        self.clock = kwargs["clock"]

    def tick_needed(self) -> bool:
        return bool(self.clock.now() >= self.until)

    def update(self) -> Status:
        return self.outcome if self.clock.now() >= self.until else Status.RUNNING


def _tree() -> py_trees.behaviour.Behaviour:
    # Doomed fails at 0.0375 s: at tick 39 (t = 0.038) of a 1 kHz run whose tick n is at t = (n - 1) ms; the
    # recovery branch waits until 0.06 s
    return py_trees.composites.Selector("Root", memory=True, children=[
        py_trees.composites.Sequence("Try", memory=True, children=[
            Wait("First", 0.0123, Status.SUCCESS), Wait("Doomed", 0.0375, Status.FAILURE)]),
        Wait("Recover", 0.06, Status.SUCCESS)])


class _Run:
    """A runner ticking in a thread, with a controller and a tick log."""

    def __init__(self, tmp: Path, *, clock: Any = None, skip_idle: bool = False, tick_hz: float = 1000.0,
                 root: Any = None, max_ticks: int = 1000) -> None:
        self.control = RunController(tmp)
        self.log = tmp / "ticks.jsonl"
        self.ticklog = TickLog(self.log)
        self.runner = Runner(root or _tree(), clock or SimClock(), tick_hz, post_tick=self.control.handlers(),
                             ticklog=self.ticklog, skip_idle=skip_idle, max_ticks=max_ticks)
        self.result: RunResult | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            self.result = self.runner.run()
        finally:
            self.ticklog.close()
            self.control.finished()

    def start(self) -> _Run:
        self.thread.start()
        return self

    def join(self) -> RunResult:
        self.thread.join(20)
        assert not self.thread.is_alive(), "the run did not end"
        assert self.result is not None
        return self.result


def _failure_tick(log: Path, node: int) -> int:
    """The tick at which the tick log records ``node`` becoming FAILURE."""
    for rec in read(log).records:
        if rec.get("nodes", {}).get(str(node)) == "FAILURE":
            return int(rec["tick"])
    raise AssertionError("the node never failed in the log")


@pytest.mark.parametrize("skip_idle", [False, True])
def test_breakpoint_on_failure_pauses_at_the_tick_it_fails(tmp_path: Path, skip_idle: bool) -> None:
    run = _Run(tmp_path, skip_idle=skip_idle)
    run.control.add_breakpoint(node="Root/Try/Doomed", on="failure")
    run.start()
    assert run.control.wait_paused(10)
    status = run.control.status()
    doomed = run.control.paths.index("Root/Try/Doomed")
    assert run.runner.root.children[0].children[1].status is Status.FAILURE
    assert status["state"] == "paused" and "Root/Try/Doomed fails" in status["reason"]
    paused_at = status["tick"]
    assert run.runner.ticks == paused_at  # tick N ran, tick N + 1 has not
    run.control.resume()
    result = run.join()
    assert result.status is Status.SUCCESS  # the recovery branch
    assert paused_at == _failure_tick(run.log, doomed) == 39
    if skip_idle:
        assert run.runner.skipped > 0  # the mode did skip ticks, and the breakpoint still held


def test_start_and_success_breakpoints_and_a_bad_node(tmp_path: Path) -> None:
    run = _Run(tmp_path)
    run.control.add_breakpoint(node="First", on="success")  # a path's tail is enough when it is unique
    run.control.add_breakpoint(node="Doomed", on="start")
    with pytest.raises(ControlError, match="on must be one of"):
        run.control.add_breakpoint(node="First", on="finish")
    run.start()
    assert run.control.wait_paused(10)
    first = run.control.status()
    # First succeeds at t = 0.013 (tick 14) and Doomed starts in the same tick: one pause, the first reason
    assert (first["tick"], first["reason"]) == (14, "Root/Try/First succeeds")
    with pytest.raises(ControlError, match="no node 'Nobody'"):
        run.control.add_breakpoint(node="Nobody", on="start")
    run.control.resume()
    assert run.join().status is Status.SUCCESS
    assert run.control.wait_paused(0.1) is False  # over


def test_a_breakpoint_on_the_last_tick_pauses_before_the_run_ends(tmp_path: Path) -> None:
    run = _Run(tmp_path)
    run.control.add_breakpoint(node="Root", on="success")
    run.start()
    assert run.control.wait_paused(10)
    assert run.control.status()["tick"] == 61 and run.thread.is_alive()
    run.control.resume()
    assert run.join().ticks == 61


def test_step_tick_advances_one_tick_and_one_period(tmp_path: Path) -> None:
    run = _Run(tmp_path, tick_hz=250.0)  # ticks at t = 0, 0.004, 0.008...: tick n at 0.004 (n - 1)
    run.control.add_breakpoint(t=0.004)
    run.start()
    assert run.control.wait_paused(10)
    s0 = run.control.status()
    assert (s0["reason"], s0["tick"]) == ("cell time 0.004 s", 2)
    t0, n0 = run.runner.clock.now(), run.runner.ticks
    time.sleep(0.3)
    assert (run.runner.clock.now(), run.runner.ticks) == (t0, n0)  # nothing moves while paused
    run.control.step("tick")
    time.sleep(0.05)
    assert run.control.wait_paused(10)
    assert run.control.status()["tick"] == n0 + 1 == run.runner.ticks
    assert run.runner.clock.now() == pytest.approx(t0 + 1 / 250.0, abs=1e-9)
    with pytest.raises(ControlError, match="one of tick, skill, wire"):
        run.control.step("leap")
    with pytest.raises(ControlError, match="no for_each"):
        run.control.step("wire")
    run.control.step("skill")  # to the next start or end of a leaf: First succeeds at t = 0.016 (tick 5)
    time.sleep(0.05)
    assert run.control.wait_paused(10)
    s2 = run.control.status()
    assert (s2["tick"], s2["reason"]) == (5, "step: First ends")
    run.control.resume()
    run.join()
    first = run.control.paths.index("Root/Try/First")
    assert read(run.log).state_at(4).status[first] == "RUNNING"
    assert read(run.log).state_at(5).status[first] == "SUCCESS"


def test_real_cell_refuses_to_pause(tmp_path: Path) -> None:
    root = Wait("Long", 1e9, Status.SUCCESS)
    run = _Run(tmp_path, clock=WallClock(), tick_hz=100.0, root=root, max_ticks=30)
    run.start()
    deadline = time.monotonic() + 5
    while run.control.simulated is None and time.monotonic() < deadline:
        time.sleep(0.01)
    for request in (run.control.pause, lambda: run.control.add_breakpoint(t=1.0),
                    lambda: run.control.inject({"kind": "pin_drop"})):
        with pytest.raises(ControlError, match="wall clock: pausing the tree would leave the motions"):
            request()
    assert run.control.status()["simulated"] is False
    result = run.join()
    assert result.reason == "tick limit" and result.ticks == 30  # never held up


def test_control_server_answers_and_refuses_bad_input(tmp_path: Path) -> None:
    run = _Run(tmp_path)
    with ControlServer(run.control) as server:
        base = f"http://127.0.0.1:{server.port}"

        def post(path: str, body: Any) -> tuple[int, dict[str, Any]]:
            data = body if isinstance(body, bytes) else json.dumps(body).encode()
            req = urllib.request.Request(base + path, data=data, method="POST")
            try:
                with urllib.request.urlopen(req, timeout=5) as r:
                    return r.status, json.loads(r.read())
            except urllib.error.HTTPError as exc:
                return exc.code, json.loads(exc.read())

        code, out = post("/breakpoints/add", {"t": "soon"})
        assert code == 409 and "t must be a cell time" in out["error"]
        code, out = post("/breakpoints/add", b"{not json")
        assert code == 409 and "not JSON" in out["error"]
        code, out = post("/step", {"what": "tick"})
        assert code == 409 and "not paused" in out["error"]
        code, out = post("/breakpoints/add", {"node": "Root/Try/Doomed", "on": "failure"})
        assert code == 200 and out["breakpoints"][0]["node"] == "Root/Try/Doomed"
        run.start()
        assert run.control.wait_paused(10)
        code, out = post("/inject", {"kind": "teleport"})
        assert code == 409 and "kind must be one of" in out["error"]
        with urllib.request.urlopen(base + "/status", timeout=5) as r:
            assert json.loads(r.read())["state"] == "paused"
        code, out = post("/resume", {})
        assert code == 200
        run.join()


@pytest.mark.slow
def test_on_the_simulated_cell_nothing_moves_while_paused_and_a_dropped_pin_is_recovered(tmp_path: Path) -> None:
    """The demo job, paused as its first wire's pin starts down to strip 1: truth stands still; a pin_drop
    injected there is met by the tree's recovery ("Pin too dark", then "Regrasp"), as the tick log shows."""
    from pinsert.app.jobs import run_job
    from pinsert.base import resources
    from pinsert.hal.sim.oracle import oracle_for

    control = RunController(tmp_path / "run")
    seen: dict[str, Any] = {}

    def watch(runner: Any) -> None:  # after the controller's handler: set the breakpoint once, stop after recovery
        if "runner" not in seen:
            seen["runner"] = runner
            target = next(i for i, p in enumerate(control.paths)
                          if "/Reach strip 1/" in p and p.endswith("/descend_to_strip"))
            control.add_breakpoint(node=target, on="start")
        regrasp = [n for n in runner.root.iterate() if n.name == "Regrasp"]
        if regrasp and regrasp[0].status is Status.RUNNING and "regrasp" not in seen:
            seen["regrasp"] = runner.ticks
        if "regrasp" in seen and runner.ticks > seen["regrasp"] + 200:
            runner.request_stop("the test saw the recovery")

    out: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: out.update(run_job(
        resources.find("job", "demo"), None, 0, tmp_path / "run", progress=False,
        post_tick=[*control.handlers(), watch], max_time=60.0, blackbox=False)), daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 120
        while not control.wait_paused(0.5):
            assert thread.is_alive() and time.monotonic() < deadline, "the breakpoint was never reached"
        runner = seen["runner"]
        truth = oracle_for(runner.cell)
        assert truth.grasp() is not None  # a pin is held
        moving = False
        for _ in range(40):  # on, 50 ms at a time, until the platform has just moved
            last = truth.platform_centre()
            control.add_breakpoint(t=control.status()["t"] + 0.05)
            control.resume()
            assert control.wait_paused(10)
            if truth.platform_centre() != last:
                moving = True
                break
        assert moving
        before = (truth.now(), truth.platform_centre(), truth.tip_position(), runner.ticks)
        time.sleep(0.5)
        assert (truth.now(), truth.platform_centre(), truth.tip_position(), runner.ticks) == before
        paused_at = control.status()["tick"]
        for _ in range(30):
            control.step("tick")
            assert control.wait_paused(10)
        assert control.status()["tick"] == paused_at + 30 == runner.ticks
        assert truth.platform_centre() != before[1]  # it was moving: it moves again as the run steps on
        control.inject({"kind": "pin_drop"})
        inject_tick = control.status()["tick"]
        assert truth.grasp() is None and truth.dropped() == 1  # it falls at once (the oracle syncs the world)
        control.step("tick")
        assert control.wait_paused(10)
        assert control.status()["tick"] == inject_tick + 1
        control.remove_breakpoint("all")
        control.resume()
    finally:
        control.finished()  # nothing pauses from here on
        thread.join(120)
    assert not thread.is_alive()
    log = tmp_path / "run" / "ticks.jsonl"
    data = read(log)
    names = {n["id"]: n["name"] for n in data.nodes}
    injected = [r for r in data.records
                if any("operator: injected fault pin_drop" in line[2] for line in r.get("log", []))]
    assert [r["tick"] for r in injected] == [inject_tick + 1]  # recorded in the next tick's record
    ran = {names[int(k)] for r in data.records if r["tick"] > inject_tick for k, v in r.get("nodes", {}).items()
           if v == "RUNNING"}
    assert {"Pin too dark", "Regrasp"} & ran
    assert "regrasp" in seen
    ops = [json.loads(line) for line in (tmp_path / "run" / "operator.jsonl").read_text().splitlines()]
    assert [(o["action"], o["fault"]["kind"], o["tick"]) for o in ops] == [("inject", "pin_drop", inject_tick)]


class Ticks(py_trees.behaviour.Behaviour):
    """RUNNING for ``n`` ticks after it starts, then SUCCESS."""

    def __init__(self, name: str, n: int) -> None:
        super().__init__(name=name)
        self.n = n
        self.count = 0

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        self.count += 1
        return Status.SUCCESS if self.count >= self.n else Status.RUNNING


def test_step_wire_runs_to_the_next_items_begin(tmp_path: Path) -> None:
    from pinsert.bt.nodes import ForEach

    py_trees.blackboard.Blackboard.enable_activity_stream(False)
    board = py_trees.blackboard.Client(name="test")
    board.register_key("/wires", access=py_trees.common.Access.WRITE)
    board.set("/wires", ["W1", "W2", "W3"])
    root = ForEach("Every wire", Ticks("Wire", 5), source_key="/wires", target_key="/wire")
    run = _Run(tmp_path, root=root)
    run.control.add_breakpoint(t=0.0)
    run.start()
    assert run.control.wait_paused(10)
    assert run.control.status()["tick"] == 1  # W1 began in tick 1
    begins = []
    for _ in range(2):
        run.control.step("wire")
        time.sleep(0.05)
        assert run.control.wait_paused(10)
        begins.append(run.control.status()["tick"])
    # each wire runs 5 ticks (1-5, 6-10, 11-15): the next begins in ticks 6 and 11
    assert begins == [6, 11]
    assert "the next wire begins" in run.control.status()["reason"]
    run.control.resume()
    assert run.join().status is Status.SUCCESS
    board.unregister_key("/wires")
