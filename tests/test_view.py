"""pinsert view without a browser: the tick log's index against the log's own reader, the server, the CLI.

The index reads ordinary tick lines without JSON and rebuilds states from checkpoints; the
tick log's reader (:func:`pinsert.bt.ticklog.read`) parses every line and replays from the
start. Every tick's state must agree between the two.
"""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from pinsert.app.view import index as view_index
from pinsert.app.view.index import RunIndex
from pinsert.app.view.server import View, ViewServer
from pinsert.base.clock import SimClock
from pinsert.base.errors import ConfigError
from pinsert.bt.loader import load_tree
from pinsert.bt.runner import Runner
from pinsert.bt.ticklog import TickLog, read

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "trees" / "demo.yaml"

FAILING = """pinsert_tree: 1
root:
  sequence:
    - {skill: set_value, name: Arm, ports: {value: 7, out: "{level}"}}
    - fallback:
        - {skill: check_value, name: Already low, ports: {value: "{level}"}, params: {max: 1}}
        - {skill: wait, name: Settle, params: {seconds: 0.03}}
    - retry: 1
      child:
        sequence:
          - {skill: wait, params: {seconds: 0.02}}
          - {skill: check_value, name: Level ok, ports: {value: "{level}"}, params: {max: 5}}
"""


def logged(tree_file: Path, log_path: Path) -> Path:
    tree = load_tree(tree_file)
    with TickLog(log_path, nodes=tree.nodes, meta={"tree": str(tree_file)}) as tl:
        Runner(tree.root, SimClock(), 100, ticklog=tl).run()
    return log_path


@pytest.fixture
def demo_log(tmp_path: Path) -> Path:
    return logged(DEMO, tmp_path / "ticks.jsonl")


@pytest.fixture
def failing_log(tmp_path: Path) -> Path:
    tree = tmp_path / "failing.yaml"
    tree.write_text(FAILING)
    return logged(tree, tmp_path / "ticks.jsonl")


@pytest.mark.parametrize("every", [1, 3, 1000])
def test_every_tick_state_agrees_with_the_logs_reader(demo_log: Path, monkeypatch: pytest.MonkeyPatch,
                                                      every: int) -> None:
    monkeypatch.setattr(view_index, "CHECKPOINT_EVERY", every)
    data = read(demo_log)
    ix = RunIndex.open(demo_log)
    assert len(ix.ticks) == data.ticks and ix.end == data.end
    for rec in data.records:
        want = data.state_at(rec["tick"])
        got = ix.state(rec["tick"])
        assert got["tick"] == want.tick and got["t"] == want.t
        assert dict(enumerate(got["status"])) == want.status
        assert got["feedback"] == {str(k): v for k, v in want.feedback.items()}
        assert got["blackboard"] == want.blackboard
        assert set(got["visited"]) == want.visited


def test_transitions_spans_and_failures(failing_log: Path) -> None:
    data = read(failing_log)
    ix = RunIndex.open(failing_log)
    names = [n["name"] for n in data.nodes]
    # every status change of the log, in order, and nothing else
    changes = [(r["tick"], int(k), v) for r in data.records for k, v in r.get("nodes", {}).items()]
    assert [(t, n, new) for t, _, n, _, new in ix.transitions] == changes
    # the check that failed at once in a fallback chose a branch; the retried check failed, twice
    failed = [(f["name"], f["tick"]) for f in ix.failures]
    assert [name for name, _ in failed] == ["Level ok", "Level ok"]
    assert "Already low" not in [name for name, _ in failed]
    level_ok = names.index("Level ok")
    assert all(data.state_at(t).status[level_ok] == "FAILURE" for _, t in failed)
    waits = [s for s in ix.spans if names[s.node] == "Settle"]
    assert len(waits) == 1 and waits[0].outcome == "SUCCESS"
    assert waits[0].t1 - waits[0].t0 == pytest.approx(0.03, abs=0.011)
    rows = ix.transition_rows(tick=ix.last_tick, include="level ok", hide_idle=True)["rows"]
    assert rows and {r["node"] for r in rows} == {level_ok} and all(r["to"] != "INVALID" for r in rows)
    all_rows = ix.transition_rows(tick=ix.last_tick, exclude="level", hide_idle=False, around=10_000)
    assert all("level" not in names[r["node"]].lower() for r in all_rows["rows"])
    assert any(r["to"] == "INVALID" for r in all_rows["rows"])


def test_a_growing_log_indexes_as_the_whole(demo_log: Path, tmp_path: Path) -> None:
    raw = demo_log.read_bytes()
    growing = tmp_path / "growing" / "ticks.jsonl"
    growing.parent.mkdir()
    cut = len(raw) // 2 + 7  # mid-line: the half line waits for its end
    growing.write_bytes(raw[:cut])
    ix = RunIndex.open(growing.parent)
    first = len(ix.ticks)
    with growing.open("ab") as fh:
        fh.write(raw[cut:])
    assert ix.refresh() and not ix.refresh()
    whole = RunIndex.open(demo_log)
    assert 0 < first < len(ix.ticks) == len(whole.ticks)
    assert list(ix.offsets) == list(whole.offsets) and ix.transitions == whole.transitions
    assert ix.state(ix.last_tick) == whole.state(whole.last_tick)


def test_hostile_logs(demo_log: Path, tmp_path: Path) -> None:
    lines = demo_log.read_bytes().splitlines(keepends=True)
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(b"".join(lines[:5]) + b'{"tick": oops\n' + b"[1, 2]\n" + b"".join(lines[5:-1]) + lines[-1][:10])
    ix = RunIndex.open(bad)
    assert len(ix.ticks) == len(lines) - 2 and ix.end is None  # every tick; the broken lines and the cut end left out
    not_a_log = tmp_path / "notes.jsonl"
    not_a_log.write_text('{"hello": 1}\n')
    with pytest.raises(ConfigError, match="not a tick log") as exc:
        RunIndex.open(not_a_log)
    assert str(exc.value.errors[0]).startswith(f"{not_a_log}:1")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no tick log"):
        RunIndex.open(tmp_path / "empty")


def get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, b""


def test_the_server_answers_one_tick_and_nothing_outside_the_run(failing_log: Path, tmp_path: Path) -> None:
    (tmp_path / "secret.txt").write_text("no")
    view = View(failing_log.parent)
    view.wait_details()
    with ViewServer(view, 0) as server:
        assert server.url.startswith("http://127.0.0.1:")
        status, body = get(server.url + "api/meta")
        meta = json.loads(body)
        assert status == 200 and [n["name"] for n in meta["nodes"]] == [n["name"] for n in read(failing_log).nodes]
        level_ok = next(n for n in meta["nodes"] if n["name"] == "Level ok")
        file, line, _ = level_ok["loc"].rsplit(":", 2)
        assert file == str(failing_log.parent / "failing.yaml")
        assert int(line) == next(i for i, text in enumerate(FAILING.splitlines(), 1) if "Level ok" in text)
        assert {"port": "value", "dir": "in", "key": "/level"} in level_ok["ports"]
        tick = meta["failures"][0]["tick"]
        state = json.loads(get(server.url + f"api/state?tick={tick}")[1])
        assert state["status"][level_ok["id"]] == "FAILURE" and state["blackboard"]["/level"] == 7
        assert get(server.url + "api/state?tick=soon")[0] == 400
        assert get(server.url + "file/..%2F..%2Fsecret.txt")[0] == 404
        assert get(server.url + "static/../../view/server.py")[0] == 404
        assert get(server.url + "static/view.js")[0] == 200


def test_cli_prints_its_address_and_refuses_bad_input(failing_log: Path, tmp_path: Path) -> None:
    cmd = [sys.executable, "-c", "import sys; from pinsert.app.cli import main; sys.exit(main(sys.argv[1:]))", "view"]
    missing = subprocess.run([*cmd, str(tmp_path / "nothing")], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "no such file or directory" in missing.stderr
    assert "Traceback" not in missing.stderr
    junk = tmp_path / "junk.jsonl"
    junk.write_text("not json\n")
    bad = subprocess.run([*cmd, str(junk), "--port", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and f"{junk}:1" in bad.stderr and "Traceback" not in bad.stderr
    port = subprocess.run([*cmd, str(junk), "--port", "70000"], capture_output=True, text=True, timeout=60)
    assert port.returncode == 2 and "a port number 0-65535" in port.stderr
    proc = subprocess.Popen([*cmd, str(failing_log), "--port", "0"], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("pinsert view: http://127.0.0.1:"), line
        url = line.split()[2]
        assert get(url)[0] == 200 and b"pinsert view" in get(url)[1]
    finally:
        proc.terminate()
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()


def test_a_header_with_malformed_nodes_still_gives_an_outline(tmp_path: Path) -> None:
    log = tmp_path / "ticks.jsonl"
    header = {"pinsert_ticklog": 1, "nodes": [{"id": 0, "name": "root", "parent": None},
                                              {"id": 1, "name": "orphan", "parent": 7}, "junk",
                                              {"id": 3, "name": 5, "parent": True}]}
    log.write_text(json.dumps(header) + "\n" + '{"tick":1,"t":0.0,"status":"RUNNING","visited":[0],'
                   '"nodes":{"0":"RUNNING","9":"SUCCESS"}}\n')
    view = View(log)
    view.wait_details()
    nodes = view.outline()["nodes"]
    assert [n["parent"] for n in nodes] == [None, 0, 0, 0]  # every node hangs in the tree the page draws
    assert [n["name"] for n in nodes][:2] == ["root", "orphan"] and isinstance(nodes[3]["name"], str)
    assert view.index is not None and view.index.state(1)["status"] == ["RUNNING", "INVALID", "INVALID", "INVALID"]


def test_the_signal_trace_is_plotted_from_signals_jsonl(tmp_path: Path) -> None:
    """pinsert.app.trace's file: numbers and booleans become points, beams one signal each, junk is skipped."""
    from pinsert.app.view.runfiles import trace_signals

    lines = [{"pinsert_signals": 1, "hz": 100.0},
             {"t": 0.0, "tick": 1, "v": {"force1": 0.1, "robot.y": 40.0, "robot.y.state": "MOVING",
                                        "platform.beams": [False, True], "back_light": True}},
             "not json", {"t": "soon", "v": {"force1": 1.0}}, {"t": 0.01, "tick": 11, "v": {"force1": 2.5}}]
    (tmp_path / "signals.jsonl").write_text("\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines))
    got = trace_signals(tmp_path)
    assert got["trace: force1"] == [(0.0, 0.1), (0.01, 2.5)]
    assert got["trace: robot.y"] == [(0.0, 40.0)] and "trace: robot.y.state" not in got
    assert got["trace: platform.beams[1]"] == [(0.0, 1.0)] and got["trace: back_light"] == [(0.0, 1.0)]
    assert trace_signals(tmp_path / "nowhere") == {}
