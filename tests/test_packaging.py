"""Packaging: every package folder is listed in pyproject.toml; the wheel installs only `pinsert`, with its data."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


DATA = {"pinsert.data.trees": "trees", "pinsert.data.configs": "configs"}
"""Folders installed as data inside the package (pinsert/data/...): every sub-folder is listed too."""


def mapped_packages() -> dict[str, Path]:
    """Every folder with an __init__.py under the mapped code roots, and every data folder, by installed name."""
    out: dict[str, Path] = {}
    for name, folder in CONFIG["package-dir"].items():
        root = REPO / folder
        if name in DATA:
            dirs = [root, *(p for p in root.rglob("*") if p.is_dir())]
        else:
            dirs = [init.parent for init in root.rglob("__init__.py")]
        for d in dirs:
            rel = d.relative_to(root)
            if any(part.startswith((".", "__")) for part in rel.parts):
                continue
            out[".".join((name, *rel.parts)) if rel.parts else name] = d
    return out


def test_every_package_folder_is_listed() -> None:
    listed = set(CONFIG["packages"])
    found = mapped_packages()
    missing = sorted(set(found) - listed)
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {missing}"


def test_every_listed_package_exists() -> None:
    found = mapped_packages()
    ghosts = sorted(set(CONFIG["packages"]) - set(found))
    assert not ghosts, f"listed in pyproject.toml but no folder with __init__.py: {ghosts}"


def test_skills_and_hal_live_inside_the_pinsert_namespace() -> None:
    assert CONFIG["package-dir"] == {"pinsert": "pinsert", "pinsert.skills": "skills", "pinsert.hal": "hal", **DATA}
    assert all(p == "pinsert" or p.startswith("pinsert.") for p in CONFIG["packages"])
    assert importlib.util.find_spec("pinsert.skills.common") is not None
    assert importlib.util.find_spec("pinsert.hal.interfaces") is not None


@pytest.mark.skipif(importlib.util.find_spec("setuptools") is None, reason="setuptools not installed")
def test_the_build_installs_nothing_outside_pinsert(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", "import setuptools; setuptools.setup()", "-q", "build_py", "--build-lib", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pinsert"]
    assert (tmp_path / "pinsert" / "skills" / "common.py").exists()
    assert (tmp_path / "pinsert" / "hal" / "interfaces.py").exists()
    assert (tmp_path / "pinsert" / "py.typed").exists()
    data = tmp_path / "pinsert" / "data"
    shipped = sorted(p.relative_to(data).as_posix() for p in data.rglob("*.yaml"))
    in_repo = sorted(p.relative_to(REPO).as_posix() for f in DATA.values() for p in (REPO / f).rglob("*.yaml"))
    assert shipped == in_repo, "every tree and config is shipped as pinsert/data/..."
    starter = tmp_path / "pinsert" / "app" / "starter-project"
    assert (starter / "tests" / "test_skills.py").exists() and (starter / "gitignore").exists()


def test_ci_runs_exactly_the_test_command_of_the_readme() -> None:
    readme = (REPO / "README.md").read_text()
    block = readme.split("To install and run the tests", 1)[1].split("\n\n", 2)[1]
    command = block.strip()
    assert command.startswith("python3 -m venv .venv && ") and command.endswith(".venv/bin/pytest")
    ci = [line for line in (REPO / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert ci[-1] == command, "README.md's test command and .ci/run must be the same line"
    assert "ruff check ." in command and "bash .ci/mypy" in command
