"""The black box's tape: what the skills received from the cell, recorded at the HAL boundary.

:class:`Tape` keeps bounded ring buffers of the frames the skills grabbed, the force samples,
axis positions and states, beam states and light settings they read or set, and the commands
they gave; :func:`tap_cell` wraps every device of a cell in a recording proxy that calls the
device exactly as the skill did, once, and notes the answer. Nothing is read again (reading a
simulated device renders frames and draws noise: an extra read would change the run).
:mod:`pinsert.app.blackbox` writes a failed skill's entry from the tape, and
:mod:`pinsert.app.trace` the run's whole signal trace.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Callable
from typing import Any, cast

import numpy as np

from pinsert.hal.interfaces import Cell, Frame

__all__ = ["Tape", "tap_cell"]


class Tape:
    """What the skills received, in bounded ring buffers (signals, frames, commands).

    Args:
        clock: The cell's clock (the time of each read).
        seconds: How far back the signals and commands are kept (about: each signal keeps at
            most ``seconds`` at 4 kHz worth of reads, and is cut to ``seconds`` when written).
        frames: How many distinct frames are kept.
    """

    def __init__(self, clock: Any, seconds: float = 2.0, frames: int = 3) -> None:
        self.clock = clock
        self.seconds = float(seconds)
        self._per_signal = max(16, int(self.seconds * 4000))
        self.signals: dict[str, deque[tuple[float, Any]]] = {}
        self.frames: deque[Frame] = deque(maxlen=max(int(frames), 1))
        self.commands: deque[tuple[float, str, str, str]] = deque(maxlen=400)

    def now(self) -> float:
        """The cell clock's time."""
        return float(self.clock.now())

    def channel(self, signal: str) -> deque[tuple[float, Any]]:
        """The ring buffer of ``signal``: ``(t, value)`` in time order (several at one time: the last counts)."""
        q = self.signals.get(signal)
        if q is None:
            q = self.signals[signal] = deque(maxlen=self._per_signal)
        return q

    def note(self, signal: str, value: Any, t: float | None = None) -> None:
        """Record one value of ``signal`` at ``t`` (default now); a later value at the same time replaces it."""
        self.channel(signal).append((self.now() if t is None else t, value))

    def note_samples(self, signal: str, samples: Any) -> None:
        """Record force samples ``(t, value)`` (an ``(n, 2)`` array, oldest first) not seen before."""
        arr = np.asarray(samples, dtype=float)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] < 2:
            return
        q = self.channel(signal)
        if q:
            arr = arr[arr[:, 0] > q[-1][0]]
        q.extend(zip(arr[:, 0].tolist(), arr[:, 1].tolist(), strict=True))

    def note_frame(self, frame: Frame) -> None:
        """Keep a frame a skill received (each frame once)."""
        if not self.frames or self.frames[-1].number != frame.number:
            if any(f.number == frame.number for f in self.frames):
                return
            self.frames.append(frame)

    def note_command(self, device: str, call: str, detail: str = "") -> None:
        """Record a command given to a device, or an error it answered with."""
        self.commands.append((self.now(), device, call, detail))

    def signal_rows(self, until: float) -> tuple[list[str], list[list[str]]]:
        """``signals.csv``: the column names and the rows of the last :attr:`seconds` before ``until``."""
        since = until - self.seconds
        names = sorted(self.signals, key=_signal_order)
        times: dict[float, dict[str, Any]] = {}
        for name in names:
            for t, value in self.signals[name]:
                if since <= t <= until + 1e-12:
                    times.setdefault(t, {})[name] = value
        rows = [[f"{t:.6f}", *(_cell_text(times[t].get(n)) for n in names)] for t in sorted(times)]
        return ["t", *names], rows

    def command_rows(self, until: float) -> list[list[str]]:
        """``commands.csv``: the rows of the last :attr:`seconds` before ``until``."""
        since = until - self.seconds
        return [[f"{t:.6f}", d, c, x] for t, d, c, x in self.commands if since <= t <= until + 1e-12]


_ORDER = ("force", "robot.", "wrist.", "platform", "gripper", "front_light", "back_light", "camera", "stations")


def _signal_order(name: str) -> tuple[int, str]:
    for i, prefix in enumerate(_ORDER):
        if name.startswith(prefix):
            return i, name
    return len(_ORDER), name


def _cell_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, enum.Enum):
        return str(value.value)
    return str(value)


# -- the tap: recording proxies of the cell's devices -------------------------------------------


class _Tap:
    """A device seen through the tape: every attribute is the device's own, some calls are noted."""

    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        object.__setattr__(self, "_device", device)
        object.__setattr__(self, "_role", role)
        object.__setattr__(self, "_tape", tape)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._device, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._device, name, value)

    def __repr__(self) -> str:
        return f"<tap of {self._device!r}>"

    def _call(self, call: str, fn: Callable[[], Any], detail: str = "") -> Any:
        """Call the device; note the command, or the error it raised (then raise it on)."""
        try:
            out = fn()
        except Exception as exc:
            self._tape.note_command(self._role, call, f"{detail} -> {type(exc).__name__}: {exc}".strip())
            raise
        self._tape.note_command(self._role, call, detail)
        return out

    def _read(self, fn: Callable[[], Any], call: str) -> Any:
        """Read the device; an error it raises is noted (then raised on)."""
        try:
            return fn()
        except Exception as exc:
            self._tape.note_command(self._role, call, f"-> {type(exc).__name__}: {exc}")
            raise


class _AxisTap(_Tap):
    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        super().__init__(device, role, tape)
        object.__setattr__(self, "_now", tape.clock.now)
        object.__setattr__(self, "_pos", tape.channel(role))
        object.__setattr__(self, "_st", tape.channel(f"{role}.state"))

    def position(self) -> float:
        try:
            x = self._device.position()
        except Exception as exc:
            self._tape.note_command(self._role, "position", f"-> {type(exc).__name__}: {exc}")
            raise
        self._pos.append((self._now(), x))
        return cast(float, x)

    def state(self) -> Any:
        try:
            s = self._device.state()
        except Exception as exc:
            self._tape.note_command(self._role, "state", f"-> {type(exc).__name__}: {exc}")
            raise
        self._st.append((self._now(), s))
        return s

    def move_to(self, target: float, speed: float | None = None) -> None:
        self._call("move_to", lambda: self._device.move_to(target, speed), f"{target:.4g} at {speed}")

    def jog(self, velocity: float) -> None:
        self._call("jog", lambda: self._device.jog(velocity), f"{velocity:.4g}")

    def stop(self) -> None:
        self._call("stop", self._device.stop)

    def reset(self) -> None:
        self._call("reset", self._device.reset)


class _GroupTap(_Tap):
    """The robot or the wrist: its axes are taps too."""

    AXES: tuple[str, ...] = ()

    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        super().__init__(device, role, tape)
        for a in self.AXES:
            object.__setattr__(self, a, _AxisTap(getattr(device, a), f"{role}.{a}", tape))

    def state(self) -> Any:
        s = self._read(self._device.state, "state")
        self._tape.note(f"{self._role}.state", s)
        return s

    def stop(self) -> None:
        self._call("stop", self._device.stop)


class _RobotTap(_GroupTap):
    AXES = ("x", "y", "z")

    def position(self) -> Any:
        p = self._read(self._device.position, "position")
        for a in self.AXES:
            self._tape.note(f"{self._role}.{a}", float(getattr(p, a)))
        return p

    def move_to(self, target: Any, speed: float | None = None) -> None:
        self._call("move_to", lambda: self._device.move_to(target, speed), f"{target} at {speed}")


class _WristTap(_GroupTap):
    AXES = ("x", "z")


class _PlatformTap(_Tap):
    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        super().__init__(device, role, tape)
        object.__setattr__(self, "axis", _AxisTap(device.axis, role, tape))

    def beams_blocked(self) -> tuple[bool, bool]:
        b = self._read(self._device.beams_blocked, "beams_blocked")
        self._tape.note(f"{self._role}.beam1", bool(b[0]))
        self._tape.note(f"{self._role}.beam2", bool(b[1]))
        return cast(tuple[bool, bool], b)

    def beam_events(self) -> Any:
        ev = self._read(self._device.beam_events, "beam_events")
        self._tape.note_command(self._role, "beam_events", f"-> beam1 {ev.beam1}, beam2 {ev.beam2} "
                                                         f"(turn {ev.start_angle:.4g}..{ev.end_angle:.4g})")
        return ev

    def arm_beams(self) -> None:
        self._call("arm_beams", self._device.arm_beams)

    def zero(self) -> None:
        self._call("zero", self._device.zero)


class _GripperTap(_Tap):
    def open(self) -> None:
        self._call("open", self._device.open)

    def close_fingers(self) -> None:
        self._call("close_fingers", self._device.close_fingers)

    def state(self) -> Any:
        s = self._read(self._device.state, "state")
        self._tape.note(self._role, s)
        return s


class _ForceTap(_Tap):
    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        super().__init__(device, role, tape)
        object.__setattr__(self, "_q", tape.channel(role))

    def latest(self) -> Any:
        try:
            s = self._device.latest()
        except Exception as exc:
            self._tape.note_command(self._role, "latest", f"-> {type(exc).__name__}: {exc}")
            raise
        q = self._q
        if not q or q[-1][0] < s.t:
            q.append((s.t, s.force))
        return s

    def history(self, seconds: float) -> Any:
        try:
            h = self._device.history(seconds)
        except Exception as exc:
            self._tape.note_command(self._role, "history", f"-> {type(exc).__name__}: {exc}")
            raise
        self._tape.note_samples(self._role, h)
        return h

    def tare(self) -> None:
        self._call("tare", self._device.tare)


class _LightTap(_Tap):
    def set(self, on: bool, level: float | None = None) -> None:
        self._call("set", lambda: self._device.set(on, level), f"on={on} level={level}")
        self._tape.note(self._role, (level if level is not None else 1.0) if on else 0.0)

    def is_on(self) -> bool:
        on = self._read(self._device.is_on, "is_on")
        return cast(bool, on)

    def level(self) -> float:
        lv = self._read(self._device.level, "level")
        return cast(float, lv)


class _CameraTap(_Tap):
    def __init__(self, device: Any, role: str, tape: Tape) -> None:
        super().__init__(device, role, tape)
        object.__setattr__(self, "_now", tape.clock.now)
        object.__setattr__(self, "_q", tape.channel("camera.frame"))

    def latest(self) -> Frame:
        try:
            frame = self._device.latest()
        except Exception as exc:
            self._tape.note_command(self._role, "latest", f"-> {type(exc).__name__}: {exc}")
            raise
        frames = self._tape.frames
        if not frames or frames[-1].number != frame.number:
            self._tape.note_frame(frame)
        self._q.append((self._now(), frame.number))
        return cast(Frame, frame)

    def set_exposure(self, exposure: float) -> None:
        self._call("set_exposure", lambda: self._device.set_exposure(exposure), f"{exposure:.4g}")

    def set_gain(self, gain: float) -> None:
        self._call("set_gain", lambda: self._device.set_gain(gain), f"{gain:.4g}")


class _StationsTap(_Tap):
    def load_connector(self, connector: str) -> None:
        self._call("load_connector", lambda: self._device.load_connector(connector), connector)

    def present_pin(self, pin_type: str) -> None:
        self._call("present_pin", lambda: self._device.present_pin(pin_type), pin_type)

    def fixture_state(self) -> Any:
        s = self._read(self._device.fixture_state, "fixture_state")
        self._tape.note("stations.fixture", s)
        return s

    def pin_ready(self) -> bool:
        r = self._read(self._device.pin_ready, "pin_ready")
        self._tape.note("stations.pin_ready", bool(r))
        return cast(bool, r)


def tap_cell(cell: Cell, tape: Tape) -> Cell:
    """The cell as the skills should see it: the same devices, each call noted on ``tape``.

    The returned cell is a view: closing it closes nothing (the caller closes ``cell``).
    """
    t: Any = tape
    tapped = Cell(
        name=cell.name,
        clock=cell.clock,
        robot=cast(Any, _RobotTap(cell.robot, "robot", t)),
        wrist=cast(Any, _WristTap(cell.wrist, "wrist", t)),
        platform=cast(Any, _PlatformTap(cell.platform, "platform", t)),
        gripper=cast(Any, _GripperTap(cell.gripper, "gripper", t)),
        forces=tuple(cast(Any, _ForceTap(f, f"force{i}", t)) for i, f in enumerate(cell.forces, start=1)),
        front_light=cast(Any, _LightTap(cell.front_light, "front_light", t)),
        back_light=cast(Any, _LightTap(cell.back_light, "back_light", t)),
        camera=cast(Any, _CameraTap(cell.camera, "camera", t)),
        stations=cast(Any, _StationsTap(cell.stations, "stations", t)),
        options=cell.options,
    )
    tapped._closed = True  # a view: the run closes the real cell
    return tapped
