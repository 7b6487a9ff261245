"""pytest plugin of the mocked HAL: fixtures and helpers to unit-test skills in a few lines.

Installed with pinsert (entry point ``pytest11: pinsert_mock``), so every test session has
these fixtures. Importing this module is light: numpy, py_trees and the fakes are imported
only when a fixture or helper is used.

Fixtures:
    ``mock_cell``: a :class:`~pinsert.hal.mock.devices.MockCell` of fakes on a fresh
        :class:`~pinsert.base.clock.SimClock` (``mock_clock``); the py_trees blackboard is cleared
        before and after the test, and the cell is closed after it.
    ``mock_robot``, ``mock_wrist``, ``mock_platform``, ``mock_gripper``, ``mock_force`` (the
    first sensor), ``mock_forces`` (both), ``mock_front_light``, ``mock_back_light``,
    ``mock_camera``, ``mock_stations``: the devices of ``mock_cell``.

Example::

    from pinsert.hal.mock import setup_skill, tick_until_done

    def test_touch_down(mock_cell):
        mock_cell.forces[0].script(lambda t: 0.0 if t < 0.2 else 3.0)
        skill = setup_skill(TouchDown(threshold=1.0), mock_cell)
        result = tick_until_done(skill, mock_cell, max_ticks=1000)
        assert result.status == Status.SUCCESS
        mock_cell.robot.y.assert_stopped()
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from py_trees.behaviour import Behaviour
    from py_trees.common import Status

    from pinsert.base.clock import SimClock
    from pinsert.hal.mock.devices import (
        MockCamera,
        MockCell,
        MockForceSensor,
        MockGripper,
        MockLight,
        MockPlatform,
        MockRobot,
        MockStations,
        MockWrist,
    )

__all__ = ["TickResult", "preempt", "setup_skill", "tick_for", "tick_until_done"]


@dataclass(frozen=True)
class TickResult:
    """What :func:`tick_until_done` ended with.

    Attributes:
        status: The behaviour's final status (RUNNING when ``max_ticks`` ran out).
        ticks: How many times it was ticked.
        time: The cell clock's time after the last tick.
    """

    status: Status
    ticks: int
    time: float

    @property
    def done(self) -> bool:
        """Whether the behaviour finished (SUCCESS or FAILURE)."""
        return self.status.name in ("SUCCESS", "FAILURE")


def _clock_of(cell_or_clock: Any) -> Any:
    clock = getattr(cell_or_clock, "clock", cell_or_clock)
    if not hasattr(clock, "advance"):
        raise TypeError(f"expected a cell with a SimClock, or a SimClock; got {type(cell_or_clock).__name__}")
    return clock


def tick_until_done(behaviour: Behaviour, cell: Any, *, max_ticks: int = 10_000, dt: float = 0.001) -> TickResult:
    """Tick ``behaviour`` until it is no longer RUNNING, advancing the cell clock ``dt`` between ticks.

    The first tick happens at the current time; the clock advances only between ticks, so
    the returned time is that of the last tick.

    Args:
        behaviour: A behaviour (a skill, or the root of a tree) already set up.
        cell: The cell whose :class:`~pinsert.base.clock.SimClock` drives time (or the clock itself).
        max_ticks: Give up after this many ticks; the result's status is then RUNNING.
        dt: Seconds of cell time between ticks.

    Returns:
        The final status, the number of ticks and the cell time.
    """
    from py_trees.common import Status

    if max_ticks < 1 or dt < 0:
        raise ValueError(f"need max_ticks >= 1 and dt >= 0, got {max_ticks}, {dt}")
    clock = _clock_of(cell)
    t0 = clock.now()
    ticks = 0
    for ticks in range(1, max_ticks + 1):
        behaviour.tick_once()
        if behaviour.status != Status.RUNNING:
            break
        if ticks < max_ticks:
            clock.wait_until(t0 + ticks * dt)  # no drift from summing dt
    return TickResult(behaviour.status, ticks, clock.now())


def tick_for(behaviour: Behaviour, cell: Any, seconds: float, *, dt: float = 0.001) -> TickResult:
    """Tick ``behaviour`` for ``seconds`` of cell time (or until it finishes, if sooner)."""
    n = max(1, round(seconds / dt) + 1) if dt > 0 else 1
    return tick_until_done(behaviour, cell, max_ticks=n, dt=dt)


def preempt(behaviour: Behaviour, cell: Any, after: float, *, dt: float = 0.001) -> float:
    """Tick ``behaviour`` for ``after`` seconds, then stop it as a parent would; the time of the stop.

    A higher-priority branch taking over stops the running child with INVALID. The returned
    time is for ``axis.assert_stopped(since=t)``: the skill must stop what it started.

    Raises:
        AssertionError: the behaviour was no longer RUNNING when it was to be stopped.
    """
    from py_trees.common import Status

    result = tick_for(behaviour, cell, after, dt=dt)
    assert result.status == Status.RUNNING, f"{behaviour.name} ended ({result.status.value}) before it was pre-empted"
    t = _clock_of(cell).now()
    behaviour.stop(Status.INVALID)
    return float(t)


def setup_skill(
    skill: Any,
    cell: Any,
    *,
    inputs: Mapping[str, Any] | None = None,
    remappings: Mapping[str, str] | None = None,
    namespace: str = "/",
) -> Any:
    """Connect a skill to a cell and wire its ports, as the tree loader would; return the skill.

    Calls ``skill.setup(cell=cell)`` and ``skill.setup_ports(...)``, then writes ``inputs``
    (port name -> value) where the skill will read them. Outputs are read afterwards with
    ``skill.get_last_output(port)``.

    Args:
        skill: A :class:`pinsert.bt.skill.Skill` (any py_trees behaviour with ports).
        cell: The cell (usually the ``mock_cell`` fixture).
        inputs: Values for input ports.
        remappings: Port name -> blackboard key, as in a tree file.
        namespace: The subtree namespace.

    Raises:
        KeyError: an input names a port the skill does not have.
    """
    import py_trees

    remap = dict(remappings or {})
    inputs = dict(inputs or {})
    declared = skill.input_ports() if hasattr(skill, "input_ports") else {}
    for port in inputs:
        if port not in declared:
            known = ", ".join(sorted(declared)) or "none"
            raise KeyError(f"{skill.name} has no input port '{port}' (it has: {known})")
        remap.setdefault(port, f"/_mock_inputs/{skill.id.hex}/{port}")
    skill.setup(cell=cell)
    if hasattr(skill, "setup_ports"):
        skill.setup_ports(port_remappings=remap, subtree_namespace=namespace)
    for port, value in inputs.items():
        key = py_trees.blackboard.Blackboard.absolute_name(namespace, remap[port])
        py_trees.blackboard.Blackboard.set(key, value)
    return skill


def _clear_blackboard() -> None:
    import py_trees

    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def mock_clock() -> SimClock:
    """A fresh :class:`~pinsert.base.clock.SimClock` at t = 0, shared by ``mock_cell``."""
    from pinsert.base.clock import SimClock

    return SimClock()


@pytest.fixture
def mock_cell(mock_clock: SimClock) -> Iterator[MockCell]:
    """A cell of fakes on ``mock_clock``; blackboard cleared around the test, cell closed after it."""
    from pinsert.hal.mock.devices import make_mock_cell

    _clear_blackboard()
    cell = make_mock_cell(mock_clock)
    try:
        yield cell
    finally:
        cell.close()
        _clear_blackboard()


@pytest.fixture
def mock_robot(mock_cell: MockCell) -> MockRobot:
    """The robot of ``mock_cell``."""
    return mock_cell.robot


@pytest.fixture
def mock_wrist(mock_cell: MockCell) -> MockWrist:
    """The wrist of ``mock_cell``."""
    return mock_cell.wrist


@pytest.fixture
def mock_platform(mock_cell: MockCell) -> MockPlatform:
    """The platform of ``mock_cell``."""
    return mock_cell.platform


@pytest.fixture
def mock_gripper(mock_cell: MockCell) -> MockGripper:
    """The gripper of ``mock_cell``."""
    return mock_cell.gripper


@pytest.fixture
def mock_force(mock_cell: MockCell) -> MockForceSensor:
    """The first force sensor of ``mock_cell``."""
    return mock_cell.forces[0]


@pytest.fixture
def mock_forces(mock_cell: MockCell) -> tuple[MockForceSensor, ...]:
    """Both force sensors of ``mock_cell``."""
    return tuple(mock_cell.forces)


@pytest.fixture
def mock_front_light(mock_cell: MockCell) -> MockLight:
    """The front light of ``mock_cell``."""
    return mock_cell.front_light


@pytest.fixture
def mock_back_light(mock_cell: MockCell) -> MockLight:
    """The back light of ``mock_cell``."""
    return mock_cell.back_light


@pytest.fixture
def mock_camera(mock_cell: MockCell) -> MockCamera:
    """The camera of ``mock_cell``."""
    return mock_cell.camera


@pytest.fixture
def mock_stations(mock_cell: MockCell) -> MockStations:
    """The stations of ``mock_cell``."""
    return mock_cell.stations
