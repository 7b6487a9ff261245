"""The mocked HAL: fakes of every device, for unit-testing skills without a cell.

``from pinsert.hal.mock import make_mock_cell, setup_skill, tick_until_done`` gives the fakes
and the helpers; the pytest fixtures (``mock_cell``, ``mock_robot``, ...) come with pinsert's
pytest plugin, :mod:`pinsert.hal.mock.fixtures`. ``mock://`` device strings in a cell config
open the same fakes (:mod:`pinsert.hal.mock.backend`). See ``docs/testing-skills.md``.

Names are imported lazily, so importing this package (as the pytest plugin does) is cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pinsert.hal.mock.axes import MockAxis as MockAxis
    from pinsert.hal.mock.backend import MockBackend as MockBackend
    from pinsert.hal.mock.cell import MockCell as MockCell
    from pinsert.hal.mock.cell import make_mock_cell as make_mock_cell
    from pinsert.hal.mock.fixtures import TickResult as TickResult
    from pinsert.hal.mock.fixtures import preempt as preempt
    from pinsert.hal.mock.fixtures import setup_skill as setup_skill
    from pinsert.hal.mock.fixtures import tick_for as tick_for
    from pinsert.hal.mock.fixtures import tick_until_done as tick_until_done
    from pinsert.hal.mock.motion import MockGripper as MockGripper
    from pinsert.hal.mock.motion import MockRobot as MockRobot
    from pinsert.hal.mock.motion import MockWrist as MockWrist
    from pinsert.hal.mock.optics import MockCamera as MockCamera
    from pinsert.hal.mock.optics import MockLight as MockLight
    from pinsert.hal.mock.recording import Call as Call
    from pinsert.hal.mock.recording import MockDevice as MockDevice
    from pinsert.hal.mock.sensing import MockForceSensor as MockForceSensor
    from pinsert.hal.mock.sensing import MockPlatform as MockPlatform
    from pinsert.hal.mock.stations import MockStations as MockStations

_LAZY = {
    "Call": "pinsert.hal.mock.recording",
    "MockDevice": "pinsert.hal.mock.recording",
    "MockAxis": "pinsert.hal.mock.axes",
    "MockRobot": "pinsert.hal.mock.motion",
    "MockWrist": "pinsert.hal.mock.motion",
    "MockGripper": "pinsert.hal.mock.motion",
    "MockPlatform": "pinsert.hal.mock.sensing",
    "MockForceSensor": "pinsert.hal.mock.sensing",
    "MockCamera": "pinsert.hal.mock.optics",
    "MockLight": "pinsert.hal.mock.optics",
    "MockStations": "pinsert.hal.mock.stations",
    "MockCell": "pinsert.hal.mock.cell",
    "make_mock_cell": "pinsert.hal.mock.cell",
    **{
        name: "pinsert.hal.mock.fixtures"
        for name in ("TickResult", "preempt", "setup_skill", "tick_for", "tick_until_done")
    },
    "MockBackend": "pinsert.hal.mock.backend",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pinsert.hal.mock' has no attribute '{name}'")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
