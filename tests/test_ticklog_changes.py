"""The tick log records only what changed, and what it records rebuilds every node's state at every tick.

The truth here is the tree itself, read after every tick by a post-tick handler: the log is
replayed record by record and compared with it, for random trees with halts, resets and
pre-emptions (the changes a writer that looks only at visited nodes would miss), and for the
real procedure tree on the simulated cell.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import py_trees
import pytest
from conftest import Scripted
from py_trees.common import ParallelPolicy, Status

from pinsert.base.clock import SimClock
from pinsert.bt.nodes import Timeout
from pinsert.bt.runner import Runner
from pinsert.bt.ticklog import TickLog, read, structure
from pinsert.bt.values import message


def _random_tree(rng: random.Random, depth: int = 0) -> py_trees.behaviour.Behaviour:
    if depth >= 3 or rng.random() < 0.3:
        script = "".join(rng.choice("RRRSF") for _ in range(rng.randint(1, 6)))
        return Scripted(name=f"L{rng.randrange(10**6)}", script=script)
    kids = [_random_tree(rng, depth + 1) for _ in range(rng.randint(1, 3))]
    kind = rng.choice(["seq", "reactive_seq", "sel", "reactive_sel", "par", "retry", "timeout"])
    name = f"{kind}{rng.randrange(10**6)}"
    if kind == "seq":
        return py_trees.composites.Sequence(name=name, memory=True, children=kids)
    if kind == "reactive_seq":
        return py_trees.composites.Sequence(name=name, memory=False, children=kids)
    if kind == "sel":
        return py_trees.composites.Selector(name=name, memory=True, children=kids)
    if kind == "reactive_sel":
        return py_trees.composites.Selector(name=name, memory=False, children=kids)
    if kind == "par":
        return py_trees.composites.Parallel(name=name, policy=ParallelPolicy.SuccessOnOne(), children=kids)
    child = kids[0] if len(kids) == 1 else py_trees.composites.Sequence(name=name + "s", memory=True, children=kids)
    if kind == "retry":
        return py_trees.decorators.Retry(name=name, child=child, num_failures=2)
    return Timeout(name=name, child=child, duration=0.004)


def _check_log_against_truth(root: py_trees.behaviour.Behaviour, clock: Any, path: Path, **run: Any) -> int:
    order, _ = structure(root)
    truth: list[tuple[list[str], list[str]]] = []

    def snapshot(_: Runner) -> None:
        truth.append(([n.status.value for n in order], [message(n.feedback_message) for n in order]))

    runner = Runner(root, clock, 1000.0, post_tick=[snapshot], ticklog=TickLog(path), **run)
    runner.run()
    data = read(path)
    status = {i: Status.INVALID.value for i in range(len(order))}
    feedback = {i: "" for i in range(len(order))}
    assert len(data.records) == len(truth)
    for rec, (want_status, want_feedback) in zip(data.records, truth, strict=True):
        status.update({int(k): v for k, v in rec.get("nodes", {}).items()})
        feedback.update({int(k): v for k, v in rec.get("feedback", {}).items()})
        assert [status[i] for i in range(len(order))] == want_status, f"tick {rec['tick']}"
        assert [feedback[i] for i in range(len(order))] == want_feedback, f"tick {rec['tick']}"
    return len(truth)


@pytest.mark.parametrize("seed", range(12))
def test_random_trees_with_halts_replay_to_the_trees_own_state(tmp_path: Path, seed: int) -> None:
    rng = random.Random(seed)
    root = py_trees.composites.Sequence(name="root", memory=True, children=[_random_tree(rng) for _ in range(3)])
    for node in root.iterate():
        if isinstance(node, Timeout):
            node.setup(clock=None)
    clock = SimClock()
    for node in root.iterate():
        if isinstance(node, Timeout):
            node.clock = clock
    ticks = _check_log_against_truth(root, clock, tmp_path / "t.jsonl", max_ticks=60, setup=False)
    assert ticks >= 1


def test_the_procedure_tree_on_the_simulated_cell_replays_to_its_own_state(tmp_path: Path) -> None:
    from pinsert.base.resources import installed
    from pinsert.bt.loader import load_tree
    from pinsert.hal.cellconfig import open_cell

    py_trees.blackboard.Blackboard.clear()
    tree = load_tree(Path(__file__).resolve().parents[1] / "trees" / "insert_pin.yaml")
    with open_cell(installed("cell", "sim"), seed=1) as cell:
        ticks = _check_log_against_truth(tree.root, cell.clock, tmp_path / "p.jsonl", cell=cell, max_ticks=2500,
                                         own_cell=False)
    assert ticks == 2500


def test_a_second_log_of_the_same_tree_sees_its_stops_and_close_unwraps(tmp_path: Path) -> None:
    root = py_trees.composites.Selector(name="root", memory=False, children=[
        Scripted(name="hi", script="FFS"), Scripted(name="lo", script="RRRR")])
    first = TickLog(tmp_path / "a.jsonl")
    first.begin(root)  # never closed: a run that died
    _check_log_against_truth(root, SimClock(), tmp_path / "b.jsonl", max_ticks=5, setup=False)
    first.close()
    assert all("stop" not in node.__dict__ for node in root.iterate())
