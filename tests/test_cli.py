"""The pinsert command: exit codes, messages without tracebacks, each subcommand."""

from __future__ import annotations

import json
import os
import pkgutil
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
    assert all(set(s) == {"name", "summary", "commands", "parameters", "inputs", "outputs"} for s in skills)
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


def test_hal_check_is_delegated(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hal", "check", str(REPO / "configs" / "cells" / "mock.yaml")]) == 0
    assert "every device answered" in capsys.readouterr().out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import pinsert

    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"pinsert {pinsert.__version__}")
    if (REPO / ".git").exists():
        assert " (git " in out


def test_every_command_module_is_registered() -> None:
    from pinsert.app import commands

    modules = {m.name.rstrip("_") for m in pkgutil.iter_modules(commands.__path__)} - {"base"}  # import_: import
    assert modules == {c.name for c in commands.COMMANDS}, "a module of pinsert/app/commands is not in COMMANDS"


def test_a_run_never_writes_into_a_directory_that_holds_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    (tmp_path / "results.json").write_text("{}")
    assert main(["run", str(DEMO), "--no-cell", "--out", str(tmp_path), "--ticks", "5"]) == 2
    assert f"--out {tmp_path} already holds files" in capsys.readouterr().err
    assert (tmp_path / "results.json").read_text() == "{}"


def test_names_resolve_through_the_project_folder_and_pinsert_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "trees").mkdir(parents=True)
    (elsewhere / "trees" / "tiny.yaml").write_text("pinsert_tree: 1\nroot: {skill: wait, params: {seconds: 0.005}}\n")
    project = tmp_path / "project"
    project.mkdir()
    monkeypatch.chdir(project)
    monkeypatch.setenv("PINSERT_PATH", str(elsewhere))
    assert main(["run", "tiny", "--no-cell"]) == 0
    out = capsys.readouterr().out
    assert f"{elsewhere / 'trees' / 'tiny.yaml'} (no cell, simulated clock): SUCCESS" in out
    assert "tick log: runs/tiny-" in out
    (project / "trees").mkdir()
    (project / "trees" / "tiny.yaml").write_text("pinsert_tree: 1\nroot: {skill: fail}\n")
    assert main(["run", "tiny", "--no-cell", "--no-log"]) == 1  # the project folder comes first
    assert "wrote nothing (--no-log)" in capsys.readouterr().out
    assert main(["run", "no_such_thing"]) == 2
    err = capsys.readouterr().err
    assert "unknown job 'no_such_thing'" in err and "unknown tree 'no_such_thing'" in err


def test_a_job_refuses_the_flags_it_cannot_honour(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "demo", "--no-cell"]) == 2
    assert "--no-cell: a job runs on a cell" in capsys.readouterr().err
    assert main(["run", "demo", "--set", "wires=[1]"]) == 2
    assert "--set gives tree inputs" in capsys.readouterr().err


def test_a_job_honours_ticks_and_a_rerun_gets_a_fresh_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--ticks", "20", "-q"]) == 1  # no name: the job demo
    out = capsys.readouterr().out
    assert "stopped by the tick limit" in out
    assert "wrote runs/demo-seed0: results: runs/demo-seed0/results.json; tick log: runs/demo-seed0/ticks.jsonl" in out
    results = json.loads((tmp_path / "runs" / "demo-seed0" / "results.json").read_text())
    assert results["summary"]["reason"] == "tick limit" and results["summary"]["inserted"] == 0
    assert main(["run", "demo", "--time", "0.05", "-q", "--no-log"]) == 1
    out = capsys.readouterr().out
    assert "runs/demo-seed0 exists: this run writes to runs/demo-seed0-2" in out
    assert "stopped by the time limit" in out
    assert json.loads((tmp_path / "runs" / "demo-seed0-2" / "results.json").read_text())["summary"]["cell_time_s"] \
        == pytest.approx(0.05, abs=0.002)
    assert not (tmp_path / "runs" / "demo-seed0-2" / "ticks.jsonl").exists()


def test_the_console_script_runs_from_any_folder(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PINSERT_PATH"}
    proc = subprocess.run([sys.executable, "-m", "pinsert.app.cli", "run", "--ticks", "5", "-q"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 1, proc.stderr
    assert "wrote runs/demo-seed0" in proc.stdout


def test_a_job_names_its_tree_beside_it_or_on_the_search_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    jobs = tmp_path / "configs" / "jobs"
    jobs.mkdir(parents=True)
    text = (REPO / "configs" / "jobs" / "demo.yaml").read_text()
    (jobs / "named.yaml").write_text(text + "tree: insert_pin\n")
    (jobs / "typo.yaml").write_text(text + "tree: harnes\n")
    from pinsert.app.jobs import load_job

    assert load_job(jobs / "named.yaml").tree == REPO / "trees" / "insert_pin.yaml"
    assert main(["validate", str(jobs / "typo.yaml")]) == 2
    err = capsys.readouterr().err
    assert f"{jobs / 'typo.yaml'}:" in err and "unknown tree 'harnes'" in err and "harness" in err


@pytest.mark.parametrize("command", [["skills"], ["schema"], ["validate", "trees/harness.yaml"]])
def test_output_cut_short_by_a_pipe_is_no_error(command: list[str]) -> None:
    """``pinsert skills | head -1``: the reader has closed the pipe; pinsert ends quietly with 0."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # closed before pinsert writes a byte: its first write meets EPIPE, every time
    try:
        proc = subprocess.run([sys.executable, "-m", "pinsert.app.cli", *command], stdout=write_end,
                              stderr=subprocess.PIPE, cwd=REPO, timeout=120)
    finally:
        os.close(write_end)
    err_text = proc.stderr.decode()
    assert proc.returncode == 0, err_text
    assert "internal error" not in err_text and "Traceback" not in err_text and "Exception" not in err_text
