"""The cell of fakes, and :func:`make_mock_cell`."""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pinsert.base.clock import Clock, SimClock
from pinsert.hal.interfaces import (
    Cell,
    MotionState,
    StationPoses,
)
from pinsert.hal.mock.axes import MockAxis
from pinsert.hal.mock.motion import MockGripper, MockRobot, MockWrist
from pinsert.hal.mock.optics import MockCamera, MockLight
from pinsert.hal.mock.recording import _EPS, Call, MockDevice
from pinsert.hal.mock.sensing import MockForceSensor, MockPlatform
from pinsert.hal.mock.stations import DEFAULT_POSES, MockStations

__all__ = ["MockCell", "make_mock_cell"]


@dataclass
class MockCell(Cell):
    """A :class:`~pinsert.hal.interfaces.Cell` of fakes sharing one clock, with test helpers."""

    clock: Any
    robot: MockRobot
    wrist: MockWrist
    platform: MockPlatform
    gripper: MockGripper
    forces: Sequence[MockForceSensor]
    front_light: MockLight
    back_light: MockLight
    camera: MockCamera
    stations: MockStations
    options: dict[str, Any] = field(default_factory=dict)

    def advance(self, seconds: float) -> None:
        """Advance the cell's :class:`~pinsert.base.clock.SimClock` by ``seconds``."""
        if not isinstance(self.clock, SimClock):
            raise TypeError("advance() needs a SimClock")
        self.clock.advance(seconds)

    def axes(self) -> dict[str, MockAxis]:
        """Every axis by name (``robot.y``, ``wrist.x``, ``platform.axis``, ...)."""
        out = {a.name: a for a in self.robot.axes}
        out[self.wrist.x.name] = self.wrist.x
        out[self.wrist.z.name] = self.wrist.z
        out[self.platform.axis.name] = self.platform.axis
        return out

    def fakes(self) -> Iterator[MockDevice]:
        """Every fake of the cell, axes included."""
        yield from (d for d in self.devices().values() if isinstance(d, MockDevice))
        yield from self.axes().values()

    def all_calls(self, since: float | None = None) -> list[Call]:
        """Every recorded call of every fake, in time order (commands only, no queries)."""
        calls = [c for d in self.fakes() for c in d.commands() if since is None or c.t >= since - _EPS]
        return sorted(calls, key=lambda c: (c.t, c.seq))

    def assert_no_motion(self, since: float | None = None) -> None:
        """Assert that no axis was asked to move (since ``since``)."""
        moves = [c for c in self.all_calls(since) if c.method in ("move_to", "jog")]
        if moves:
            raise AssertionError("expected no motion, found:\n" + "\n".join(f"  {c}" for c in moves))

    def assert_all_stopped(self) -> None:
        """Assert that every axis is at rest now."""
        moving = {n: a.state().name for n, a in self.axes().items() if a.state() is not MotionState.IDLE}
        if moving:
            raise AssertionError(f"expected every axis at rest at t={self.clock.now():.4f}, not: {moving}")


def make_mock_cell(
    clock: Clock | None = None,
    *,
    name: str = "mock",
    options: Mapping[str, Any] | None = None,
    poses: StationPoses = DEFAULT_POSES,
    latency: float = 0.005,
) -> MockCell:
    """Build a cell of fakes with the default numbers of the brief.

    Args:
        clock: The clock every fake shares (default: a new SimClock at 0).
        name: The cell's name.
        options: The cell's free-form options (default ``force_limit_n: 10``, ``tick_hz: 1000``).
        poses: Taught station poses.
        latency: Command and stop latency of every axis, s.

    Returns:
        A :class:`MockCell`; close it (or use it as a context manager) after the test.
    """
    clock = clock if clock is not None else SimClock()
    opts: dict[str, Any] = {"force_limit_n": 10.0, "tick_hz": 1000.0, "stations": poses}
    opts.update(options or {})
    return MockCell(
        name=name,
        clock=clock,
        robot=MockRobot("robot", clock, latency=latency),
        wrist=MockWrist("wrist", clock, latency=latency),
        platform=MockPlatform("platform", clock, latency=latency),
        gripper=MockGripper("gripper", clock),
        forces=(MockForceSensor("force1", clock), MockForceSensor("force2", clock)),
        front_light=MockLight("front_light", clock),
        back_light=MockLight("back_light", clock),
        camera=MockCamera("camera", clock),
        stations=MockStations("stations", clock, poses=poses),
        options=opts,
    )
