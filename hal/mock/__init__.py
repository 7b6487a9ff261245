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
    from pinsert.hal.mock.backend import MockBackend as MockBackend
    from pinsert.hal.mock.devices import Call as Call
    from pinsert.hal.mock.devices import MockAxis as MockAxis
    from pinsert.hal.mock.devices import MockCamera as MockCamera
    from pinsert.hal.mock.devices import MockCell as MockCell
    from pinsert.hal.mock.devices import MockDevice as MockDevice
    from pinsert.hal.mock.devices import MockForceSensor as MockForceSensor
    from pinsert.hal.mock.devices import MockGripper as MockGripper
    from pinsert.hal.mock.devices import MockLight as MockLight
    from pinsert.hal.mock.devices import MockPlatform as MockPlatform
    from pinsert.hal.mock.devices import MockRobot as MockRobot
    from pinsert.hal.mock.devices import MockStations as MockStations
    from pinsert.hal.mock.devices import MockWrist as MockWrist
    from pinsert.hal.mock.devices import make_mock_cell as make_mock_cell
    from pinsert.hal.mock.fixtures import TickResult as TickResult
    from pinsert.hal.mock.fixtures import preempt as preempt
    from pinsert.hal.mock.fixtures import setup_skill as setup_skill
    from pinsert.hal.mock.fixtures import tick_for as tick_for
    from pinsert.hal.mock.fixtures import tick_until_done as tick_until_done

_LAZY = {
    **{
        name: "pinsert.hal.mock.devices"
        for name in (
            "Call",
            "MockAxis",
            "MockCamera",
            "MockCell",
            "MockDevice",
            "MockForceSensor",
            "MockGripper",
            "MockLight",
            "MockPlatform",
            "MockRobot",
            "MockStations",
            "MockWrist",
            "make_mock_cell",
        )
    },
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
