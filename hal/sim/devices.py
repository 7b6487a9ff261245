"""HAL device adapters over the simulated :class:`~pinsert.hal.sim.world.World`.

Each device implements its :mod:`pinsert.hal.interfaces` interface and keeps the world in a
private attribute: skills see only what a real device would report (encoder positions,
gauge readings, frames), never the world's truth.
"""

from __future__ import annotations

import bisect
import logging
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import DeviceFault, DeviceTimeout
from pinsert.hal.interfaces import (
    Axis,
    BeamEvents,
    Camera,
    FixtureState,
    ForceSample,
    ForceSensor,
    Frame,
    Gripper,
    GripperState,
    Light,
    MotionState,
    Platform,
    Robot,
    StationPoses,
    Stations,
    Vec3,
    Wrist,
)
from pinsert.hal.sim._world_gauges import ForceChannel
from pinsert.hal.sim.render import Renderer
from pinsert.hal.sim.world import World

log = logging.getLogger(__name__)

__all__ = [
    "SimAxis",
    "SimCamera",
    "SimForceSensor",
    "SimGripper",
    "SimLight",
    "SimPlatform",
    "SimRobot",
    "SimStations",
    "SimWrist",
]


def recent_samples(ch: ForceChannel, since: float) -> npt.NDArray[np.float64]:
    """``ch.recent(since)`` without gathering the whole ring buffer: the same array.

    A channel's samples are written in time order, so those after ``since`` are the newest
    ``m``; ``m`` is found by bisection over the ring in logical order, and only those ``m``
    are copied (``recent`` indexes and filters all of its capacity, 10 s of samples, on every
    call; the device-health guard asks for 0.2 s every few ticks).
    """
    cap = ch.t.size
    n = min(ch.count, cap)
    if n == 0:
        return np.zeros((0, 2))
    end = ch.count % cap
    t = ch.t
    first = bisect.bisect_right(range(n), since, key=lambda j: t[(end - n + j) % cap])
    idx = np.arange(end - n + first, end) % cap
    return np.stack([t[idx], ch.f[idx] - ch.tare_value], axis=1)


class _SimDevice:
    """Shared plumbing: the private world, the closed flag."""

    name: str
    _world: World
    _closed: bool

    def _w(self) -> World:
        if self._closed:
            raise DeviceFault(self.name, "device is closed")
        self._world.sync()
        return self._world

    def close(self) -> None:
        """Release the device (safe twice)."""
        self._closed = True


class SimAxis(_SimDevice, Axis):
    """One simulated axis (``robot.x``, ``wrist.z``, ``platform``, ...)."""

    def __init__(self, world: World, axis: str) -> None:
        self._world = world
        self._axis = axis
        self._closed = False
        self.name = axis

    @property
    def max_speed(self) -> float:
        """Top speed, units/s."""
        return self._world.axes[self._axis].max_speed

    @property
    def limits(self) -> tuple[float, float]:
        """Soft travel limits."""
        return self._world.axes[self._axis].limits

    def move_to(self, target: float, speed: float | None = None) -> None:
        """Start a move (after the command latency); never blocks."""
        self._w().command_move(self._axis, float(target), speed)

    def jog(self, velocity: float) -> None:
        """Move at ``velocity`` until stopped (brakes to rest at the soft limit)."""
        self._w().command_jog(self._axis, float(velocity))

    def stop(self) -> None:
        """Stop after the stop latency, decelerating at the limit."""
        if self._closed:
            return
        self._w().command_stop(self._axis)

    def position(self) -> float:
        """Encoder position."""
        return self._w().axis_reading(self._axis)[0]

    def velocity(self) -> float:
        """Current velocity."""
        return self._w().axis_reading(self._axis)[1]

    def state(self) -> MotionState:
        """IDLE, MOVING, STOPPING or FAULT."""
        w = self._w()
        return w.axis(self._axis).state_at(w.t)  # axis_reading's state, without its position

    def reset(self) -> None:
        """Clear a stall fault."""
        self._w().reset_axis(self._axis)

    def describe(self) -> dict[str, Any]:
        """Backend, axis name and limits."""
        return {"name": self.name, "backend": "sim", "limits": self.limits, "max_speed": self.max_speed}


class SimRobot(_SimDevice, Robot):
    """The simulated arm: three axes and coordinated gross moves."""

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "robot"
        self.x = SimAxis(world, "robot.x")
        self.y = SimAxis(world, "robot.y")
        self.z = SimAxis(world, "robot.z")

    def move_to(self, target: Vec3, speed: float | None = None) -> None:
        """Start a coordinated straight-line move; all axes arrive together."""
        self._w().command_robot_move(target.as_tuple(), speed)

    def close(self) -> None:
        """Release the robot and its axes."""
        self._closed = True
        for a in (self.x, self.y, self.z):
            a.close()


class SimWrist(_SimDevice, Wrist):
    """The two simulated lead-screw axes."""

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "wrist"
        self.x = SimAxis(world, "wrist.x")
        self.z = SimAxis(world, "wrist.z")

    def close(self) -> None:
        """Release both axes."""
        self._closed = True
        self.x.close()
        self.z.close()


class SimPlatform(_SimDevice, Platform):
    """The simulated fingertip platform and its through-beams."""

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "platform"
        self.axis = SimAxis(world, "platform")

    @property
    def radius(self) -> float:
        """Beam radius on the rim, mm."""
        return self._world.params.platform_radius

    def beam_events(self) -> BeamEvents:
        """Angles at which each beam was interrupted since :meth:`arm_beams`."""
        return self._w().beam_events()

    def arm_beams(self) -> None:
        """Start recording interruptions anew."""
        self._w().arm_beams()

    def beams_blocked(self) -> tuple[bool, bool]:
        """Whether each beam is interrupted now."""
        return self._w().beams_blocked()

    def zero(self) -> None:
        """Declare the current angle zero (platform at rest)."""
        self._w().platform_zero()

    def close(self) -> None:
        """Release the platform."""
        self._closed = True
        self.axis.close()


class SimGripper(_SimDevice, Gripper):
    """The simulated pneumatic fingers."""

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "gripper"

    def open(self) -> None:
        """Start opening."""
        self._w().gripper_command(False)

    def close_fingers(self) -> None:
        """Start closing."""
        self._w().gripper_command(True)

    def state(self) -> GripperState:
        """OPEN, CLOSED or MOVING."""
        return self._w().gripper


class SimForceSensor(_SimDevice, ForceSensor):
    """One simulated fingertip gauge (1 or 2)."""

    def __init__(self, world: World, index: int) -> None:
        self._world = world
        self._closed = False
        self._index = index
        self.name = f"force{index}"

    @property
    def sample_rate(self) -> float:
        """Samples per second."""
        return 1.0 / self._world.params.step

    def latest(self) -> ForceSample:
        """The newest sample; DeviceTimeout when it is older than the sensor's timeout."""
        w = self._w()
        ch = w.forces[self._index - 1]
        last = ch.last_raw()
        timeout = w.params.force.timeout
        if last is None or w.t - last[0] > timeout:
            age = "none yet" if last is None else f"newest is {w.t - last[0]:.3f} s old"
            raise DeviceTimeout(self.name, f"no fresh sample ({age}; allowed {timeout:.3f} s)")
        return ForceSample(last[0], last[1] - ch.tare_value)

    def history(self, seconds: float) -> npt.NDArray[np.float64]:
        """``(n, 2)`` of ``(t, force)`` over the last ``seconds``, oldest first."""
        w = self._w()
        return recent_samples(w.forces[self._index - 1], w.t - seconds)

    def tare(self) -> None:
        """Take the mean of the last 10 ms as zero."""
        w = self._w()
        ch = w.forces[self._index - 1]
        old = ch.tare_value
        recent = ch.recent(w.t - 0.01)
        if recent.size:
            ch.tare_value = float(np.mean(recent[:, 1])) + old

    def describe(self) -> dict[str, Any]:
        """Backend, sample rate and declared noise (N, one standard deviation: the device-health guard's)."""
        return {"name": self.name, "backend": "sim", "sample_rate": self.sample_rate,
                "noise_n": self._w().params.force.noise}


class SimLight(_SimDevice, Light):
    """The front or the back light."""

    def __init__(self, world: World, which: str) -> None:
        self._world = world
        self._closed = False
        self._which = which
        self.name = f"{which}_light"

    def set(self, on: bool, level: float | None = None) -> None:
        """Switch on/off, optionally at a level in [0, 1]."""
        self._w().set_light(self._which, bool(on), None if level is None else float(level))

    def is_on(self) -> bool:
        """Whether switched on."""
        li = self._w().lights
        return li.front_on if self._which == "front" else li.back_on

    def level(self) -> float:
        """The level set (the controller does not know whether the lamp works)."""
        li = self._w().lights
        return float(li.front_level if self._which == "front" else li.back_level)


class SimCamera(_SimDevice, Camera):
    """The simulated camera: frames rendered lazily from world snapshots, cached by number."""

    EXPOSURE_RANGE = (0.05, 20.0)
    GAIN_RANGE = (0.25, 16.0)

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "camera"
        p = world.params
        self._renderer = Renderer(p.camera.model, p.render, np.random.default_rng(world.camera_noise_seed))
        self._cache: dict[int, Frame] = {}
        self.renders = 0
        """How many frames were rendered (lazy rendering is measurable)."""

    @property
    def frame_rate(self) -> float:
        """Frames per second."""
        return self._world.params.camera.fps

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width, height)``."""
        return self._world.params.camera.model.resolution

    def latest(self) -> Frame:
        """The newest delivered frame; DeviceTimeout when there is none or it is too old."""
        w = self._w()
        fps = self.frame_rate
        k = w.newest_frame_number()
        timeout = w.params.camera.timeout
        while k >= 0:
            snap = w.snapshots.get(k)
            if snap is None:
                break
            if not snap.dropped:
                age = w.t - (k + 1) / fps
                if age > timeout + 1e-9:
                    raise DeviceTimeout(
                        self.name, f"no new frame for {age:.3f} s (newest is frame {k}; allowed {timeout:.3f} s)"
                    )
                return self._frame(k)
            k -= 1
        raise DeviceTimeout(self.name, "no frame available yet" if k < 0 else "no frame in the last frames")

    def _frame(self, k: int) -> Frame:
        frame = self._cache.get(k)
        if frame is not None:
            return frame
        w = self._world
        snap = w.snapshots[k]
        model = w.params.camera.model
        if snap.black:
            image = np.zeros((model.height, model.width), dtype=np.uint8)
        else:
            image = self._renderer.render(w.scene(snap))
            self.renders += 1
        image.setflags(write=False)
        frame = Frame(image=image, timestamp=snap.t, number=k)
        self._cache[k] = frame
        for old in [n for n in self._cache if n < k - 8]:
            del self._cache[old]
        return frame

    def set_exposure(self, exposure: float) -> None:
        """Relative exposure, clamped to :attr:`EXPOSURE_RANGE`; used from the next frame."""
        lo, hi = self.EXPOSURE_RANGE
        self._w().exposure = min(max(float(exposure), lo), hi)

    def exposure(self) -> float:
        """The relative exposure in use."""
        return self._w().exposure

    def set_gain(self, gain: float) -> None:
        """Relative gain, clamped to :attr:`GAIN_RANGE`; used from the next frame."""
        lo, hi = self.GAIN_RANGE
        self._w().gain = min(max(float(gain), lo), hi)

    def describe(self) -> dict[str, Any]:
        """Backend, resolution and frame rate."""
        return {"name": self.name, "backend": "sim", "resolution": self.resolution, "frame_rate": self.frame_rate}


class SimStations(_SimDevice, Stations):
    """Fixture, feeder and LED-pin rest."""

    def __init__(self, world: World) -> None:
        self._world = world
        self._closed = False
        self.name = "stations"

    def poses(self) -> StationPoses:
        """Taught poses (as in the cell config's ``stations:``)."""
        return self._world.params.stations

    def load_connector(self, connector: str) -> None:
        """Start placing a connector (LOADING for ``load_time``, then LOADED)."""
        self._w().load_connector(connector)

    def fixture_state(self) -> FixtureState:
        """EMPTY, LOADING or LOADED."""
        return self._w().fixture_state

    def present_pin(self, pin_type: str) -> None:
        """Ask the feeder for a pin."""
        self._w().present_pin(pin_type)

    def pin_ready(self) -> bool:
        """Whether a pin waits at the feeder."""
        return self._w().pin_waiting is not None

    def pin_types(self) -> dict[str, tuple[float, float]]:
        """The feeder's pin types and each one's protrusion range, mm (configuration, not truth)."""
        return {name: (float(pt.protrusion[0]), float(pt.protrusion[1]))
                for name, pt in self._world.params.pin_types.items()}
