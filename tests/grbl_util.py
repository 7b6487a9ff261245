"""Shared pieces of the GRBL tests: a fast emulator, a controller on it, waiting for a condition."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest

from pinsert.hal.drivers.grbl import GrblAxis, GrblController
from pinsert.hal.emulators.grbl_emulator import GrblEmulator
from pinsert.hal.interfaces import MotionState

FAST = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 2000.0, 121: 2000.0, 122: 2000.0}
"""$-settings of a fast emulator: max rates mm/min, accelerations mm/s^2."""


@pytest.fixture
def emu() -> Iterator[GrblEmulator]:
    with GrblEmulator(FAST) as e:
        yield e


@pytest.fixture
def ctl(emu: GrblEmulator) -> Iterator[GrblController]:
    c = GrblController(emu.port, timeout=1.0, poll_hz=100)
    c.open()
    yield c
    c.close()


def wait_for(cond: Callable[[], bool], timeout: float = 3.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.005)


def idle(ax: GrblAxis) -> Callable[[], bool]:
    return lambda: ax.state() == MotionState.IDLE
