"""The wheel, as a user gets it: built with ``python -m build``, installed into a fresh venv outside
the repository, run from an empty folder: ``pinsert run`` inserts the demo job, and
``pinsert init DIR && cd DIR && pinsert run && pytest`` works.

The fresh venv installs the wheel's dependencies with pip from the package registry (pip's cache
makes that quick after the repository's own install); nothing is taken from this checkout but the wheel.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]


def _env() -> dict[str, str]:
    """The environment of a user's shell: nothing of this test run, this venv or this checkout."""
    drop = ("PYTHONPATH", "VIRTUAL_ENV", "PINSERT_PATH", "PINSERT_DEBUG")
    return {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("PYTEST_")}


def _run(cmd: list[str | Path], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=_env())
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv outside the repository with the wheel built from it (and pytest) installed."""
    if importlib.util.find_spec("build") is None:
        pytest.fail("python -m build is needed: pip install -e '.[test]'")
    root = tmp_path_factory.mktemp("wheel")
    assert not root.is_relative_to(REPO)
    dist = root / "dist"
    _run([sys.executable, "-m", "build", "--outdir", dist, REPO], cwd=root)
    wheels = sorted(dist.glob("pinsert-*.whl"))
    assert len(wheels) == 1, sorted(p.name for p in dist.iterdir())
    _run([sys.executable, "-m", "venv", root / "venv"], cwd=root)
    _run([root / "venv" / "bin" / "python", "-m", "pip", "install", "--quiet", wheels[0], "pytest"], cwd=root)
    return root / "venv"


def test_the_installed_wheel_runs_the_demo_job_from_an_empty_folder(venv: Path, tmp_path: Path) -> None:
    where = _run([venv / "bin" / "python", "-c", "import pinsert.base.resources as r; print(r.defaults_root())"],
                 cwd=tmp_path).stdout.strip()
    assert Path(where).is_relative_to(venv), where  # the installed package's data, not this checkout
    assert _run([venv / "bin" / "pinsert", "--version"], cwd=tmp_path).stdout.startswith("pinsert ")
    proc = _run([venv / "bin" / "pinsert", "run", "-q"], cwd=tmp_path)
    assert "3/3 inserted" in proc.stdout
    assert "wrote runs/demo-seed0: results: runs/demo-seed0/results.json" in proc.stdout
    results = json.loads((tmp_path / "runs" / "demo-seed0" / "results.json").read_text())
    assert results["summary"]["inserted"] == results["summary"]["total"] == 3


def test_pinsert_init_then_run_then_pytest_from_the_wheel(venv: Path, tmp_path: Path) -> None:
    _run([venv / "bin" / "pinsert", "init", "cell"], cwd=tmp_path)
    project = tmp_path / "cell"
    assert "2/2 inserted" in _run([venv / "bin" / "pinsert", "run", "-q"], cwd=project).stdout
    assert "2 passed" in _run([venv / "bin" / "pytest", "-q"], cwd=project).stdout
