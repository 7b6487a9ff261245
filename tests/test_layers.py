"""The import contract (tests/import_contract.py) holds, and it catches what it should."""

from __future__ import annotations

from pathlib import Path

import import_contract as contract


def test_the_code_keeps_the_import_contract() -> None:
    problems = contract.check()
    assert not problems, "import contract broken:\n" + "\n".join(problems)


def _tree(tmp_path: Path, files: dict[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return {"pinsert": tmp_path / "pinsert", "pinsert.skills": tmp_path / "skills", "pinsert.hal": tmp_path / "hal"}


BASE = {
    "pinsert/__init__.py": "",
    "pinsert/base/__init__.py": "",
    "pinsert/base/errors.py": "",
    "pinsert/perception/__init__.py": "",
    "pinsert/perception/vision.py": "from pinsert.base import errors\n",
    "pinsert/bt/__init__.py": "",
    "pinsert/bt/loader.py": "",
    "pinsert/app/__init__.py": "",
    "pinsert/app/cli.py": "import pinsert.skills.motion\n",
    "skills/__init__.py": "",
    "skills/motion.py": "from pinsert.bt import loader\nfrom pinsert.hal import interfaces\n",
    "hal/__init__.py": "",
    "hal/interfaces.py": "",
    "hal/drivers/__init__.py": "",
    "hal/drivers/grbl.py": "",
    "hal/emulators/__init__.py": "",
    "hal/emulators/grbl_emulator.py": "from pinsert.hal.drivers import grbl\n",
}


def test_a_clean_tree_passes(tmp_path: Path) -> None:
    assert contract.check(_tree(tmp_path, BASE)) == []


def test_an_upward_import_inside_a_function_fails(tmp_path: Path) -> None:
    files = dict(BASE)
    files["pinsert/base/errors.py"] = "def f():\n    from pinsert.app import cli\n"
    problems = contract.check(_tree(tmp_path, files))
    assert any("errors.py:2" in p and "higher layer pinsert.app" in p for p in problems), problems


def test_an_import_between_siblings_fails(tmp_path: Path) -> None:
    files = dict(BASE)
    files["pinsert/bt/loader.py"] = "import importlib\nimportlib.import_module('pinsert.hal.interfaces')\n"
    problems = contract.check(_tree(tmp_path, files))
    assert any("independent siblings" in p for p in problems), problems


def test_a_driver_importing_an_emulator_fails(tmp_path: Path) -> None:
    files = dict(BASE)
    files["hal/drivers/grbl.py"] = "def open():\n    from ..emulators.grbl_emulator import X\n"
    problems = contract.check(_tree(tmp_path, files))
    assert any("a driver never imports an emulator" in p for p in problems), problems
    assert any("import cycle" in p for p in problems), problems
