"""Tick log: what a run records, read back, summarised and shown at any tick."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status

from pinsert.base.clock import SimClock
from pinsert.base.errors import ConfigError
from pinsert.bt import show
from pinsert.bt.loader import load_tree
from pinsert.bt.runner import Runner
from pinsert.bt.ticklog import TickLog, read, summarise

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "trees" / "demo.yaml"

FAILING = """pinsert_tree: 1
root:
  sequence:
    - {skill: set_value, name: Arm, ports: {value: 7, out: "{level}"}}
    - {skill: log_message, params: {message: "about to fail", level: warning}}
    - retry: 1
      child:
        sequence:
          - {skill: wait, params: {seconds: 0.02}}
          - {skill: check_value, name: Level ok, ports: {value: "{level}"}, params: {max: 5}}
"""


def run_logged(path: Path, log_path: Path, **kw) -> tuple:
    tree = load_tree(path, **kw)
    with TickLog(log_path, nodes=tree.nodes, meta={"tree": str(path)}) as tl:
        result = Runner(tree.root, SimClock(), 100, ticklog=tl).run()
    return tree, result, read(log_path)


def test_every_tick_is_one_json_line_after_a_header(tmp_path: Path) -> None:
    tree, result, data = run_logged(DEMO, tmp_path / "ticks.jsonl")
    lines = (tmp_path / "ticks.jsonl").read_text().splitlines()
    assert len(lines) == result.ticks + 2
    assert all(isinstance(json.loads(line), dict) for line in lines)
    assert data.header["pinsert_ticklog"] == 1
    assert len(data.nodes) == tree.node_count
    assert [r["tick"] for r in data.records] == list(range(1, result.ticks + 1))
    assert data.end == {
        "t": pytest.approx(result.time),
        "status": "SUCCESS",
        "ticks": result.ticks,
        "time": pytest.approx(result.time),
        "reason": "success",
    }
    root = data.nodes[0]
    assert root["parent"] is None and root["kind"] == "sequence" and root["loc"] == f"{DEMO}:22:7"
    assert all(n["parent"] < n["id"] for n in data.nodes[1:])


def test_records_hold_statuses_blackboard_writes_and_log_messages(tmp_path: Path) -> None:
    _, _, data = run_logged(DEMO, tmp_path / "ticks.jsonl")
    first = data.records[0]
    names = {n["id"]: n["name"] for n in data.nodes}
    statuses = {names[int(k)]: v for k, v in first["nodes"].items()}
    assert statuses["Start"] == "SUCCESS" and statuses["Arm"] == "SUCCESS" and statuses["Work"] == "RUNNING"
    assert first["bb"] == {"/armed": True}
    assert ["INFO", "pinsert.skills.LogMessage", "demo: starting"] in first["log"]
    written = [r for r in data.records if "/done" in r.get("bb", {})]
    assert [r["bb"]["/done"] for r in written] == [1, 2, 3]
    # a tick that only waits records only what it visited
    quiet = data.records[5]
    assert "bb" not in quiet and "log" not in quiet


def test_state_at_a_tick_and_show(tmp_path: Path) -> None:
    _, _, data = run_logged(DEMO, tmp_path / "ticks.jsonl")
    state = data.state_at(30)
    names = {n["name"]: n["id"] for n in data.nodes}
    assert state.tick == 30
    assert state.status[names["Work"]] == "RUNNING"
    assert state.status[names["Start"]] == "SUCCESS"
    shown = {k: v for k, v in state.blackboard.items() if "/_const/" not in k}
    assert shown == {"/armed": True, "/done": 1, "/cycles": 3, "/cycle_time": 0.2}  # inputs come from the header
    text = show.render_tree(data, 30)
    assert "tick 30 at t = 0.2900 s" in text
    assert "--> Work (wait) [*] -- 0.120 s to go" in text
    assert "-^- Cycles (repeat) [*] -- running [status: 1 success from 3]" in text
    assert "  /done       : 1" in text and "_const" not in text  # constants of ports are not shown


def test_summary_names_the_deepest_failing_leaf_and_its_feedback(tmp_path: Path) -> None:
    tree_file = tmp_path / "fails.yaml"
    tree_file.write_text(FAILING)
    _, result, data = run_logged(tree_file, tmp_path / "ticks.jsonl")
    assert result.status == Status.FAILURE
    text = show.summary(data)
    assert "outcome: FAILURE (failure)" in text
    assert f"failed at: Level ok (check_value), {tree_file}:10:14: 7 is above the maximum 5" in text
    assert "path: Sequence > Retry > Sequence > Level ok" in text
    assert "pinsert.skills.LogMessage: about to fail" in text


def test_big_values_are_summarised() -> None:
    image = np.zeros((244, 320), np.uint8)
    image[10, 10] = 200
    assert summarise(image) == {"array": [244, 320], "dtype": "uint8", "min": 0, "max": 200}
    assert summarise(np.array([1.5, 2.5])) == [1.5, 2.5]
    assert summarise(list(range(100)))[-1] == "... 84 more"
    assert summarise("x" * 1000).endswith("...") and len(summarise("x" * 1000)) == 203
    assert summarise(float("nan")) == "nan"
    assert summarise(Status.RUNNING) == "RUNNING"


def test_logging_is_restored_after_the_run(tmp_path: Path) -> None:
    logger = logging.getLogger("pinsert")
    before = (logger.level, list(logger.handlers))
    run_logged(DEMO, tmp_path / "ticks.jsonl")
    assert (logger.level, list(logger.handlers)) == before


def test_not_a_tick_log_is_a_clear_error(tmp_path: Path) -> None:
    f = tmp_path / "x.jsonl"
    f.write_text('{"hello": 1}\n')
    with pytest.raises(ConfigError, match=r"x.jsonl:1:1: not a pinsert tick log"):
        read(f)
    f.write_text('{"pinsert_ticklog": 1, "nodes": []}\nnot json\n{"tick": 1}\n')
    with pytest.raises(ConfigError, match=r"x.jsonl:2:1: not a tick log line"):
        read(f)
    with pytest.raises(ConfigError, match="no such tick log"):
        read(tmp_path / "missing.jsonl")


def test_a_log_cut_short_by_a_kill_still_reads(tmp_path: Path) -> None:
    run_logged(DEMO, tmp_path / "ticks.jsonl")
    text = (tmp_path / "ticks.jsonl").read_text().splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_text("".join(text[:11]) + text[11][:20])
    partial = read(cut)
    assert partial.ticks == 10 and partial.end is None
    assert "outcome: unknown" in show.summary(partial)
