"""docs/writing-skills.md's skill and its tests, run as the page shows them."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from pinsert.bt.registry import SKILLS
from pinsert.skills.base import CellSkill

DOC = Path(__file__).resolve().parent.parent / "docs" / "writing-skills.md"


def _block(first_line: str) -> str:
    """The page's python block that starts with ``first_line``."""
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    found = [b for b in blocks if b.startswith(first_line + "\n")]
    assert len(found) == 1, f"docs/writing-skills.md: one python block starting {first_line!r}"
    return found[0]


SKILL_SRC = _block("# mypackage/skills.py")
TEST_SRC = _block("# tests/test_touch_down.py")
TESTS = re.findall(r"^def (test_\w+)\(", TEST_SRC, flags=re.M)


_MODULES: dict[str, types.ModuleType] = {}


def _skill_module() -> types.ModuleType:
    """The page's skill as module ``mypackage.skills``, built once (py_trees registers each port class by name)."""
    if "skills" not in _MODULES:
        module = types.ModuleType("mypackage.skills")
        exec(compile(SKILL_SRC, "docs/writing-skills.md: mypackage/skills.py", "exec"), module.__dict__)
        _MODULES["skills"] = module
    return _MODULES["skills"]


@pytest.fixture
def doc_tests(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The page's skill as module ``mypackage.skills``; its test module's namespace."""
    package = types.ModuleType("mypackage")
    package.__path__ = []
    module = _skill_module()
    package.skills = module  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "mypackage", package)
    monkeypatch.setitem(sys.modules, "mypackage.skills", module)
    namespace: dict[str, Any] = {"__name__": "test_touch_down"}
    exec(compile(TEST_SRC, "docs/writing-skills.md: tests/test_touch_down.py", "exec"), namespace)
    return namespace


def test_the_page_shows_three_tests() -> None:
    assert TESTS == [
        "test_touch_down_stops_on_contact",
        "test_touch_down_fails_when_nothing_is_there",
        "test_touch_down_stops_the_robot_when_preempted",
    ]


@pytest.mark.parametrize("name", TESTS)
def test_the_pages_test_passes(doc_tests: dict[str, Any], mock_cell: Any, name: str) -> None:
    doc_tests[name](mock_cell)


def test_the_pages_skill_registers_and_declares_what_the_page_says(doc_tests: dict[str, Any]) -> None:
    touch_down = sys.modules["mypackage.skills"].TouchDown
    assert issubclass(touch_down, CellSkill)
    assert [m.value for m in touch_down.Phase] == ["waiting for the force sensors", "descending",
                                                  "stopping on contact"]
    SKILLS.add("touch_down", "mypackage.skills:TouchDown", source="mypackage")
    try:
        assert SKILLS.get("touch_down") is touch_down
    finally:
        SKILLS.remove("touch_down")
