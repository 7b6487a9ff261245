"""Loader: good fixture files build, bad ones report exactly the expected FILE:LINE:COL errors."""

from __future__ import annotations

import re
from pathlib import Path

import py_trees
import pytest
from conftest import BREADCRUMBS
from py_trees.common import Status

from pinsert.base.clock import SimClock
from pinsert.base.errors import ConfigError
from pinsert.bt.loader import Guard, Timeout, load_tree, validate
from pinsert.bt.runner import Runner

FIXTURES = Path(__file__).parent / "fixtures" / "trees"
BAD = sorted((FIXTURES / "bad").glob("*.yaml"))
GOOD = sorted((FIXTURES / "good").glob("*.yaml"))
REPO = Path(__file__).resolve().parent.parent


def expected_errors(path: Path) -> list[str]:
    """The '# error: [FILE:]LINE:COL: message' lines at the end of a bad fixture, as full strings."""
    out = []
    for line in path.read_text().splitlines():
        m = re.match(r"# error: (.*)$", line)
        if not m:
            continue
        text = m.group(1).replace("{here}", str(path.parent))
        if text[0].isdigit():
            out.append(f"{path}:{text}")
        else:
            out.append(f"{path.parent / text}")
    return out


def run(tree, hz: float = 100.0, **kw):
    clock = SimClock()
    return Runner(tree.root, clock, hz, **kw).run(), clock


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_fixture_reports_exactly_the_expected_errors(path: Path) -> None:
    want = expected_errors(path)
    assert want, f"{path} has no '# error:' lines"
    got = [str(e) for e in validate(path)]
    assert got == want
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    if "\ninputs:" not in path.read_text():  # load_tree also wants every required input given
        assert [str(e) for e in info.value.errors] == want
        assert str(info.value) == "\n".join(want)


@pytest.mark.parametrize("path", [*GOOD, REPO / "trees" / "demo.yaml"], ids=lambda p: p.stem)
def test_good_fixture_validates_and_loads(path: Path) -> None:
    assert validate(path) == []
    tree = load_tree(path)
    assert tree.node_count == sum(1 for _ in tree.root.iterate())
    assert all(n.id in tree.nodes for n in tree.root.iterate())


def test_loaded_tree_is_made_of_plain_py_trees_nodes() -> None:
    tree = load_tree(FIXTURES / "good" / "everything.yaml")
    kinds = {type(n) for n in tree.root.iterate()}
    for cls in (
        py_trees.composites.Sequence,
        py_trees.composites.Selector,
        py_trees.composites.Parallel,
        py_trees.decorators.Retry,
        py_trees.decorators.Repeat,
        py_trees.decorators.Inverter,
        py_trees.decorators.FailureIsSuccess,
        py_trees.decorators.SuccessIsFailure,
        py_trees.decorators.OneShot,
        Timeout,
        Guard,
    ):
        assert cls in kinds, cls
    memories = {n.name: n.memory for n in tree.root.iterate() if isinstance(n, py_trees.composites.Selector)}
    assert set(memories.values()) == {False}  # `memory: false` and reactive_fallback


def test_everything_runs_and_subtree_instances_keep_their_own_namespace() -> None:
    tree = load_tree(FIXTURES / "good" / "everything.yaml")
    result, _ = run(tree)
    assert result.status == Status.SUCCESS
    bb = py_trees.blackboard.Blackboard.storage
    assert bb["/first_total"] == 1  # remapped out of the instance 'First'
    assert bb["/second_total"] == 5  # remapped, with the constant step 5
    assert bb["/counter/total"] == 1  # the unnamed instance: its own namespace
    assert bb["/First/private"] == 1 and bb["/Second/private"] == 5 and bb["/counter/private"] == 1
    assert bb["/copy"] == "hello"


def test_tree_inputs_reach_ports_params_and_decorators() -> None:
    demo = REPO / "trees" / "demo.yaml"
    tree = load_tree(demo, inputs={"cycles": 5, "cycle_time": 0.1})
    assert tree.inputs == {"cycles": 5, "cycle_time": 0.1}
    result, clock = run(tree, hz=1000)
    assert result.status == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.storage["/done"] == 5
    assert clock.now() == pytest.approx(5 * 0.1 + 0.05, abs=0.01)


def test_an_input_changes_the_outcome() -> None:
    tree = load_tree(FIXTURES / "good" / "everything.yaml", inputs={"label": "bye"})
    result, _ = run(tree)
    assert result.status == Status.FAILURE


def test_bad_inputs_from_the_caller_are_load_errors() -> None:
    demo = REPO / "trees" / "demo.yaml"
    with pytest.raises(ConfigError) as info:
        load_tree(demo, inputs={"cycels": 2, "cycle_time": "slow"})
    messages = [e.message for e in info.value.errors]
    assert (
        "unknown tree input 'cycels' given (did you mean 'cycles'?); the caller gives: cycels, cycle_time; "
        "this tree declares: cycles (int), cycle_time (float) (declare 'cycels' under 'inputs', or do not give it)"
        in messages
    )
    assert "tree input 'cycle_time' must be float, got a string 'slow'" in messages
    assert all(str(e).startswith(f"{demo}:") for e in info.value.errors)


def test_a_required_input_must_be_given_to_load_but_not_to_validate(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\ninputs:\n  secs: {type: float}\nroot: {skill: wait, params: {seconds: '{secs}'}}\n")
    assert validate(f) == []
    with pytest.raises(ConfigError, match=r"t.yaml:3:3: tree input 'secs' \(float\) is required and was not given"):
        load_tree(f)
    tree = load_tree(f, inputs={"secs": 2})  # an integer is taken for a float
    result, clock = run(tree)
    assert result.status == Status.SUCCESS and clock.now() == pytest.approx(2.0, abs=0.02)


def test_retry_n_retries_n_times_after_the_first_failure(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\nroot: {retry: 2, child: {skill: t_scripted, name: A, params: {script: FFS}}}\n")
    result, _ = run(load_tree(f))
    assert result.status == Status.SUCCESS
    assert [b for b in BREADCRUMBS if ".update" in b] == ["A.update->FAILURE", "A.update->FAILURE", "A.update->SUCCESS"]
    BREADCRUMBS.clear()
    f.write_text("pinsert_tree: 1\nroot: {retry: 1, child: {skill: t_scripted, name: A, params: {script: FFS}}}\n")
    result, _ = run(load_tree(f))
    assert result.status == Status.FAILURE


def test_guard_preempts_its_running_child_when_the_condition_stops_holding(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        """pinsert_tree: 1
root:
  sequence:
    - {skill: set_value, ports: {value: true, out: "{armed}"}}
    - parallel:
        - sequence:
            - {skill: wait, params: {seconds: 0.05}}
            - {skill: set_value, ports: {value: false, out: "{armed}"}}
        - guard: {skill: check_value, ports: {value: "{armed}", expected: true}}
          child: {skill: t_scripted, name: Work, params: {script: R}}
"""
    )
    result, clock = run(load_tree(f))
    assert result.status == Status.FAILURE
    assert "Work.terminate(INVALID)" in BREADCRUMBS
    assert clock.now() == pytest.approx(0.05, abs=0.011)


def test_timeout_runs_on_the_tree_clock_not_wall_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\nroot: {timeout: 30, child: {skill: t_scripted, name: Slow, params: {script: R}}}\n")
    tree = load_tree(f)
    monkeypatch.setattr("time.sleep", lambda s: pytest.fail("the runner slept on a simulated clock"))
    result, clock = run(tree, hz=10)
    assert result.status == Status.FAILURE
    assert 30.0 < clock.now() <= 30.2  # 30 s of simulated time, in no wall time
    assert BREADCRUMBS[-2:] == ["Slow.terminate(INVALID)", "Slow.shutdown"]


def test_constants_on_input_ports_are_typed_from_yaml(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        "pinsert_tree: 1\nroot:\n  sequence:\n"
        "    - {skill: t_read_float, ports: {x: 2, y: '{y}'}}\n"
        "    - {skill: t_read_text, ports: {text: '3'}}\n"
    )
    result, _ = run(load_tree(f))
    assert result.status == Status.SUCCESS
    value = py_trees.blackboard.Blackboard.storage["/y"]
    assert value == 2.0 and isinstance(value, float)


def test_several_errors_of_one_file_come_together_sorted() -> None:
    errors = validate(FIXTURES / "bad" / "bad_params.yaml")
    assert len(errors) == 5
    lines = [e.location.line for e in errors if e.location]
    assert lines == sorted(lines)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    errors = validate(tmp_path / "nope.yaml")
    assert [e.message for e in errors] == [f"no such file: {tmp_path / 'nope.yaml'}"]


def test_an_included_file_that_is_missing_is_reported_at_the_include(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\ninclude:\n  - lib.yaml\nroot: {skill: succeed}\n")
    assert [str(e) for e in validate(f)] == [f"{f}:3:5: included file not found: {tmp_path / 'lib.yaml'}"]


def test_for_each_runs_the_child_once_per_item(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        """pinsert_tree: 1
inputs:
  wires: {type: list, default: [3, 5, 7]}
root:
  sequence:
    - name: Every wire
      for_each: {items: "{wires}", item: "{hole}"}
      child: {skill: count, ports: {count: "{n}"}}
    - {skill: check_value, ports: {value: "{n}", expected: 3}}
    - {skill: check_value, ports: {value: "{hole}", expected: 7}}
"""
    )
    result, _ = run(load_tree(f))
    assert result.status == Status.SUCCESS
    # an empty list: the child never runs, so '{n}' is never written and reading it ends the run
    py_trees.blackboard.Blackboard.clear()
    result, _ = run(load_tree(f, inputs={"wires": []}))
    assert result.status == Status.FAILURE
    assert result.reason == "check_value: Input port 'value' (mapped to '/n') has no data available."


def test_for_each_needs_keys(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\nroot:\n  for_each: {items: [1, 2], item: '{x}'}\n  child: {skill: succeed}\n")
    assert [str(e) for e in validate(f)] == [
        f"{f}:3:21: 'items' of for_each must be a blackboard key, written \"{{key}}\" "
        '(for_each: {items: "{list_key}", item: "{item_key}"})'
    ]
