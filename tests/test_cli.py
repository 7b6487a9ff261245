"""The pinsert command: exit codes, messages without tracebacks, each subcommand."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from pinsert.app.cli import main

REPO = Path(__file__).resolve().parent.parent
FIX = REPO / "tests" / "fixtures" / "trees"
DEMO = REPO / "trees" / "demo.yaml"


def test_validate_good_files(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(DEMO), str(FIX / "good" / "everything.yaml")]) == 0
    out = capsys.readouterr().out
    assert f"{DEMO}: ok" in out


def test_validate_bad_files_prints_every_error_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    bad = FIX / "bad" / "bad_params.yaml"
    assert main(["validate", str(DEMO), str(bad)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 5
    assert lines[0] == (
        f"{bad}:5:16: unknown parameter 'secs' of skill 'wait' (did you mean 'seconds'?); it takes: seconds"
    )
    assert "Traceback" not in captured.err


def test_skills_lists_summaries_parameters_and_ports(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["skills"]) == 0
    out = capsys.readouterr().out
    assert "wait - Succeed after a number of seconds on the cell's clock (RUNNING until then)." in out
    assert "    param seconds: float = 1.0  how long to wait, s" in out
    assert "    out   out: any  where to write it" in out


def test_skills_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["skills", "--json"]) == 0
    skills = json.loads(capsys.readouterr().out)
    assert all(set(s) == {"name", "summary", "parameters", "inputs", "outputs"} for s in skills)
    by_name = {s["name"]: s for s in skills}
    assert by_name["wait"]["parameters"] == [
        {
            "name": "seconds",
            "type": "float",
            "required": False,
            "default": 1.0,
            "doc": "how long to wait, s",
            "min": 0.0,
        }
    ]
    count = by_name["count"]
    assert count["inputs"][0]["name"] == "start" and count["inputs"][0]["required"] is False
    assert count["outputs"] == [
        {"name": "count", "direction": "out", "type": "int", "required": True, "doc": "the counter"}
    ]
    assert by_name["t_read_text"]["inputs"][0]["type"] == "str"


def test_run_demo_tree_without_a_cell(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(DEMO), "--no-cell", "--out", str(tmp_path), "--set", "cycles=2"]) == 0
    out = capsys.readouterr().out
    assert f"{DEMO} (no cell, simulated clock): SUCCESS (success) after 452 ticks" in out
    assert (tmp_path / "ticks.jsonl").exists()
    assert main(["show", str(tmp_path / "ticks.jsonl")]) == 0
    assert "outcome: SUCCESS (success)" in capsys.readouterr().out
    assert main(["show", str(tmp_path / "ticks.jsonl"), "--tick", "3"]) == 0
    assert "tick 3 at t = 0.0020 s" in capsys.readouterr().out


def test_run_a_failing_tree_exits_1_with_the_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        "pinsert_tree: 1\nroot: {sequence: [{skill: wait, params: {seconds: 0.01}}, "
        "{skill: fail, name: Stop, params: {message: no pins left}}]}\n"
    )
    assert main(["run", str(f), "--no-cell", "--out", str(tmp_path / "out")]) == 1
    out = capsys.readouterr().out
    assert "FAILURE (failure) after 11 ticks" in out
    assert f"failed at: Stop (fail), {f}:2:60: no pins left" in out


def test_run_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(DEMO), "--no-cell", "--out", str(tmp_path), "--ticks", "10"]) == 1
    assert "RUNNING (tick limit) after 10 ticks" in capsys.readouterr().out
    assert main(["run", str(DEMO), "--no-cell", "--out", str(tmp_path), "--time", "0.1", "--no-log"]) == 1
    assert "RUNNING (time limit) after 100 ticks" in capsys.readouterr().out


def test_run_bad_input_exits_2_without_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(FIX / "bad" / "unknown_skill.yaml"), "--no-cell"]) == 2
    err = capsys.readouterr().err
    assert "unknown_skill.yaml:4:14: unknown skill 'wiat' (did you mean 'wait'?)" in err
    assert main(["run", str(tmp_path / "missing.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["run", str(DEMO), "--no-cell", "--set", "cycles"]) == 2
    assert "--set takes NAME=VALUE" in capsys.readouterr().err
    assert main(["run", str(DEMO), "--no-cell", "--set", "cycles=many"]) == 2
    assert "tree input 'cycles' must be int, got a string 'many'" in capsys.readouterr().err


def test_show_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", str(tmp_path / "none.jsonl")]) == 2
    assert "no such tick log" in capsys.readouterr().err
    main(["run", str(DEMO), "--no-cell", "--out", str(tmp_path), "--ticks", "5"])
    capsys.readouterr()
    assert main(["show", str(tmp_path / "ticks.jsonl"), "--tick", "6"]) == 2
    assert "--tick 6 is outside the log (ticks 1 to 5)" in capsys.readouterr().err


def test_help_and_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in (
        ["--help"],
        ["run", "--help"],
        ["validate", "--help"],
        ["skills", "--help"],
        ["show", "--help"],
        ["hal", "check", "--help"],
    ):
        assert main(cmd) == 0
    assert main([]) == 2
    assert main(["frobnicate"]) == 2
    capsys.readouterr()


@pytest.mark.skipif(importlib.util.find_spec("pinsert.app.halcheck") is not None, reason="pinsert.app.halcheck exists")
def test_hal_check_without_halcheck_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hal", "check", "configs/cells/sim.yaml"]) == 2
    assert "not available" in capsys.readouterr().err


def test_console_script_module_shows_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "pinsert.app.cli", "validate", str(FIX / "bad" / "python_tag.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "python_tag.yaml:2:7: malformed YAML: could not determine a constructor" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.skipif(importlib.util.find_spec("pinsert.app.halcheck") is None, reason="no pinsert.app.halcheck yet")
def test_hal_check_is_delegated(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hal", "check", str(REPO / "configs" / "cells" / "mock.yaml")]) == 0
    assert "every device answered" in capsys.readouterr().out
