"""Skills, vision and geometry never reach the simulator's ground truth.

Scans the source (ast) of every module under ``skills/`` and of ``pinsert/perception/`` (vision,
geometry, layouts): importing anything of ``pinsert.hal.sim`` (however spelt), naming it
in a string (``importlib``), or touching a device's private world (``._world``, ``getattr(d,
"_world")``, ``.__dict__``) fails the test.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN_MODULE = "pinsert.hal.sim"
PRIVATE_WORLD = ("_world", "_oracle", "_truth")


def guarded_files() -> list[Path]:
    files: list[Path] = []
    for folder in (ROOT / "skills", ROOT / "pinsert" / "perception"):
        found = sorted(folder.rglob("*.py"))
        assert found, f"no modules under {folder}: the guard would check nothing"
        files += found
    return files


def _module_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "skills":
        parts = ["pinsert", "skills", *parts[1:]]
    elif parts[0] == "hal":
        parts = ["pinsert", "hal", *parts[1:]]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str | None, level: int, here: str, is_pkg: bool) -> str:
    if level == 0:
        return module or ""
    base = here.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, module] if module else base)


def _is_sim(name: str) -> bool:
    return name == FORBIDDEN_MODULE or name.startswith(FORBIDDEN_MODULE + ".")


def violations(
    source: str, filename: str = "<src>", module: str = "pinsert.skills.x", is_pkg: bool = False
) -> list[str]:
    """Every truth leak in ``source``, as ``file:line: what``."""
    tree = ast.parse(source, filename)
    out: list[str] = []

    def bad(node: ast.AST, what: str) -> None:
        out.append(f"{filename}:{getattr(node, 'lineno', 0)}: {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _is_sim(alias.name):
                    bad(node, f"imports {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module, node.level, module, is_pkg)
            names = [base] + [f"{base}.{a.name}" for a in node.names]
            for n in names:
                if _is_sim(n):
                    bad(node, f"imports {n}")
                    break
        elif isinstance(node, ast.Attribute):
            if node.attr.startswith(PRIVATE_WORLD) or node.attr == "__dict__":
                bad(node, f"accesses private attribute .{node.attr}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if FORBIDDEN_MODULE in node.value or node.value.startswith(PRIVATE_WORLD):
                bad(node, f"names {node.value!r}")
        elif isinstance(node, ast.Name) and node.id in ("vars",):
            bad(node, "uses vars() to reach private state")
    return out


@pytest.mark.parametrize("path", guarded_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_module_does_not_reach_ground_truth(path: Path):
    found = violations(path.read_text(encoding="utf-8"), str(path), _module_of(path), path.name == "__init__.py")
    assert not found, "ground truth leaks:\n" + "\n".join(found)


def test_some_files_are_guarded():
    assert any(p.parts[-2] == "skills" or "skills" in p.parts for p in guarded_files())


@pytest.mark.parametrize(
    "source",
    [
        "import pinsert.hal.sim.oracle",
        "from pinsert.hal.sim import oracle",
        "from pinsert.hal import sim",
        "from pinsert.hal.sim.world import World",
        "from ..hal.sim import world",
        "import importlib\nimportlib.import_module('pinsert.hal.sim.oracle')",
        "def f(cell):\n    return cell.robot._world.grasp",
        "def f(cell):\n    return getattr(cell.camera, '_world')",
        "def f(dev):\n    return dev.__dict__",
    ],
)
def test_the_checker_catches_leaks(source):
    assert violations(source), source


@pytest.mark.parametrize(
    "source",
    [
        "from pinsert.hal.interfaces import Cell",
        "from pinsert.hal import interfaces",
        "from ..hal import interfaces",
        "def f(self):\n    return self._until",
        "import pinsert.hal.simulation_free_helpers",
    ],
)
def test_the_checker_allows_honest_code(source):
    assert not violations(source), source
