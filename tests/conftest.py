"""Shared test set-up: a clean py_trees blackboard for every test, no thread left behind, scripted skills.

The scripted skills (registered in ``pinsert.bt.registry.SKILLS`` for the whole session under
names starting with ``t_``) record every lifecycle call in :data:`BREADCRUMBS`, so tests can
pin the order of ticks, terminations and shutdowns.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import py_trees
import pytest

from pinsert.bt.registry import SKILLS
from pinsert.bt.skill import Param, PortInformation, Skill, Status

pytest_plugins = ("grbl_util",)  # the GRBL tests' fixtures emu and ctl (tests/grbl_util.py)

BREADCRUMBS: list[str] = []


@pytest.fixture(autouse=True)
def no_leftover_threads() -> Iterator[None]:
    """Fail a test that leaves a thread running (a driver's reader, an emulator, a bus notifier)."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    left: list[threading.Thread] = []
    while time.monotonic() < deadline:
        left = [t for t in threading.enumerate() if t not in before and t.is_alive() and not t.daemon]
        if not left:
            return
        time.sleep(0.01)
    pytest.fail(f"threads left running: {[t.name for t in left]}")

_STATUS = {"S": Status.SUCCESS, "F": Status.FAILURE, "R": Status.RUNNING}


class Scripted(Skill):
    """Return the statuses of 'script' one per tick (S, F, R), the last one for ever after."""

    PARAMETERS = {"script": Param(str, "S", "statuses, one a tick (counted over the whole run)")}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def __init__(self, name: str = "", **params: Any) -> None:
        super().__init__(name=name, **params)
        self._i = 0

    def initialise(self) -> None:
        BREADCRUMBS.append(f"{self.name}.initialise")

    def update(self) -> Status:
        script = self.params["script"]
        status = _STATUS[script[min(self._i, len(script) - 1)]]
        self._i += 1
        BREADCRUMBS.append(f"{self.name}.update->{status.value}")
        self.feedback_message = f"step {self._i}"
        return status

    def terminate(self, new_status: Status) -> None:
        BREADCRUMBS.append(f"{self.name}.terminate({new_status.value})")

    def shutdown(self) -> None:
        BREADCRUMBS.append(f"{self.name}.shutdown")


class ProduceInt(Skill):
    """Write an integer to port 'n'."""

    PARAMETERS = {"value": Param(int, 1)}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS = {"n": PortInformation(int)}

    def update(self) -> Status:
        self._set_output("n", self.params["value"])
        return Status.SUCCESS


class ReadText(Skill):
    """Read a string from port 'text' and keep it in 'seen'."""

    PARAMETERS: dict[str, Param] = {}
    INPUT_PORTS = {"text": PortInformation(str)}
    OUTPUT_PORTS: dict[str, PortInformation] = {}
    seen: list[str] = []

    def update(self) -> Status:
        ReadText.seen.append(self.get_input("text"))
        return Status.SUCCESS


class ReadFloat(Skill):
    """Read a number from port 'x' (optional, default 0.5) and copy it to 'y'."""

    PARAMETERS: dict[str, Param] = {}
    INPUT_PORTS = {"x": PortInformation(float, required=False, default_value=0.5)}
    OUTPUT_PORTS = {"y": PortInformation(float)}

    def update(self) -> Status:
        self._set_output("y", self.get_input("x"))
        return Status.SUCCESS


class UsesCell(Skill):
    """Succeed when it was given a cell and a clock by setup()."""

    PARAMETERS: dict[str, Param] = {}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def update(self) -> Status:
        return Status.SUCCESS if self.cell is not None and self.clock is not None else Status.FAILURE


TEST_SKILLS: dict[str, Any] = {
    "t_scripted": Scripted,
    "t_produce_int": ProduceInt,
    "t_read_text": ReadText,
    "t_read_float": ReadFloat,
    "t_uses_cell": UsesCell,
}


@pytest.fixture(autouse=True, scope="session")
def _test_skills() -> Iterator[None]:
    for name, cls in TEST_SKILLS.items():
        SKILLS.add(name, cls, source="tests/conftest.py")
    yield
    for name in TEST_SKILLS:
        SKILLS.remove(name)


@pytest.fixture(autouse=True)
def _clean_blackboard() -> Iterator[None]:
    """Every test starts and ends with an empty blackboard and no activity stream."""
    py_trees.blackboard.Blackboard.clear()
    BREADCRUMBS.clear()
    ReadText.seen.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
