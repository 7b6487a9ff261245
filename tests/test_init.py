"""pinsert init DIR: a starter cell project that validates, runs and passes its own tests as written."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pinsert.app.cli import main
from pinsert.base import resources


def test_init_writes_a_project_whose_job_and_tree_are_valid(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    project = tmp_path / "cell"
    assert main(["init", str(project)]) == 0
    out = capsys.readouterr().out
    assert f"next: cd {project} && pinsert run && pytest" in out
    written = sorted(p.relative_to(project).as_posix() for p in project.rglob("*") if p.is_file())
    assert written == [
        ".gitignore", "README.md", "configs/cells/sim.yaml", "configs/connectors/my_connector.yaml",
        "configs/jobs/demo.yaml", "pyproject.toml", "tests/test_skills.py", "tree.schema.json",
        "trees/my_harness.yaml",
    ]
    tree_text = (project / "trees" / "my_harness.yaml").read_text()
    assert "include: [lib/procedure.yaml]" in tree_text
    # the tree names a schema the project holds, which validates the tree (what VS Code's YAML extension does)
    schema_ref = tree_text.splitlines()[0].removeprefix("# yaml-language-server: $schema=")
    schema_file = (project / "trees" / schema_ref).resolve()
    assert schema_file == (project / "tree.schema.json").resolve()
    import json

    import jsonschema

    from pinsert.base import yamlio

    schema = json.loads(schema_file.read_text())
    assert "locate_holes" in json.dumps(schema)
    jsonschema.validate(json.loads(json.dumps(yamlio.load(project / "trees" / "my_harness.yaml"))), schema)
    monkeypatch.chdir(project)
    assert resources.find("cell", "sim") == project / "configs" / "cells" / "sim.yaml"  # the project's own first
    assert resources.find("job", "demo") == project / "configs" / "jobs" / "demo.yaml"
    assert main(["validate", "configs/jobs/demo.yaml", "trees/my_harness.yaml"]) == 0
    assert "configs/jobs/demo.yaml: ok" in capsys.readouterr().out


def test_init_never_writes_into_a_folder_that_holds_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["init", str(tmp_path)]) == 2
    assert f"{tmp_path} already holds files" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.slow
def test_the_starter_project_runs_and_passes_its_tests(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    project = tmp_path / "cell"
    assert main(["init", str(project)]) == 0
    monkeypatch.chdir(project)
    assert main(["run", "-q"]) == 0
    results = json.loads((project / "runs" / "demo-seed0" / "results.json").read_text())
    assert results["job"] == "demo" and [w["hole"] for w in results["wires"]] == [1, 6]
    assert results["summary"]["inserted"] == 2
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST_", "PINSERT_"))}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q"], cwd=project, capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 passed" in proc.stdout
