"""``pinsert show``, failure first: the first failure, its consequences, the recovery, the filters, --follow.

The trees here run with no cell (milliseconds); the logs are the real writer's. Hostile logs
(cut short, corrupt, a black box index that is garbage) must give a message, never a traceback.
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from pathlib import Path

import pytest

from pinsert.app.cli import main
from pinsert.app.commands.show import when
from pinsert.base.errors import ConfigError
from pinsert.bt.show import Filters, follow_lines, summary
from pinsert.bt.ticklog import follow, read

RECOVERS = """pinsert_tree: 1
root:
  name: Root
  sequence:
    - {skill: set_value, name: Arm, ports: {value: 7, out: "{level}"}}
    - name: Level right
      fallback:
        - {skill: check_value, name: Already done, ports: {value: "{level}"}, params: {min: 100}}
        - name: First
          sequence:
            - {skill: wait, params: {seconds: 0.02}}
            - {skill: check_value, name: Level ok, ports: {value: "{level}"}, params: {max: 5}}
        - name: Second
          retry: 1
          child:
            name: Low enough
            sequence:
              - {skill: wait, params: {seconds: 0.01}}
              - {skill: log_message, params: {message: "trying the second way", level: warning}}
              - {skill: check_value, name: Level low, ports: {value: "{level}"}, params: {min: 10}}
"""


def _run(tmp_path: Path, text: str, name: str = "t") -> Path:
    tree = tmp_path / f"{name}.yaml"
    tree.write_text(text)
    out = tmp_path / f"run-{name}"
    main(["run", str(tree), "--no-cell", "--out", str(out)])
    return out / "ticks.jsonl"


def _show(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    status = main(["show", *args])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "internal error" not in cap.err, cap.err
    return status, cap.out, cap.err


@pytest.fixture
def recovers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    log = _run(tmp_path, RECOVERS)
    capsys.readouterr()
    return log


def test_the_first_failure_leads_with_its_tick_place_message_and_inputs(recovers: Path) -> None:
    text = summary(read(recovers))
    tree = recovers.parent.parent / "t.yaml"
    lines = text.splitlines()
    first = lines.index(next(x for x in lines if x.startswith("what went wrong")))
    assert lines[first] == "what went wrong, in causal order (3):"
    # the first failure is the first check, after the 20 ms wait at 1000 Hz: not the last one
    assert lines[first + 1] == f"  #1 failed at: Level ok (check_value), {tree}:12:16: 7 is above the maximum 5"
    assert lines[first + 2].startswith("     tick 21, t = 0.020 s")
    assert lines[first + 3] == "     path: Root > Level right > First > Level ok"
    assert lines[first + 4] == "     inputs: value = 7; unset (the port's default): expected"
    # its parent failed because of it, and is not a failure of its own
    assert lines[first + 5] == "     failed because of it (not new failures): First (sequence)"
    assert lines[first + 6].startswith("     then: fallback 'Level right' tried its next child 'Second': FAILURE")
    assert "  #2 (in the recovery of #1) failed at: Level low (check_value)" in text
    assert "then: retry 'Second' ran 'Low enough' again: FAILURE at tick" in text
    assert "  #3 (in the recovery of #2) failed at: Level low (check_value)" in text
    assert "then: nothing took it: the tree failed" in text
    # the composites that failed with it are never entries of their own
    assert not any(f"failed at: {name}" in text for name in ("Root", "Level right", "First", "Second"))
    # the check that chose the branch is not a failure
    assert f"  tick 1: Already done (check_value), {tree}:8:12: 7 is below the minimum 100; so 'Level right' tried " \
        "its next child 'First': FAILURE at tick 21" in text.split("branches chosen")[1]
    warned = "WARNING pinsert.skills.LogMessage: trying the second way"
    assert text.split("warnings and errors logged: 2\n")[1].startswith(f"  tick 31: {warned}\n  tick 42: {warned}\n")
    assert "outcome: FAILURE (failure)" in text and "wires inserted" not in text  # a tree, not a job


def test_filters(recovers: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _show(capsys, str(recovers), "--node", "First")
    assert status == 0 and "#1 failed at: Level ok" in out and "#2" not in out  # taken by First's parent
    _, out, _ = _show(capsys, str(recovers), "--node", "Level right > Second")
    assert "#1 failed" not in out and "#2 (in the recovery of #1)" in out and "#3" in out
    _, out, _ = _show(capsys, str(recovers), "--node", "log_message")  # a skill id: what it logged, no failure
    assert "none of the 3 failures passes the filters" in out and "warnings and errors logged: 2" in out
    _, out, _ = _show(capsys, str(recovers), "--from", "23", "--to", "0.04s")
    assert "#1 failed" not in out and "#2 (in the recovery of #1)" in out and "#3" not in out
    assert "what went wrong, in causal order (1 of 3):" in out
    _, out, _ = _show(capsys, str(recovers), "--errors")
    assert "WARNING" not in out and "errors logged: none" in out and "#3" in out
    status, _, err = _show(capsys, str(recovers), "--wire", "2")
    assert status == 2 and "--wire 2: no such wire" in err
    status, _, err = _show(capsys, str(recovers), "--from", "soon")
    assert status == 2 and "a tick (a whole number, 1200) or seconds of cell time with an 's' (12.5s)" in err


def test_from_and_to_take_ticks_or_seconds() -> None:
    assert when("1200") == 1200 and isinstance(when("1200"), int)
    assert when("12.5s") == 12.5 and when("3s") == 3.0 and isinstance(when("3s"), float)
    for bad in ("12.5", "-3", "s", "3 ticks", "1e3"):
        with pytest.raises(Exception, match="a tick"):
            when(bad)
    flt = Filters(start=10, stop=0.5)
    assert flt.in_window(10, 0.0) and not flt.in_window(9, 0.0) and not flt.in_window(20, 0.51)


def test_a_timeout_is_the_cause_and_the_node_it_halts_is_not_a_failure(tmp_path: Path) -> None:
    log = _run(tmp_path, """pinsert_tree: 1
root:
  name: Root
  fallback:
    - name: Quick
      timeout: 0.05
      child: {skill: wait, name: Slow, params: {seconds: 1.0}}
    - {skill: wait, name: Plan B, params: {seconds: 0.01}}
""")
    text = summary(read(log))
    assert "#1 failed at: Quick (timeout)" in text
    assert "halted (not failures): Slow (wait)" in text
    assert "then: fallback 'Root' tried its next child 'Plan B': SUCCESS at tick" in text
    assert "failed at: Slow" not in text and "(1):" in text


def test_follow_prints_the_same_as_the_log_is_written_and_waits_for_a_partial_line(
        recovers: Path, tmp_path: Path) -> None:
    whole = recovers.read_bytes()
    growing = tmp_path / "growing" / "ticks.jsonl"
    growing.parent.mkdir()
    growing.write_bytes(b"")
    cuts = [0, 40, len(whole) // 3, len(whole) // 3 + 7, 2 * len(whole) // 3 + 1, len(whole) - 5, len(whole)]

    def writer() -> None:  # the log arrives in pieces, cut in the middle of lines
        with growing.open("ab") as fh:
            for a, b in itertools.pairwise(cuts):
                fh.write(whole[a:b])
                fh.flush()
                time.sleep(0.15)

    th = threading.Thread(target=writer)
    th.start()
    try:
        lines = list(follow_lines(follow(growing, poll=0.02, give_up=10.0), growing))
    finally:
        th.join()
    text = "\n".join(lines)
    assert lines[0].startswith("following ")
    assert text.index("#1 failed at: Level ok") < text.index("#2 (in the recovery of #1)")
    assert "the run ended; its summary:" in text
    assert text.split("the run ended; its summary:\n", 1)[1] == summary(read(growing))
    assert summary(read(growing)).replace(str(growing), "X") == summary(read(recovers)).replace(str(recovers), "X")


def test_follow_of_a_run_that_stopped_writing_gives_up_with_a_message(recovers: Path, tmp_path: Path) -> None:
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(b"".join(recovers.read_bytes().splitlines(keepends=True)[:5]) + b'{"tick": 5, "t"')
    with pytest.raises(ConfigError, match=r"nothing new for 0\.2 s and no end record yet"):
        list(follow(f, poll=0.02, give_up=0.2))
    f.write_bytes(b"".join(recovers.read_bytes().splitlines(keepends=True)[:5]) + b'{"tick": "five"}\n')
    with pytest.raises(ConfigError, match=r"ticks.jsonl:6:1: not a tick log line: 'tick' must be an integer"):
        list(follow(f, poll=0.02, give_up=1.0))


def test_follow_on_the_command_line(recovers: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _show(capsys, "--follow", str(recovers))
    assert status == 0 and out.rstrip("\n").endswith(summary(read(recovers)))
    status, _, err = _show(capsys, "--follow", str(recovers.parent / "nothing.jsonl"))
    assert status == 2 and "no such tick log" in err


@pytest.mark.parametrize("index", [
    None,  # no black box
    b"",  # empty
    b"\xff\xfe garbage\n[1, 2]\n{\"tick\": \"21\"}\n",  # not JSON, not an object, a tick that is no integer
    b'{"tick": 21, "node_id": 6, "dir": "blackbox/21-level_ok", "files": ["account.json", 7]}\n{"tick": 2',  # cut
])
def test_the_black_box_index_is_read_defensively(recovers: Path, capsys: pytest.CaptureFixture[str],
                                                 index: bytes | None) -> None:
    box = recovers.parent / "blackbox"
    if box.exists():
        for p in box.rglob("*"):
            if p.is_file():
                p.unlink()
    if index is not None:
        box.mkdir(exist_ok=True)
        (box / "index.jsonl").write_bytes(index)
    status, out, _ = _show(capsys, str(recovers))
    assert status == 0 and "#1 failed at: Level ok" in out
    if index is not None and b"21-level_ok" in index:
        data = read(recovers)
        node = next(n["id"] for n in data.nodes if n["name"] == "Level ok")
        assert node == 6
        assert "   black box: blackbox/21-level_ok: account.json, 7" in out
    else:
        assert "black box: blackbox/21-level_ok" not in out


def test_a_job_log_without_an_end_and_a_corrupt_results_json(recovers: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    lines = recovers.read_bytes().splitlines(keepends=True)
    f = tmp_path / "cut" / "ticks.jsonl"
    f.parent.mkdir()
    header = json.loads(lines[0])
    header["job"] = "demo"
    f.write_bytes(json.dumps(header).encode() + b"\n" + b"".join(lines[1:30]) + lines[30][:17])
    (f.parent / "results.json").write_text('{"wires": [1, {"wire": 3}], "summary": {"total": "x"}')
    status, out, _ = _show(capsys, str(f))
    assert status == 0
    assert "outcome: tree unknown (the log has no end record: the run was killed?), 0/0 wires inserted" in out
    assert "#1 failed at: Level ok" in out


def test_mutated_logs_show_or_give_a_located_error_never_a_traceback(recovers: Path, tmp_path: Path) -> None:
    """Any value of any record replaced by a value of another type: a summary, or a ConfigError."""
    import random

    rng = random.Random(14)
    values = [None, True, 3, -1, 10**9, 2.5, "x", "", [], [1, "a"], {}, {"a": 1}, "RUNNING", "FAILURE", "5",
              [["ERROR", "a", "b"]], {"7": "FAILURE"}]
    source = [json.loads(line) for line in recovers.read_text().splitlines()]
    f = tmp_path / "ticks.jsonl"
    for _ in range(60):
        lines = json.loads(json.dumps(source))
        obj: object = rng.choice(lines)
        for _depth in range(rng.randint(1, 4)):  # down to a random place, then replace what is there
            if isinstance(obj, dict) and obj:
                key = rng.choice(list(obj))
                if rng.random() < 0.5 or not isinstance(obj[key], dict | list) or not obj[key]:
                    obj[key] = rng.choice(values)
                    break
                obj = obj[key]
            elif isinstance(obj, list) and obj:
                i = rng.randrange(len(obj))
                if rng.random() < 0.5 or not isinstance(obj[i], dict | list) or not obj[i]:
                    obj[i] = rng.choice(values)
                    break
                obj = obj[i]
        f.write_text("".join(json.dumps(line) + "\n" for line in lines))
        for flt in (Filters(), Filters(wire="1", node="Level ok", start=3, stop=0.03, errors=True)):
            try:
                summary(read(f), flt)
                list(follow_lines(follow(f, poll=0.001, give_up=0.05), f, flt))
            except (ConfigError, LookupError):
                pass


def test_a_job_that_succeeded_as_a_tree_but_inserted_no_wire_never_reads_success_alone(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _run(tmp_path, """pinsert_tree: 1
root:
  name: Job
  sequence:
    - {skill: wait, params: {seconds: 0.01}}
""")
    capsys.readouterr()
    lines = log.read_text().splitlines(keepends=True)
    header = json.loads(lines[0])
    header["job"] = "demo"
    log.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))
    wires = [{"wire": f"W{k}", "hole": k, "outcome": "skipped", "inserted": False, "reason": "bent pin"}
             for k in (1, 2, 3)]
    (log.parent / "results.json").write_text(json.dumps(
        {"wires": wires, "summary": {"inserted": 0, "total": 3, "outcome": "SUCCESS", "reason": "success"}}))
    status, out, _ = _show(capsys, str(log))
    assert status == 0
    assert "\noutcome: tree SUCCESS (success), 0/3 wires inserted\n" in out
    assert "  wire W2: hole 2, entered -: skipped\n    reason: bent pin\n" in out
    status, out, _ = _show(capsys, str(log), "--wire", "W3")
    assert "wire W3" in out and "wire W2" not in out


def test_a_window_that_ends_before_it_starts_is_refused(recovers: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = _show(capsys, str(recovers), "--from", "100", "--to", "5")
    assert status == 2 and "--from 100 is after --to 5" in err
    status, _, err = _show(capsys, str(recovers), "--from", "0.5s", "--to", "0.1s")
    assert status == 2 and "is after --to" in err
