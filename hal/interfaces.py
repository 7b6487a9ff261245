"""The hardware abstraction layer: one interface per device of the cell.

Skills see the cell only through these interfaces. Every backend (the simulated cell, the
mocked HAL, the real drivers) implements them, and every device fails through the error
hierarchy of :mod:`pinsert.base.errors` (:class:`~pinsert.base.errors.DeviceTimeout`,
:class:`~pinsert.base.errors.DeviceFault`, ...) with the device named in the message.

Conventions (world frame of the cell, see BRIEF.md):

* ``yw`` vertical, up; ``xw`` horizontal, parallel to the camera's image x axis; ``zw``
  horizontal, the camera on the ``-zw`` side ("forward" is ``-zw``).
* Lengths in millimetres, angles in degrees, speeds in mm/s or deg/s, forces in newtons,
  times in seconds of the cell's clock.
* Positions are what the device itself knows (its encoders or step counts), never the
  simulator's ground truth.

Motion never blocks: a call starts a motion and returns at once; the caller polls
:meth:`Axis.state` on later ticks. :meth:`Axis.stop` takes effect after the device's stop
latency, then the axis decelerates at its limit.
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt


class MotionState(enum.Enum):
    """What an axis (or a group of axes) is doing."""

    IDLE = "idle"
    """At rest; the last motion finished or was stopped."""
    MOVING = "moving"
    """A move or jog is under way (including the command latency before it starts)."""
    STOPPING = "stopping"
    """A stop was asked for and the axis is decelerating."""
    FAULT = "fault"
    """The axis faulted (stall, alarm, limit); it must be reset before it moves again."""


class Device(abc.ABC):
    """Base of every device: a name, a one-line description, and close().

    ``close()`` must be safe to call twice. Devices are context managers.
    """

    name: str = "device"

    def describe(self) -> dict[str, Any]:
        """Return what the device is (backend, firmware, bus, resolution, ...)."""
        return {"name": self.name, "backend": type(self).__name__}

    def close(self) -> None:  # noqa: B027 - optional hook, default does nothing
        """Release the device. Safe to call more than once."""

    def __enter__(self) -> Device:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Axis(Device):
    """One linear (mm) or rotary (deg) axis."""

    @property
    @abc.abstractmethod
    def max_speed(self) -> float:
        """Top speed in units per second."""

    @property
    @abc.abstractmethod
    def limits(self) -> tuple[float, float]:
        """Soft travel limits (min, max); targets outside them are refused."""

    @abc.abstractmethod
    def move_to(self, target: float, speed: float | None = None) -> None:
        """Start a move to ``target`` at ``speed`` (default: top speed)."""

    @abc.abstractmethod
    def jog(self, velocity: float) -> None:
        """Start moving at ``velocity`` (signed) until stopped or a limit is reached."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop as fast as the axis allows (after its stop latency)."""

    @abc.abstractmethod
    def position(self) -> float:
        """Return the last known position."""

    @abc.abstractmethod
    def velocity(self) -> float:
        """Return the last known velocity (signed)."""

    @abc.abstractmethod
    def state(self) -> MotionState:
        """Return what the axis is doing."""

    def reset(self) -> None:
        """Clear a fault so that the axis may move again."""


@dataclass(frozen=True)
class Vec3:
    """A point or vector in the world frame, millimetres."""

    x: float
    y: float
    z: float

    def __add__(self, other: Vec3) -> Vec3:
        return Vec3(self.x + other.x, self.y + other.y, self.z + other.z)

    def __sub__(self, other: Vec3) -> Vec3:
        return Vec3(self.x - other.x, self.y - other.y, self.z - other.z)

    def as_tuple(self) -> tuple[float, float, float]:
        """Return ``(x, y, z)``."""
        return (self.x, self.y, self.z)


class Robot(Device):
    """The arm: gross moves in x, y, z and fine vertical motion along ``yw``.

    Its position is that of the end effector's reference point: the centre of the
    fingertip platform with both wrist axes at zero.
    """

    x: Axis
    y: Axis
    z: Axis

    @abc.abstractmethod
    def move_to(self, target: Vec3, speed: float | None = None) -> None:
        """Start a coordinated gross move to ``target``."""

    def position(self) -> Vec3:
        """Return the end effector's reference point."""
        return Vec3(self.x.position(), self.y.position(), self.z.position())

    def state(self) -> MotionState:
        """FAULT if any axis faulted, else MOVING/STOPPING if any moves, else IDLE."""
        states = [a.state() for a in (self.x, self.y, self.z)]
        for s in (MotionState.FAULT, MotionState.STOPPING, MotionState.MOVING):
            if s in states:
                return s
        return MotionState.IDLE

    def stop(self) -> None:
        """Stop every axis."""
        for a in (self.x, self.y, self.z):
            a.stop()


class Wrist(Device):
    """The two lead-screw sections that translate the gripped pin along ``xw`` and ``zw``."""

    x: Axis
    z: Axis

    def stop(self) -> None:
        """Stop both axes."""
        self.x.stop()
        self.z.stop()

    def state(self) -> MotionState:
        """The combined state of both axes (as :meth:`Robot.state`)."""
        states = [self.x.state(), self.z.state()]
        for s in (MotionState.FAULT, MotionState.STOPPING, MotionState.MOVING):
            if s in states:
                return s
        return MotionState.IDLE


@dataclass(frozen=True)
class BeamEvents:
    """Platform angles (deg) at which each through-beam was first interrupted in a turn.

    ``None`` where a beam was never interrupted during the turn.
    """

    start_angle: float
    end_angle: float
    beam1: float | None
    beam2: float | None


class Platform(Device):
    """The stepper-driven rotating platforms in the fingertips, and their two beams.

    The platform turns the gripped pin about ``xw``. Its angle is in degrees, counter-clockwise
    seen from ``+xw``, zero where it starts after a grasp. ``radius`` is the rim radius (mm)
    at which the two through-beams sit, at +90 and -90 degrees from the platform's zero
    reference direction (which points along ``-zw``, toward the camera).
    """

    axis: Axis

    @property
    @abc.abstractmethod
    def radius(self) -> float:
        """The beams' radius on the rim, mm (a dimension of the end effector)."""

    @abc.abstractmethod
    def beam_events(self) -> BeamEvents:
        """Interruption angles recorded since the last :meth:`arm_beams`."""

    @abc.abstractmethod
    def arm_beams(self) -> None:
        """Forget recorded interruptions; record anew from the current angle."""

    @abc.abstractmethod
    def beams_blocked(self) -> tuple[bool, bool]:
        """Whether beam 1 and beam 2 are interrupted right now."""

    @abc.abstractmethod
    def zero(self) -> None:
        """Declare the current angle zero (done after each grasp, platform at rest)."""


class GripperState(enum.Enum):
    """Pneumatic finger state."""

    OPEN = "open"
    CLOSED = "closed"
    MOVING = "moving"


class Gripper(Device):
    """Pneumatic on/off fingers."""

    @abc.abstractmethod
    def open(self) -> None:
        """Start opening."""

    @abc.abstractmethod
    def close_fingers(self) -> None:
        """Start closing (``close()`` releases the device, so this has another name)."""

    @abc.abstractmethod
    def state(self) -> GripperState:
        """Return the fingers' state."""


@dataclass(frozen=True)
class ForceSample:
    """One force reading: time (s, cell clock) and force along ``yw`` (N, compression > 0)."""

    t: float
    force: float


class ForceSensor(Device):
    """A strain-gauge fingertip force sensor along ``yw``.

    Compression (the pin pushed up by the connector) reads positive.
    """

    @property
    @abc.abstractmethod
    def sample_rate(self) -> float:
        """Samples per second."""

    @abc.abstractmethod
    def latest(self) -> ForceSample:
        """The newest sample. Raises DeviceTimeout when it is older than the device allows."""

    @abc.abstractmethod
    def history(self, seconds: float) -> npt.NDArray[np.float64]:
        """Samples of the last ``seconds``: an ``(n, 2)`` array of ``(t, force)``, oldest first."""

    @abc.abstractmethod
    def tare(self) -> None:
        """Take the current reading as zero."""


class Light(Device):
    """A light that is on or off, at a level in [0, 1]."""

    @abc.abstractmethod
    def set(self, on: bool, level: float | None = None) -> None:
        """Switch on or off; ``level`` (0..1) when given."""

    @abc.abstractmethod
    def is_on(self) -> bool:
        """Whether it is on."""

    @abc.abstractmethod
    def level(self) -> float:
        """The level it is set to (0..1)."""


@dataclass(frozen=True)
class Frame:
    """One camera frame: 8-bit grey image (rows, cols), timestamp (s), frame number."""

    image: npt.NDArray[np.uint8]
    timestamp: float
    number: int


class Camera(Device):
    """The fixed, uncalibrated camera."""

    @property
    @abc.abstractmethod
    def frame_rate(self) -> float:
        """Frames per second."""

    @property
    @abc.abstractmethod
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""

    @abc.abstractmethod
    def latest(self) -> Frame:
        """The newest complete frame (never blocks). Raises DeviceTimeout if none is fresh."""

    @abc.abstractmethod
    def set_exposure(self, exposure: float) -> None:
        """Relative exposure (1.0 nominal); the device clamps to what it offers."""

    @abc.abstractmethod
    def exposure(self) -> float:
        """The relative exposure in use."""

    def set_gain(self, gain: float) -> None:
        """Relative sensor gain (1.0 nominal), where the device offers it."""


class FixtureState(enum.Enum):
    """What the connector fixture holds."""

    EMPTY = "empty"
    LOADING = "loading"
    LOADED = "loaded"


@dataclass(frozen=True)
class StationPoses:
    """Taught robot positions of the cell's stations (robot coordinates, mm).

    These are the cell's own teach points, as a person would jog the robot to them: the
    fixture's nominal position (the connector's real pose is uncertain around it), where
    pins are picked from the feeder, and where the LED pin rests.
    """

    fixture: Vec3
    feeder: Vec3
    led_rest: Vec3
    safe_height: float


class Stations(Device):
    """The cell's stations: connector fixture, pin feeder, LED-pin rest."""

    @abc.abstractmethod
    def poses(self) -> StationPoses:
        """The taught positions of the stations."""

    @abc.abstractmethod
    def load_connector(self, connector: str) -> None:
        """Start placing a connector of the given type in the fixture."""

    @abc.abstractmethod
    def fixture_state(self) -> FixtureState:
        """What the fixture holds."""

    @abc.abstractmethod
    def present_pin(self, pin_type: str) -> None:
        """Ask the feeder to present the next pin of ``pin_type`` at the feeder pose."""

    @abc.abstractmethod
    def pin_ready(self) -> bool:
        """Whether a pin waits at the feeder."""


@dataclass
class Cell:
    """Every device of one cell, opened from a cell config. A context manager.

    ``close()`` closes every device that was opened, in reverse order, and is safe to call
    twice. ``options`` carries the cell config's free-form section (tick rate, force limit,
    ...), never simulator truth.
    """

    name: str
    clock: Any
    robot: Robot
    wrist: Wrist
    platform: Platform
    gripper: Gripper
    forces: Sequence[ForceSensor]
    front_light: Light
    back_light: Light
    camera: Camera
    stations: Stations
    options: dict[str, Any] = field(default_factory=dict)
    _closers: list[Device] = field(default_factory=list, repr=False)
    _closed: bool = field(default=False, repr=False)

    def devices(self) -> dict[str, Device]:
        """Every device by its role name."""
        out: dict[str, Device] = {
            "robot": self.robot,
            "wrist": self.wrist,
            "platform": self.platform,
            "gripper": self.gripper,
            "front_light": self.front_light,
            "back_light": self.back_light,
            "camera": self.camera,
            "stations": self.stations,
        }
        for i, f in enumerate(self.forces, start=1):
            out[f"force{i}"] = f
        return out

    def stop_all(self) -> None:
        """Stop every motion of the cell (robot, wrist, platform)."""
        for stop in (self.robot.stop, self.wrist.stop, self.platform.axis.stop):
            try:
                stop()
            except Exception:
                continue

    def close(self) -> None:
        """Stop all motion and close every device; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self.stop_all()
        finally:
            devices = self._closers or list(self.devices().values())
            for dev in reversed(devices):
                try:
                    dev.close()
                except Exception:
                    continue

    def __enter__(self) -> Cell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
