"""Fakes of every device of :mod:`pinsert.hal.interfaces`, for unit-testing skills.

Every fake obeys its interface and the error hierarchy of :mod:`pinsert.base.errors`, and
behaves like a real device where a skill could notice the difference:

* Motion is not instantaneous. An axis starts moving after its command latency, moves at
  its speed on the cell's clock, reports ``MOVING`` until it arrives, stops after its stop
  latency (``STOPPING`` meanwhile), refuses targets outside its limits with
  :class:`~pinsert.base.errors.SafetyStop` and can be scripted to fault, stall or time out.
* Sensors produce samples and frames at their rate, on the cell's clock: a camera frame
  exposed at ``n / fps`` is available one frame period later, so ``latest()`` raises
  :class:`~pinsert.base.errors.DeviceTimeout` until the first frame is read out, and when frames
  stop coming.

Every fake records what was asked of it (:attr:`MockDevice.calls`) and offers helpers to
assert on the record. Readings and frames are scripted with a fixed value, a sequence (one
element per sample or frame, the last one held) or a callable of the cell time.

The fakes live in one module per kind of device: :mod:`~pinsert.hal.mock.recording` (the
record of calls and scripted signals every fake shares), :mod:`~pinsert.hal.mock.axes`,
:mod:`~pinsert.hal.mock.motion` (robot, wrist, gripper), :mod:`~pinsert.hal.mock.sensing`
(platform and beams, force sensors), :mod:`~pinsert.hal.mock.optics` (lights, camera),
:mod:`~pinsert.hal.mock.stations` and :mod:`~pinsert.hal.mock.cell`; this module gathers them.

Nothing here moves the clock: the test (or :func:`pinsert.hal.mock.fixtures.tick_until_done`)
advances the :class:`~pinsert.base.clock.SimClock` and the fakes compute their state lazily, exactly,
at the time they are asked.
"""

from __future__ import annotations

from pinsert.hal.mock.axes import MockAxis
from pinsert.hal.mock.cell import MockCell, make_mock_cell
from pinsert.hal.mock.motion import MockGripper, MockRobot, MockWrist
from pinsert.hal.mock.optics import MockCamera, MockLight
from pinsert.hal.mock.recording import Call, MockDevice
from pinsert.hal.mock.sensing import MockForceSensor, MockPlatform
from pinsert.hal.mock.stations import DEFAULT_POSES, MockStations

__all__ = [
    "DEFAULT_POSES",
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
]
