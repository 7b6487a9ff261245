"""Runner: tick order, handlers, every kind of stop halts the tree and closes the cell."""

from __future__ import annotations

import py_trees
import pytest
from conftest import BREADCRUMBS, Scripted
from py_trees.common import Status

from pinsert.base.clock import SimClock, WallClock
from pinsert.base.errors import SafetyStop
from pinsert.bt.runner import Runner


class FakeCell:
    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.closed = 0

    def close(self) -> None:
        self.closed += 1


def seq(*children: py_trees.behaviour.Behaviour, memory: bool = True) -> py_trees.composites.Sequence:
    return py_trees.composites.Sequence(name="Root", memory=memory, children=list(children))


def test_tick_order_with_pre_and_post_handlers() -> None:
    root = seq(Scripted(name="A", script="RS"), Scripted(name="B", script="S"))
    result = Runner(
        root,
        SimClock(),
        10,
        pre_tick=[lambda r: BREADCRUMBS.append(f"pre{r.ticks + 1}")],
        post_tick=[lambda r: BREADCRUMBS.append(f"post{r.ticks}")],
    ).run()
    assert result.status == Status.SUCCESS and result.reason == "success" and result.ticks == 2
    assert BREADCRUMBS == [
        "pre1",
        "A.initialise",
        "A.update->RUNNING",
        "post1",
        "pre2",
        "A.update->SUCCESS",
        "A.terminate(SUCCESS)",
        "B.initialise",
        "B.update->SUCCESS",
        "B.terminate(SUCCESS)",
        "post2",
        "A.shutdown",
        "B.shutdown",
    ]


def test_tick_limit_halts_the_running_behaviour() -> None:
    clock = SimClock()
    result = Runner(seq(Scripted(name="A", script="R")), clock, 100, max_ticks=5).run()
    assert (result.status, result.reason, result.ticks) == (Status.RUNNING, "tick limit", 5)
    assert BREADCRUMBS[-2:] == ["A.terminate(INVALID)", "A.shutdown"]
    assert clock.now() == pytest.approx(0.04)  # ticks at 0, 0.01, ... 0.04


def test_time_limit_on_the_simulated_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("time.sleep", lambda s: pytest.fail("slept on a simulated clock"))
    clock = SimClock()
    result = Runner(seq(Scripted(name="A", script="R")), clock, 1000, max_time=2.0).run()
    assert result.reason == "time limit"
    assert result.ticks == 2000
    assert result.time == pytest.approx(2.0)
    assert "A.terminate(INVALID)" in BREADCRUMBS


def test_runner_advances_the_simulated_clock_one_period_a_tick() -> None:
    clock = SimClock()
    seen: list[float] = []
    Runner(seq(Scripted(name="A", script="RRRS")), clock, 50, pre_tick=[lambda r: seen.append(clock.now())]).run()
    assert seen == pytest.approx([0.0, 0.02, 0.04, 0.06])


def test_ctrl_c_halts_the_tree_and_closes_the_cell() -> None:
    clock = SimClock()
    cell = FakeCell(clock)

    def interrupt(runner: Runner) -> None:
        if runner.ticks == 3:
            raise KeyboardInterrupt

    result = Runner(seq(Scripted(name="A", script="R")), clock, 100, cell=cell, pre_tick=[interrupt]).run()
    assert (result.status, result.reason, result.ticks) == (Status.INVALID, "interrupted", 3)
    assert "A.terminate(INVALID)" in BREADCRUMBS
    assert cell.closed == 1


def test_a_handler_can_stop_the_run() -> None:
    def watchdog(runner: Runner) -> None:
        if runner.ticks >= 2:
            runner.request_stop("force limit exceeded")

    result = Runner(seq(Scripted(name="A", script="R")), SimClock(), 100, pre_tick=[watchdog]).run()
    assert (result.status, result.reason, result.ticks) == (Status.FAILURE, "force limit exceeded", 2)
    assert "A.terminate(INVALID)" in BREADCRUMBS


def test_a_device_error_during_a_tick_ends_the_run_cleanly() -> None:
    class Breaks(Scripted):
        def update(self) -> Status:
            if self._i >= 2:
                raise SafetyStop("robot", "e-stop pressed")
            return super().update()

    clock = SimClock()
    cell = FakeCell(clock)
    result = Runner(seq(Breaks(name="A", script="R")), clock, 100, cell=cell).run()
    assert result.status == Status.FAILURE
    assert result.reason == "robot: e-stop pressed"
    assert result.ticks == 3
    assert "A.terminate(INVALID)" in BREADCRUMBS and cell.closed == 1


def test_a_bug_in_a_skill_still_halts_and_closes_then_propagates() -> None:
    class Buggy(Scripted):
        def update(self) -> Status:
            if self._i >= 1:
                raise ZeroDivisionError("oops")
            return super().update()

    clock = SimClock()
    cell = FakeCell(clock)
    with pytest.raises(ZeroDivisionError):
        Runner(seq(Buggy(name="A", script="R")), clock, 100, cell=cell).run()
    assert "A.terminate(INVALID)" in BREADCRUMBS and cell.closed == 1


def test_the_cell_is_set_up_into_every_skill_and_left_open_when_not_owned() -> None:
    from conftest import UsesCell

    clock = SimClock()
    cell = FakeCell(clock)
    result = Runner(seq(UsesCell(name="U")), clock, 100, cell=cell, own_cell=False).run()
    assert result.ok
    assert cell.closed == 0


def test_failure_of_the_tree_ends_the_run() -> None:
    result = Runner(seq(Scripted(name="A", script="RF"), Scripted(name="B")), SimClock(), 100).run()
    assert (result.status, result.reason, result.ticks) == (Status.FAILURE, "failure", 2)
    assert "B.initialise" not in BREADCRUMBS


def test_wall_clock_runs_are_paced() -> None:
    clock = WallClock()
    result = Runner(seq(Scripted(name="A", script="RRS")), clock, 200).run()
    assert result.ok and result.ticks == 3
    assert result.time >= 0.0099  # two periods of 5 ms were waited for


def test_bad_tick_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="tick_hz must be > 0"):
        Runner(seq(Scripted(name="A")), SimClock(), 0)


def test_running_leaves_match_a_walk_of_the_tree_at_every_tick() -> None:
    """The runner's list of running leaves is what a walk of the whole tree finds, in its order."""
    par = py_trees.composites.Parallel(
        name="P", policy=py_trees.common.ParallelPolicy.SuccessOnAll(),
        children=[Scripted(name="A", script="RRS"), Scripted(name="B", script="RRRRS")])
    root = seq(Scripted(name="C", script="RS"), par, py_trees.composites.Selector(
        name="Sel", memory=False, children=[Scripted(name="D", script="FFFF"), Scripted(name="E", script="RRS")]))
    seen: list[list[str]] = []

    def check(r: Runner) -> None:
        walk = [n for n in r.root.iterate() if not n.children and n.status == Status.RUNNING]
        fast = r.running_leaves()
        assert [n.name for n in fast] == [n.name for n in walk]
        seen.append([n.name for n in fast])

    result = Runner(root, SimClock(), 100, pre_tick=[check], post_tick=[check]).run()
    assert result.ok
    assert ["A", "B"] in seen and ["B"] in seen and ["E"] in seen


class _Waiter(py_trees.behaviour.Behaviour):
    """RUNNING until its clock reaches 'until' (declaring the wait), then SUCCESS; counts its updates."""

    def __init__(self, name: str, clock: SimClock, until: float, declare: bool = True) -> None:
        super().__init__(name=name)
        self.clock, self.until, self.updates = clock, until, 0
        if declare:
            self.tick_needed = lambda: self.clock.now() >= self.until  # type: ignore[method-assign]

    def update(self) -> Status:
        self.updates += 1
        BREADCRUMBS.append(f"{self.name}@{self.clock.now():.3f}")
        return Status.SUCCESS if self.clock.now() >= self.until else Status.RUNNING


def _skip_tree(clock: SimClock, declare: bool = True) -> py_trees.behaviour.Behaviour:
    from pinsert.bt.nodes import Timeout

    par = py_trees.composites.Parallel(name="P", policy=py_trees.common.ParallelPolicy.SuccessOnAll(), children=[
        _Waiter("A", clock, 0.0305, declare), _Waiter("B", clock, 0.0512, declare)])
    t = Timeout(name="T", child=_Waiter("C", clock, 1.0, declare), duration=0.0207)
    t.clock = clock
    sel = py_trees.composites.Selector(name="S", memory=True, children=[t, _Waiter("D", clock, 0.0900, declare)])
    return seq(par, Scripted(name="E", script="RS"), sel)


@pytest.mark.parametrize("declare", [True, False])
def test_skipping_idle_ticks_changes_no_outcome_and_no_tick_number(declare: bool) -> None:
    """Every handler call and every update that does something happens at the same tick and time in both modes."""
    runs = []
    for skip in (False, True):
        BREADCRUMBS.clear()
        clock = SimClock()
        calls: list[tuple[str, int, float]] = []
        runner = Runner(_skip_tree(clock, declare), clock, 1000, skip_idle=skip,
                        pre_tick=[lambda r, c=calls: c.append(("pre", r.ticks, round(r.clock.now(), 6)))],
                        post_tick=[lambda r, c=calls: c.append(("post", r.ticks, round(r.clock.now(), 6)))])
        result = runner.run()
        last: dict[str, str] = {}
        for crumb in BREADCRUMBS:  # each waiter's last update, and every other crumb in order
            name = crumb.split("@")[0]
            last[name] = crumb
        done = [c for c in BREADCRUMBS if "@" not in c]
        runs.append((result, calls, done, sorted(last.values()), runner.skipped))
    (r0, calls0, done0, last0, skipped0), (r1, calls1, done1, last1, skipped1) = runs
    assert (r1.status, r1.ticks, r1.time, r1.reason) == (r0.status, r0.ticks, r0.time, r0.reason)
    assert r0.ok and calls1 == calls0 and done1 == done0 and last1 == last0
    assert skipped0 == 0
    assert (skipped1 > 50) if declare else (skipped1 == 0)


def test_a_wait_declaration_that_raises_ticks_the_tree_instead_of_ending_the_run() -> None:
    """A declaration is only a question: its error is the tick's to meet (the run does not stop on it)."""
    clock = SimClock()
    boom = _Waiter("W", clock, 1.0)

    def raising() -> bool:
        if clock.now() >= 0.0205:
            raise SafetyStop("axis", "lost")
        return False

    boom.tick_needed = raising  # type: ignore[method-assign]
    result = Runner(seq(boom), clock, 1000, skip_idle=True, max_ticks=40).run()
    assert result.reason == "tick limit"
    assert boom.updates == 1 + (40 - 21)  # tick 1; ticks 2-21 (t < 0.0205) skipped; every tick from 22 on
