"""GRBL devices: axes, robot, wrist, platform (beams on status-report pins), outputs."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

from pinsert.base.errors import DeviceFault, SafetyStop
from pinsert.hal.drivers.grbl_controller import GrblController
from pinsert.hal.drivers.grbl_protocol import LETTERS, TOGGLE_FLOOD, TOGGLE_MIST, Status, _Motion, _Owner
from pinsert.hal.interfaces import (
    Axis,
    BeamEvents,
    Gripper,
    GripperState,
    Light,
    MotionState,
    Platform,
    Robot,
    Vec3,
    Wrist,
)

log = logging.getLogger("pinsert.hal.drivers.grbl")



@dataclass(frozen=True)
class AxisSpec:
    """How one HAL axis maps onto a GRBL axis."""

    letter: str
    sign: float = 1.0
    offset: float = 0.0
    max_speed: float | None = None
    limits: tuple[float, float] | None = None
    units: str = "mm"


class GrblAxis(Axis):
    """One HAL axis on one GRBL axis letter.

    Args:
        controller: The controller it is wired to.
        name: Device name (``robot.x``).
        spec: The mapping.
    """

    def __init__(self, controller: GrblController, name: str, spec: AxisSpec) -> None:
        self.ctl = controller
        self.name = name
        self.spec = spec
        self.index = LETTERS.index(spec.letter)
        self._owner = _Owner(name)
        controller.register(self._owner)
        self._jog_velocity: float | None = None
        self._motion: _Motion | None = None
        self._stopping = False
        self._shift = 0.0  # a work offset kept by the driver (Platform.zero), never written to GRBL
        rate = controller.settings.get(110 + self.index, 500.0) / 60.0
        self._max_speed = spec.max_speed if spec.max_speed is not None else rate
        if spec.max_speed is not None and spec.max_speed > rate + 1e-9:
            log.warning("%s: max_speed %.3g exceeds the controller's $%d (%.3g/s)", name, spec.max_speed,
                        110 + self.index, rate)
        m_lo, m_hi = controller.machine_range(self.index)
        lo, hi = sorted((spec.sign * m_lo + spec.offset, spec.sign * m_hi + spec.offset))
        self._limits = spec.limits if spec.limits is not None else (lo, hi)

    @property
    def owner(self) -> _Owner:
        """Where the controller reports this axis's faults."""
        return self._owner

    @property
    def max_speed(self) -> float:
        """Top speed (units/s)."""
        return self._max_speed

    @property
    def limits(self) -> tuple[float, float]:
        """Soft travel limits (HAL units)."""
        return (self._limits[0] + self._shift, self._limits[1] + self._shift)

    def shift_zero(self, delta: float) -> None:
        """Make every position read ``delta`` less from now on (limits move with it)."""
        self._shift -= delta

    def to_machine(self, value: float) -> float:
        """HAL position -> GRBL machine position."""
        return (value - self.spec.offset - self._shift) / self.spec.sign

    def position(self) -> float:
        """Last reported position."""
        mpos = self.ctl.mpos
        raw = mpos[self.index] if self.index < len(mpos) else 0.0
        return self.spec.sign * raw + self.spec.offset + self._shift

    def velocity(self) -> float:
        """Velocity estimated from successive status reports."""
        vel = self.ctl.velocity
        return self.spec.sign * (vel[self.index] if self.index < len(vel) else 0.0)

    def state(self) -> MotionState:
        """FAULT, STOPPING, MOVING or IDLE."""
        if self.ctl.faulted(self._owner):
            return MotionState.FAULT
        moving = self.ctl.moving(self._owner)
        if self._stopping:
            if self.ctl.cancelling() or moving:
                return MotionState.STOPPING
            self._stopping = False
        if moving:
            return MotionState.MOVING
        self._jog_velocity = None
        return MotionState.IDLE

    def _check_target(self, target: float) -> None:
        lo, hi = self.limits
        if not lo - 1e-9 <= target <= hi + 1e-9:
            raise SafetyStop(self.name, f"target {target:.3f} outside the soft limits [{lo:g}, {hi:g}]")

    def _speed(self, speed: float | None) -> float:
        s = self._max_speed if speed is None else abs(speed)
        if s <= 0:
            raise DeviceFault(self.name, f"speed must be > 0, got {speed}")
        return min(s, self._max_speed)

    def move_to(self, target: float, speed: float | None = None) -> None:
        """Start a move to ``target`` (streamed as short jogs; a new target further along extends it)."""
        self.ctl.check(self._owner)
        self._check_target(target)
        s = self._speed(speed)
        self._jog_velocity = None
        self._go(self.to_machine(target), s)

    def _go(self, final: float, rate: float) -> None:
        m = self._motion
        if m is not None and not self._stopping and self.ctl.extend(m, final, rate):
            return
        if self.ctl.moving(self._owner) or self._stopping:
            self.ctl.jog_cancel(self._owner)
        self._stopping = False
        self._motion = self.ctl.start_segmented(self._owner, self.spec.letter, self.index, final, rate)

    def _start(self, targets: dict[GrblAxis, float], speed: float, jog_velocity: float | None) -> None:
        if self.ctl.moving(self._owner) or self._stopping:
            self.ctl.jog_cancel(self._owner)
        words = " ".join(f"{a.spec.letter}{a.to_machine(t):.4f}" for a, t in targets.items())
        text = f"$J=G53G21{words.replace(' ', '')}F{speed * 60:.3f}"
        motion = _Motion(tuple(a.owner for a in targets), {a.index: 0.0 for a in targets}, text)
        for a in targets:
            a._stopping = False
            a._jog_velocity = jog_velocity if a is self else None
            a._motion = None
        self.ctl.send(text, self._owner, motion)

    def jog(self, velocity: float) -> None:
        """Jog at ``velocity`` towards the soft limit in its direction until stopped."""
        self.ctl.check(self._owner)
        if velocity == 0:
            self.stop()
            return
        v = max(-self._max_speed, min(self._max_speed, velocity))
        if self._jog_velocity is not None and abs(v - self._jog_velocity) < 1e-9 and self.ctl.moving(self._owner):
            return
        target = self.limits[1] if v > 0 else self.limits[0]
        self._go(self.to_machine(target), abs(v))
        self._jog_velocity = v

    def stop(self) -> None:
        """Real-time jog cancel (0x85)."""
        self._jog_velocity = None
        if self.ctl.moving(self._owner):
            self._stopping = True
        self.ctl.jog_cancel(self._owner)

    def reset(self) -> None:
        """Clear the controller's alarm or fault (soft reset if needed, then ``$X``)."""
        self._owner.error = None
        self.ctl.reset()

    def describe(self) -> dict[str, Any]:
        """Axis mapping and controller."""
        return {"name": self.name, "backend": "grbl", **self.ctl.describe(),
                "axis": f"{'-' if self.spec.sign < 0 else ''}{self.spec.letter}", "units": self.spec.units}


class GrblRobot(Robot):
    """The robot's x, y, z on GRBL axes (coordinated moves are one jog line)."""

    def __init__(self, name: str, axes: dict[str, GrblAxis]) -> None:
        self.name = name
        self.x, self.y, self.z = axes["x"], axes["y"], axes["z"]
        self._axes = axes

    def move_to(self, target: Vec3, speed: float | None = None) -> None:
        """Start a coordinated move; ``speed`` is the path speed (default: the slowest axis's top)."""
        axes = [self._axes["x"], self._axes["y"], self._axes["z"]]
        ctls = {id(a.ctl) for a in axes}
        if len(ctls) > 1:
            for a, t in zip(axes, target.as_tuple(), strict=True):
                a.move_to(t, speed)
            return
        lead = axes[0]
        for a, t in zip(axes, target.as_tuple(), strict=True):
            a.ctl.check(a.owner)
            a._check_target(t)
        top = min(a.max_speed for a in axes)
        s = top if speed is None else min(abs(speed), top)
        lead._start(dict(zip(axes, target.as_tuple(), strict=True)), s, None)

    def describe(self) -> dict[str, Any]:
        """Controller and axis mapping."""
        return {"name": self.name, "backend": "grbl", **self.x.describe(),
                "axis": ",".join(f"{k}:{a.describe()['axis']}" for k, a in self._axes.items())}

    def close(self) -> None:
        """Nothing of its own to release."""


class GrblWrist(Wrist):
    """The wrist's x and z on GRBL axes."""

    def __init__(self, name: str, axes: dict[str, GrblAxis]) -> None:
        self.name = name
        self.x, self.z = axes["x"], axes["z"]
        self._axes = axes

    def describe(self) -> dict[str, Any]:
        """Controller and axis mapping."""
        return {"name": self.name, "backend": "grbl", **self.x.describe(),
                "axis": ",".join(f"{k}:{a.describe()['axis']}" for k, a in self._axes.items())}


class GrblPlatform(Platform):
    """The rotating platform on a GRBL axis (degrees), beams on input pins of the status report.

    A beam's angle is the centre of the interval in which it was blocked (where the pin's
    axis crosses the beam, whatever the pin's width); each edge is dated at the midpoint of
    the two status reports around it, so the resolution is the angle turned between two
    reports (speed / poll rate). A turn that ends with the beam still blocked gives the
    entry edge.
    """

    def __init__(self, name: str, axis: GrblAxis, beams: tuple[str, str], radius: float) -> None:
        self.name = name
        self.axis = axis
        self._grbl_axis = axis
        self._beam_pins = beams
        self._radius = radius
        self._blocked = (False, False)
        self._prev_angle: float | None = None
        self._entry: list[float | None] = [None, None]
        self._events: list[float | None] = [None, None]
        self._armed = False
        self._start_angle = 0.0
        self._end_angle = 0.0
        self._lock = threading.Lock()
        axis.ctl.on_status(self._on_status)

    def _on_status(self, status: Status) -> None:
        angle = self.axis.position()
        blocked = (self._beam_pins[0] in status.pins, self._beam_pins[1] in status.pins)
        with self._lock:
            prev = self._prev_angle if self._prev_angle is not None else angle
            edge = (prev + angle) / 2
            if self._armed:
                for i in (0, 1):
                    if self._events[i] is not None:
                        continue
                    if blocked[i] and not self._blocked[i]:
                        self._entry[i] = edge
                    elif not blocked[i] and self._blocked[i] and self._entry[i] is not None:
                        entry = self._entry[i]
                        assert entry is not None
                        self._events[i] = (entry + edge) / 2
                self._end_angle = angle
            self._blocked = blocked
            self._prev_angle = angle

    @property
    def radius(self) -> float:
        """Beam radius (mm), from the device string."""
        return self._radius

    def beam_events(self) -> BeamEvents:
        """Interruption angles since :meth:`arm_beams` (the axis's angles)."""
        with self._lock:
            ev = [e if e is not None else self._entry[i] for i, e in enumerate(self._events)]
            return BeamEvents(self._start_angle, self._end_angle, ev[0], ev[1])

    def arm_beams(self) -> None:
        """Forget recorded interruptions; record anew from the current angle."""
        with self._lock:
            self._events = [None, None]
            self._entry = [None, None]
            self._armed = True
            self._start_angle = self._end_angle = self.axis.position()

    def beams_blocked(self) -> tuple[bool, bool]:
        """Beams blocked at the last status report."""
        return self._blocked

    def zero(self) -> None:
        """Declare the current angle zero (a work offset kept by the driver, not ``G10``)."""
        with self._lock:
            delta = self.axis.position()
            self._grbl_axis.shift_zero(delta)
            self._start_angle -= delta
            self._end_angle -= delta
            self._events = [None if e is None else e - delta for e in self._events]
            self._entry = [None if e is None else e - delta for e in self._entry]
            if self._prev_angle is not None:
                self._prev_angle -= delta

    def describe(self) -> dict[str, Any]:
        """Axis and beam pins."""
        return {**self.axis.describe(), "name": self.name, "beams": ",".join(self._beam_pins)}


_OUTPUTS = {"flood": ("M8", "M9"), "mist": ("M7", "M9"), "spindle": ("M3", "M5")}
_ACCESSORY = {"flood": "F", "mist": "M", "spindle": "SC"}
"""The letters of each output in a status report's ``A:`` field (report.c)."""


class _Output:
    """A controller output (spindle, flood or mist) shared by the devices on one controller."""

    def __init__(self, ctl: GrblController, kind: str, owner: _Owner) -> None:
        self.ctl, self.kind, self.owner = ctl, kind, owner
        self.on = False
        self.level = 1.0
        self.acked_at: float | None = 0.0  # controller time the last switch took effect; None: pending

    def _acked(self) -> None:
        self.acked_at = self.ctl._now()

    def confirmed(self) -> bool | None:
        """The output as the newest status report after the switch tells it (``A:``); None: not told yet."""
        acc = self.ctl.accessories
        if acc is None or self.acked_at is None or self.ctl.accessories_time < self.acked_at:
            return None
        return any(c in acc for c in _ACCESSORY[self.kind])

    def actual(self) -> bool:
        """On or off: the controller's word when it has told it, else the last command."""
        c = self.confirmed()
        return self.on if c is None else c

    def set(self, on: bool, level: float, peers: list[_Output]) -> None:
        self.ctl.check(self.owner)
        self.on, self.level = on, level
        if self.kind == "spindle":
            smax = self.ctl.settings.get(30, 1000.0)
            self.acked_at = None
            self.ctl.send(f"M3S{level * smax:.0f}" if on else "M5", self.owner, on_ok=self._acked)
            return
        other_on = any(p is not self and p.kind in ("flood", "mist") and p.on for p in peers)
        if not on and other_on:
            # M9 would switch the other coolant output off too (a glitch of the gripper):
            # the real-time coolant toggle switches this one alone (Idle, Run, Hold states).
            self.ctl.write_realtime(TOGGLE_FLOOD if self.kind == "flood" else TOGGLE_MIST)
            self.acked_at = self.ctl._now()
            return
        self.acked_at = None
        self.ctl.send(_OUTPUTS[self.kind][0] if on else "M9", self.owner, on_ok=self._acked)


class GrblGripper(Gripper):
    """Pneumatic fingers on a coolant or spindle output; ``settle`` seconds to open or close."""

    def __init__(self, name: str, out: _Output, peers: list[_Output], settle: float, invert: bool) -> None:
        self.name, self._out, self._peers, self._settle, self._invert = name, out, peers, settle, invert
        self._now = out.ctl._now
        self._changed = -1e9
        self._closed = False

    def _switch(self, closed: bool) -> None:
        self._out.set(closed != self._invert, 1.0, self._peers)
        self._closed = closed
        self._changed = self._now()

    def open(self) -> None:
        """Start opening."""
        self._switch(False)

    def close_fingers(self) -> None:
        """Start closing."""
        self._switch(True)

    def state(self) -> GripperState:
        """MOVING until the controller acknowledged the switch and ``settle`` seconds passed."""
        acked = self._out.acked_at
        if acked is None or self._now() - max(acked, self._changed) < self._settle:
            return GripperState.MOVING
        closed = self._out.actual() != self._invert  # the status report's A: when it told it
        return GripperState.CLOSED if closed else GripperState.OPEN

    def describe(self) -> dict[str, Any]:
        """Output used."""
        return {"name": self.name, "backend": "grbl", **self._out.ctl.describe(), "output": self._out.kind}


class GrblLight(Light):
    """A light on the spindle (PWM level) or a coolant output (on/off)."""

    def __init__(self, name: str, out: _Output, peers: list[_Output]) -> None:
        self.name, self._out, self._peers = name, out, peers

    def set(self, on: bool, level: float | None = None) -> None:
        """Switch on or off."""
        lvl = self._out.level if level is None else max(0.0, min(1.0, level))
        self._out.set(on, lvl, self._peers)

    def is_on(self) -> bool:
        """Whether it is on: the status report's ``A:`` field once it told it, else the last command."""
        return self._out.actual()

    def level(self) -> float:
        """The level set."""
        return self._out.level

    def describe(self) -> dict[str, Any]:
        """Output used."""
        return {"name": self.name, "backend": "grbl", **self._out.ctl.describe(), "output": self._out.kind}


