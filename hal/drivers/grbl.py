"""GRBL 1.1 motion controllers over serial: robot, wrist and platform axes, gripper, lights.

One :class:`GrblController` per serial port, shared by every role that names the port (the
backend is instantiated once per cell). Device strings::

    robot:       grbl:///dev/ttyUSB0?map=x:X,y:Y,z:Z
    wrist:       grbl:///dev/ttyUSB1?map=x:X,z:-Z
    platform:    grbl:///dev/ttyUSB1?axis=Y&beams=P,D&radius=6
    gripper:     grbl:///dev/ttyUSB1?output=flood          # M8 closes, M9 opens
    front_light: grbl:///dev/ttyUSB1?output=spindle        # M3 S<level * smax>, M5
    back_light:  grbl:///dev/ttyUSB1?output=mist           # M7 / M9

The port part is anything :func:`serial.serial_for_url` opens (``/dev/ttyUSB0``,
``loop://``, ``socket://host:port``, ``spy:///dev/ttyUSB0?file=log.txt``); write ``grbl://``
followed by the port (``grbl://socket://host:23?map=...`` works too). Port options are
``baud`` (115200), ``timeout`` (s, 2.0: a response or status report overdue by this much is a
fault), ``poll_hz`` (status reports per second, 50), ``home`` (run ``$H`` at open),
``unlock`` (send ``$X`` at open when the controller starts locked). Axis details come from the
``backends.grbl.axes`` section, keyed ``role.axis`` (``robot.x``, ``platform``)::

    backends:
      grbl:
        axes:
          robot.y: {max_speed: 50, limits: [-10, 120], offset: 100}

``hal = sign * (machine position) + offset``; ``max_speed`` (units/s) defaults to the
controller's ``$11x`` rate, ``limits`` to ``+-$13x`` (shifted by the offset).

Every motion is a jog (``$J=G53 G21 ... F...``), so every stop is the real-time jog cancel
0x85, which GRBL executes at once and which flushes queued jogs. HAL calls never wait for the
controller: lines go to a send queue that an I/O thread streams with GRBL's character-counting
protocol (128-byte RX buffer), the same thread polls ``?`` and parses every response. Axes of
one controller share its one motion stream: a move of one axis queues behind another's.
"""

from __future__ import annotations

import contextlib
import logging
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import serial

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, DeviceFault, DeviceNotFound, DeviceTimeout, HalError, SafetyStop
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext
from pinsert.hal.drivers.grbl_codes import alarm_meaning, error_meaning
from pinsert.hal.interfaces import (
    Axis,
    BeamEvents,
    Device,
    Gripper,
    GripperState,
    Light,
    MotionState,
    Platform,
    Robot,
    Vec3,
    Wrist,
)

log = logging.getLogger(__name__)

RX_BUFFER_SIZE = 128
JOG_CANCEL = b"\x85"
SOFT_RESET = b"\x18"
FEED_HOLD = b"!"
CYCLE_START = b"~"
TOGGLE_FLOOD = b"\xa0"
TOGGLE_MIST = b"\xa1"
LETTERS = "XYZABC"
_STATUS = re.compile(r"^<([A-Za-z]+)(?::(\d))?((?:\|[^|>]*)*)>$")


@dataclass(frozen=True)
class Status:
    """One parsed GRBL status report (``<Idle|MPos:...|FS:...>``).

    Attributes:
        state: ``Idle``, ``Run``, ``Hold``, ``Jog``, ``Alarm``, ``Door``, ``Check``, ``Home``, ``Sleep``.
        substate: The number after ``Hold:``/``Door:``, or None.
        mpos: Machine position (from MPos, or WPos + the last WCO), or None.
        wpos: Work position, or None.
        wco: Work coordinate offset when reported, or None.
        feed: Current feed (units/min).
        spindle: Spindle speed.
        pins: Active input pins (``Pn:`` letters).
        buffer: ``(planner blocks free, RX bytes free)`` when reported.
    """

    state: str
    substate: int | None
    mpos: tuple[float, ...] | None
    wpos: tuple[float, ...] | None
    wco: tuple[float, ...] | None
    feed: float
    spindle: float
    pins: str
    buffer: tuple[int, int] | None


def parse_status(line: str) -> Status:
    """Parse a status report line.

    Raises:
        ValueError: when the line is not a well-formed GRBL 1.1 status report.
    """
    m = _STATUS.match(line.strip())
    if not m:
        raise ValueError(f"not a status report: {line!r}")
    fields: dict[str, str] = {}
    for part in m.group(3).split("|")[1:]:
        key, _, value = part.partition(":")
        fields[key] = value

    def vec(key: str) -> tuple[float, ...] | None:
        if key not in fields:
            return None
        return tuple(float(v) for v in fields[key].split(","))

    fs = fields.get("FS") or fields.get("F") or "0"
    feed_parts = [float(v) for v in fs.split(",")]
    bf = fields.get("Bf")
    buffer = None
    if bf:
        a, b = bf.split(",")
        buffer = (int(a), int(b))
    return Status(
        state=m.group(1),
        substate=int(m.group(2)) if m.group(2) else None,
        mpos=vec("MPos"),
        wpos=vec("WPos"),
        wco=vec("WCO"),
        feed=feed_parts[0],
        spindle=feed_parts[1] if len(feed_parts) > 1 else 0.0,
        pins=fields.get("Pn", ""),
        buffer=buffer,
    )


@dataclass
class _Line:
    text: str
    owner: _Owner | None
    motion: _Motion | None = None
    sent_at: float = 0.0
    sync: threading.Event | None = None
    reply: list[str] = field(default_factory=list)
    epoch: int = 0
    on_ok: Callable[[], None] | None = None


@dataclass
class _Motion:
    """A jog sent on behalf of some axes; done once acknowledged and the controller is Idle."""

    owners: tuple[_Owner, ...]
    velocity: dict[int, float]
    text: str = ""
    acked_at_request: int | None = None
    done: bool = False
    cancelled: bool = False
    # A single-axis motion streamed as short jogs (GRBL's jogging.md): new targets further
    # along the way extend it without a stop.
    letter: str = ""
    index: int = -1
    final: float = 0.0  # machine target
    rate: float = 0.0  # units/s
    sent_to: float | None = None  # end of the last segment sent (None: start from the position)
    final_line: _Line | None = None

    @property
    def segmented(self) -> bool:
        return self.index >= 0


class _Owner:
    """Something a response or a fault is reported to (an axis or an output device)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.error: HalError | None = None


class GrblController:
    """One GRBL controller on one serial port, shared by the devices on it.

    Args:
        port: Anything :func:`serial.serial_for_url` opens.
        baud: Baud rate.
        timeout: Seconds a response, status report or reconnect may be overdue.
        poll_hz: Status reports asked for per second.
        name: Name used in messages.
        opener: Opens the port (tests may pass a fault-injecting one).
        clock: Time source for polling, velocities and the watchdog (default: monotonic wall time).
        pump: When given, there is no I/O thread: the caller runs :meth:`io_step` and
            :meth:`read_exactly` (lock-step with an emulator on a simulated clock), and waits in
            set-up call ``pump()`` instead of sleeping.
    """

    def __init__(
        self,
        port: str,
        *,
        baud: int = 115200,
        timeout: float = 2.0,
        poll_hz: float = 50.0,
        name: str | None = None,
        opener: Callable[[str, int], serial.SerialBase] | None = None,
        clock: Callable[[], float] | None = None,
        pump: Callable[[], None] | None = None,
    ) -> None:
        self.port = port
        self._now: Callable[[], float] = clock or time.monotonic
        self.pump = pump
        self.bytes_out = 0
        self.bytes_in = 0
        self.baud = baud
        self.timeout = timeout
        self.poll_period = 1.0 / poll_hz
        self.name = name or f"grbl {port}"
        self._opener = opener or (lambda url, baud: serial.serial_for_url(url, baudrate=baud, timeout=0.002))
        self._lock = threading.RLock()
        self._wlock = threading.Lock()
        self._ser: serial.SerialBase | None = None
        self._rxbuf = bytearray()
        self._queue: deque[_Line] = deque()
        self._inflight: deque[_Line] = deque()
        self._motions: list[_Motion] = []
        self._owners: list[_Owner] = []
        self.settings: dict[int, float] = {}
        self.version = ""
        self.options = ""
        self.messages: deque[str] = deque(maxlen=50)
        self.status: Status | None = None
        self.status_time = 0.0
        self.mpos: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._prev_mpos: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._prev_time = 0.0
        self.velocity: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._wco: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._requests = 0  # '?' written
        self._reports = 0  # status reports parsed
        self._cancel_at: int | None = None  # requests count when a jog cancel was written
        self._banner = threading.Event()
        self._expect_reset = False
        self.alarm: int | None = None
        self.fault: str | None = None
        self.need_reset = False
        self._epoch = 0  # bumped by reset(): lines queued before it are dropped by the reset
        self._resetting = False
        self.connected = False
        self._lost_at = 0.0
        self._last_poll = 0.0
        self._listeners: list[Callable[[Status], None]] = []
        self._running = False
        self._thread: threading.Thread | None = None

    # -- opening -----------------------------------------------------------------------------

    def open(self, *, home: bool = False, unlock: bool = False) -> None:
        """Open the port, wait for the banner (soft-reset if none), read ``$$`` and ``$I``.

        Raises:
            DeviceNotFound: the port cannot be opened.
            DeviceTimeout: the controller does not answer like GRBL.
        """
        try:
            self._ser = self._opener(self.port, self.baud)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceNotFound(self.name, f"cannot open serial port '{self.port}': {exc}") from None
        self.connected = True
        self._running = True
        if self.pump is None:
            self._thread = threading.Thread(target=self._run, name=f"grbl-io {self.port}", daemon=True)
            self._thread.start()
        try:
            self._handshake()
            if self.alarm is not None or (self.status is not None and self.status.state == "Alarm"):
                if home:
                    self.command_sync("$H", timeout=max(self.timeout, 60.0))
                elif unlock:
                    self.command_sync("$X")
                self._wait_status()
                if self.status is not None and self.status.state != "Alarm":
                    self.alarm = None
                    self.fault = None
        except BaseException:
            self.close()
            raise

    def _wait(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Wait (wall time) until ``cond()``; pumping the lock-step link instead of sleeping."""
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                return False
            if self.pump is not None:
                self.pump()
            else:
                time.sleep(0.002)
        return True

    def _handshake(self) -> None:
        first_wait = 0.02 if self.pump is not None else min(0.5, self.timeout)
        if not self._wait(self._banner.is_set, first_wait):
            self._expect_reset = True
            self._write(SOFT_RESET)
            if not self._wait(self._banner.is_set, self.timeout):
                raise DeviceTimeout(
                    self.name,
                    f"no GRBL banner on '{self.port}' within {self.timeout:g} s after a soft reset "
                    f"(is it a GRBL 1.1 controller, at {self.baud} baud?)",
                )
        self._expect_reset = False
        for line in self.command_sync("$$"):
            m = re.fullmatch(r"\$(\d+)=([-+]?\d*\.?\d+)", line)
            if m:
                self.settings[int(m.group(1))] = float(m.group(2))
        for line in self.command_sync("$I"):
            if line.startswith("[VER:"):
                self.version = line[5:-1].split(":", 1)[0]
            elif line.startswith("[OPT:"):
                self.options = line[5:-1]
        self._wait_status()

    def _wait_status(self) -> None:
        start = self._reports

        def two_reports() -> bool:
            if self.pump is not None:
                self._last_poll = -1e9  # cell time stands still during set-up: ask at once
            return self._reports > start + 1

        if not self._wait(two_reports, self.timeout):
            raise DeviceTimeout(self.name, f"no status report within {self.timeout:g} s")

    def command_sync(self, text: str, timeout: float | None = None) -> list[str]:
        """Send one line and wait for its ``ok`` (for set-up only, never in a tick).

        Returns:
            The lines the controller sent between the command and its ``ok``.

        Raises:
            DeviceFault: the controller answered ``error:N`` or raised an alarm.
            DeviceTimeout: no answer in time.
        """
        line = _Line(text, None, sync=threading.Event())
        with self._lock:
            self._queue.append(line)
        assert line.sync is not None
        event = line.sync
        if not self._wait(event.is_set, timeout or self.timeout):
            with self._lock:
                if line in self._queue:
                    self._queue.remove(line)
            raise DeviceTimeout(self.name, f"no answer to '{text}' within {timeout or self.timeout:g} s")
        last = line.reply[-1] if line.reply else ""
        if last.startswith("error:"):
            code = int(last[6:]) if last[6:].isdigit() else -1
            raise DeviceFault(self.name, f"'{text}' refused: {last} ({error_meaning(code)})")
        if last.startswith("ALARM:"):
            code = int(last[6:]) if last[6:].isdigit() else -1
            raise DeviceFault(self.name, f"'{text}': {last} ({alarm_meaning(code)})")
        return line.reply[:-1]

    # -- closing -----------------------------------------------------------------------------

    def close(self) -> None:
        """Cancel any jog, stop the I/O thread, close the port. Safe to call twice."""
        if self._ser is not None and self.connected:
            with contextlib.suppress(Exception):
                self._write(JOG_CANCEL)
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._ser is not None:
            with contextlib.suppress(Exception):
                self._ser.close()
            self._ser = None
        self.connected = False

    # -- host-side API used by the devices ---------------------------------------------------

    def register(self, owner: _Owner) -> None:
        """Attach a device so it learns of alarms and faults."""
        self._owners.append(owner)

    def on_status(self, listener: Callable[[Status], None]) -> None:
        """Call ``listener(status)`` (in the I/O thread) for every status report."""
        self._listeners.append(listener)

    def check(self, owner: _Owner) -> None:
        """Raise the pending fault for ``owner`` (the alarm, a refused line, a lost port)."""
        if not self.connected:
            raise DeviceFault(owner.name, f"serial port '{self.port}' lost ({self.fault or 'disconnected'})")
        if self.alarm is not None:
            raise DeviceFault(
                owner.name, f"controller alarm ALARM:{self.alarm}: {alarm_meaning(self.alarm)}; call reset()"
            )
        if self.fault is not None:
            raise DeviceFault(owner.name, f"{self.fault}; call reset()")
        if owner.error is not None:
            err, owner.error = owner.error, None
            raise err
        state = self.status.state if self.status is not None else ""
        if state in ("Alarm", "Door", "Sleep") and not self._resetting:
            why = {"Alarm": "locked in Alarm ('$H' homes, '$X' unlocks: call reset())",
                   "Door": "safety door open", "Sleep": "asleep ($SLP); call reset()"}[state]
            raise DeviceFault(owner.name, f"controller is {why}")

    def faulted(self, owner: _Owner) -> bool:
        """Whether ``owner`` is in FAULT."""
        state = self.status.state if self.status else ""
        return (
            not self.connected
            or self.alarm is not None
            or self.fault is not None
            or owner.error is not None
            or self._resetting
            or state in ("Alarm", "Door", "Sleep")
        )

    def send(
        self, text: str, owner: _Owner | None, motion: _Motion | None = None, on_ok: Callable[[], None] | None = None
    ) -> None:
        """Queue a line for the I/O thread (never blocks); ``on_ok`` runs when it is acknowledged."""
        with self._lock:
            if motion is not None:
                self._motions.append(motion)
            self._queue.append(_Line(text, owner, motion, epoch=self._epoch, on_ok=on_ok))

    def jog_cancel(self, owner: _Owner | None = None) -> None:
        """Write the real-time jog cancel now and drop queued jogs.

        GRBL's jog cancel stops every jog of the controller. With ``owner``, only that
        device's motions are meant to stop: the others' jogs (absolute targets) are sent
        again once the controller has stopped, so they still arrive.
        """
        with self._lock:
            again: list[_Line] = []
            for line in list(self._queue):
                if line.motion is not None:
                    self._queue.remove(line)
                    if owner is not None and owner not in line.motion.owners:
                        again.append(line)
                    else:
                        line.motion.cancelled = True
                        line.motion.done = True
            active = [m for m in self._motions if not m.done]
            for m in active:
                if owner is not None and owner not in m.owners and m.segmented:
                    again = [x for x in again if x.motion is not m]
                    m.sent_to = None  # resumes from wherever the cancel left it
                    m.final_line = None
                    m.acked_at_request = None
                elif owner is not None and owner not in m.owners and m.text and all(x.motion is not m for x in again):
                    again.insert(0, _Line(m.text, m.owners[0], m, epoch=self._epoch))
                    m.acked_at_request = None
                else:
                    m.cancelled = True
            if active or (self.status is not None and self.status.state == "Jog"):
                self._cancel_at = self._requests
            self._queue.extendleft(reversed(again))
        self._write(JOG_CANCEL)

    def write_realtime(self, data: bytes) -> None:
        """Write real-time command bytes now (they bypass the line stream)."""
        self._write(data)

    def feed_hold(self) -> None:
        """Real-time feed hold ``!``."""
        self._write(FEED_HOLD)

    def resume(self) -> None:
        """Real-time cycle start / resume ``~``."""
        self._write(CYCLE_START)

    def reset(self) -> None:
        """Clear an alarm or fault: soft reset when GRBL demands one, then ``$X`` (never blocks)."""
        with self._lock:
            if not self.connected:
                return
            self._epoch += 1
            if self.need_reset:
                self._expect_reset = True
                self._banner.clear()
                self._write(SOFT_RESET)
                self.need_reset = False
            self._resetting = True

            def unlocked() -> None:
                self._resetting = False

            self._queue.append(_Line("$X", None, epoch=self._epoch, on_ok=unlocked))
            self.alarm = None
            self.fault = None
            for o in self._owners:
                o.error = None

    def moving(self, owner: _Owner) -> bool:
        """Whether a motion of ``owner`` is queued, in flight or not yet seen finished."""
        with self._lock:
            return any(owner in m.owners and not m.done for m in self._motions)

    def cancelling(self) -> bool:
        """Whether a jog cancel was sent and the controller has not reported Idle since."""
        return self._cancel_at is not None

    def describe(self) -> dict[str, Any]:
        """Firmware and port."""
        return {"firmware": f"Grbl {self.version}" if self.version else "Grbl", "port": self.port,
                "options": self.options, "state": self.status.state if self.status else "?"}

    # -- I/O thread --------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        ser = self._ser
        if ser is None or not self.connected:
            return
        try:
            with self._wlock:
                ser.write(data)
                self.bytes_out += len(data)
        except (serial.SerialException, OSError) as exc:
            self._lost(f"write failed: {exc}")

    def _run(self) -> None:
        while self._running:
            if not self.connected:
                self._try_reconnect()
                continue
            ser = self._ser
            try:
                assert ser is not None
                waiting = ser.in_waiting
                data = ser.read(waiting or 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                self._lost(f"read failed: {exc}")
                continue
            if data:
                self.bytes_in += len(data)
                self._feed(data)
            self.io_step(self._now())

    def io_step(self, now: float) -> None:
        """Stream queued lines, ask for a status report when one is due, watch the controller."""
        if not self.connected:
            return
        poll = now - self._last_poll >= self.poll_period
        if poll:
            self._last_poll = now
            self._requests += 1
        with self._lock:
            self._stream(now, poll)  # lines and the status request in one write
        self._watchdog(now)

    def read_exactly(self, total: int, timeout: float = 1.0) -> bool:
        """Read until :attr:`bytes_in` reaches ``total`` (lock-step use); False on timeout."""
        deadline = time.monotonic() + timeout
        ser = self._ser
        while self.bytes_in < total and ser is not None and self.connected:
            try:
                data = ser.read(total - self.bytes_in)
            except (serial.SerialException, OSError) as exc:
                self._lost(f"read failed: {exc}")
                return False
            if data:
                self.bytes_in += len(data)
                self._feed(data)
            elif time.monotonic() > deadline:
                return False
        return self.bytes_in >= total

    def _feed(self, data: bytes) -> None:
        self._rxbuf.extend(data)
        while True:
            idx = self._rxbuf.find(b"\n")
            if idx < 0:
                if len(self._rxbuf) > 1024:
                    log.warning("%s: %d bytes without a line end dropped", self.name, len(self._rxbuf))
                    self._rxbuf.clear()
                return
            raw = bytes(self._rxbuf[:idx])
            del self._rxbuf[: idx + 1]
            line = raw.decode("ascii", "replace").strip()
            if line:
                with self._lock:
                    self._handle(line)

    def _stream(self, now: float, poll: bool = False) -> None:
        out = bytearray()
        used = sum(len(x.text) + 1 for x in self._inflight)
        if self._expect_reset and not self._banner.is_set():
            if poll:
                self._write(b"?")
            return  # a reset is under way: whatever we send now would be flushed
        if self._cancel_at is None:
            self._segments()
        while self._queue and self._cancel_at is None:
            line = self._queue[0]
            size = len(line.text) + 1
            if used + size > RX_BUFFER_SIZE - 1:
                break
            self._queue.popleft()
            line.sent_at = now
            self._inflight.append(line)
            used += size
            out.extend(line.text.encode("ascii") + b"\n")
        if poll:
            out.extend(b"?")
        if out:
            self._write(bytes(out))

    SEGMENT_TIME = 0.025
    """Seconds of motion per streamed jog segment (jogging.md: 25-60 ms)."""
    LOOKAHEAD = 4
    """Segments kept planned ahead of the axis (latency of a change: about this many segments)."""

    def _segments(self) -> None:
        """Queue the next short jogs of segmented motions, keeping a few planned ahead."""
        for m in self._motions:
            if not m.segmented or m.done or m.cancelled:
                continue
            if any(x.motion is not None and x.motion is not m for x in self._queue):
                return  # another motion waits its turn: this one pauses at its last segment
            pos = self.mpos[m.index] if m.index < len(self.mpos) else 0.0
            start = pos if m.sent_to is None else m.sent_to
            direction = 1.0 if m.final >= start else -1.0
            accel = self.settings.get(120 + m.index, 100.0)
            seg = max(m.rate * self.SEGMENT_TIME, 0.005)
            ahead = max(self.LOOKAHEAD * seg, 1.2 * m.rate * m.rate / (2 * accel))
            queued = sum(1 for x in self._queue if x.motion is m)
            while queued < 2 and abs(m.final - start) > 1e-6 and (start - pos) * direction < ahead:
                end = m.final if abs(m.final - start) <= seg * 1.5 else start + direction * seg
                line = _Line(f"$J=G53G21{m.letter}{end:.4f}F{m.rate * 60:.3f}", m.owners[0], m, epoch=self._epoch)
                self._queue.append(line)
                queued += 1
                m.sent_to = start = end
                m.acked_at_request = None
                if abs(end - m.final) <= 1e-6:
                    m.final_line = line
            if (
                abs(m.final - start) <= 1e-6
                and m.final_line is None
                and m.acked_at_request is None
                and not any(x.motion is m for x in self._queue)
                and not any(x.motion is m for x in self._inflight)
            ):
                m.sent_to = start  # nothing (more) to send: done at the next Idle report
                m.acked_at_request = self._requests

    def extend(self, motion: _Motion, final: float, rate: float) -> bool:
        """Move a segmented motion's target further along its way (no stop); False if not possible."""
        with self._lock:
            if motion.done or motion.cancelled or motion.sent_to is None or self._cancel_at is not None:
                return False
            pos = self.mpos[motion.index]
            direction = 1.0 if motion.final >= pos else -1.0
            if (final - motion.sent_to) * direction < 0 or (motion.final - pos) * direction <= 0:
                return False  # the new target is behind what was already sent: a cancel is needed
            motion.final, motion.rate = final, rate
            motion.final_line = None
            motion.acked_at_request = None
            return True

    def start_segmented(self, owner: _Owner, letter: str, index: int, final: float, rate: float) -> _Motion:
        """Start a single-axis motion streamed as short jogs."""
        with self._lock:
            motion = _Motion((owner,), {index: 0.0}, "", letter=letter, index=index, final=final, rate=rate)
            self._motions.append(motion)
            return motion

    def _handle(self, line: str) -> None:
        if line == "ok" or line.startswith("error:"):
            if not self._inflight:
                log.warning("%s: unexpected '%s' (no command outstanding)", self.name, line)
                return
            item = self._inflight.popleft()
            item.reply.append(line)
            if line.startswith("error:"):
                code = int(line[6:]) if line[6:].isdigit() else -1
                err = DeviceFault(
                    item.owner.name if item.owner else self.name,
                    f"'{item.text}' refused: error:{code} ({error_meaning(code)})",
                )
                if item.owner is not None:
                    item.owner.error = err
                else:
                    log.warning("%s", err)
                if item.motion is not None:
                    item.motion.done = True
            elif item.motion is not None and (not item.motion.segmented or item is item.motion.final_line):
                item.motion.acked_at_request = self._requests
            if item.on_ok is not None:
                item.on_ok()
            if item.sync is not None:
                item.sync.set()
        elif line.startswith("<"):
            try:
                status = parse_status(line)
            except ValueError:
                log.warning("%s: garbled status report %r ignored", self.name, line)
                return
            self._on_status(status)
        elif line.startswith("ALARM:"):
            code = int(line[6:]) if line[6:].isdigit() else -1
            self.alarm = code
            if code in (1, 2):  # critical events: GRBL ignores everything until a soft reset
                self.need_reset = True
            log.error("%s: ALARM:%d (%s)", self.name, code, alarm_meaning(code))
            self._finish_all(cancelled=True)
            for item in list(self._inflight):
                if item.sync is not None:
                    item.reply.append(line)
                    item.sync.set()
        elif line.startswith("Grbl ") and "help" in line:
            self._on_banner(line)
        elif line.startswith("[MSG:"):
            self.messages.append(line[5:-1])
            log.info("%s: %s", self.name, line)
            if "Reset to continue" in line:
                self.need_reset = True
        elif line.startswith("$") or line.startswith("["):
            for item in self._inflight:
                if item.sync is not None:
                    item.reply.append(line)
                    break
            else:
                log.info("%s: %s", self.name, line)
        else:
            log.warning("%s: unexpected line %r ignored", self.name, line)

    def _on_banner(self, line: str) -> None:
        self.version = line.split()[1]
        expected = self._expect_reset or not self._banner.is_set()
        self._expect_reset = False
        # A reset empties the controller's buffers: nothing in flight will be answered.
        for item in self._inflight:
            if item.sync is not None and self._banner.is_set():
                item.reply.append("error:-1")
                item.sync.set()
        self._inflight.clear()
        # Lines queued since the reset was asked for survive it; older ones are void.
        keep = [x for x in self._queue if expected and x.epoch == self._epoch]
        for x in self._queue:
            if x not in keep and x.motion is not None:
                x.motion.done = True
        self._queue = deque(keep)
        self._motions = [m for m in self._motions if any(x.motion is m for x in keep)]
        self._cancel_at = None
        if not expected:
            self.fault = "controller reset unexpectedly (power, cable or watchdog); motion was stopped"
            log.error("%s: %s", self.name, self.fault)
        self._banner.set()

    def _finish_all(self, *, cancelled: bool) -> None:
        for m in self._motions:
            m.done = True
            m.cancelled = m.cancelled or cancelled
        self._motions.clear()

    def _on_status(self, status: Status) -> None:
        self._reports += 1
        now = self._now()
        if status.wco is not None:
            self._wco = status.wco
        mpos = status.mpos
        if mpos is None and status.wpos is not None:
            mpos = tuple(w + o for w, o in zip(status.wpos, self._wco, strict=False))
        if mpos is not None:
            if self.settings.get(13):
                mpos = tuple(v * 25.4 for v in mpos)
            dt = now - self._prev_time
            if self._prev_time and dt > 0:
                self.velocity = tuple((a - b) / dt for a, b in zip(mpos, self._prev_mpos, strict=False))
            self._prev_mpos, self._prev_time = mpos, now
            self.mpos = mpos
        self.status = status
        self.status_time = now
        if status.state in ("Idle", "Alarm", "Door", "Sleep", "Check"):
            if status.state != "Check":
                self.velocity = tuple(0.0 for _ in self.velocity)
            if self._cancel_at is not None and self._reports > self._cancel_at and status.state != "Jog":
                self._cancel_at = None
            if status.state == "Idle":
                for m in self._motions:
                    if m.acked_at_request is not None and self._reports > m.acked_at_request:
                        m.done = True
                    elif m.cancelled and self._cancel_at is None:
                        m.done = True  # the jog cancel it was part of has completed
                # Responses lost on the wire: the controller is idle with nothing buffered.
                overdue = [x for x in self._inflight if now - x.sent_at > self.timeout]
                if overdue and (status.buffer is None or status.buffer[1] >= RX_BUFFER_SIZE - 1):
                    log.warning("%s: %d response(s) lost; assuming processed", self.name, len(self._inflight))
                    for x in self._inflight:
                        if x.motion is not None:
                            x.motion.done = True
                        if x.sync is not None:
                            x.reply.append("ok")
                            x.sync.set()
                    self._inflight.clear()
        self._motions = [m for m in self._motions if not m.done]
        for listener in self._listeners:
            try:
                listener(status)
            except Exception:
                log.exception("%s: status listener failed", self.name)

    def _watchdog(self, now: float) -> None:
        if not self._banner.is_set():
            return
        if self.status_time and now - self.status_time > self.timeout and self.fault is None:
            self.fault = f"no status report for {now - self.status_time:.1f} s (controller not answering)"
            log.error("%s: %s; sending feed hold", self.name, self.fault)
            self._write(JOG_CANCEL + FEED_HOLD)
            with self._lock:
                self._finish_all(cancelled=True)

    def _lost(self, why: str) -> None:
        if not self.connected:
            return
        log.error("%s: serial port lost: %s", self.name, why)
        self.connected = False
        self.fault = f"serial port lost: {why}"
        self._lost_at = time.monotonic()
        with self._lock:
            self._finish_all(cancelled=True)
            self._inflight.clear()
            self._queue.clear()
        with contextlib.suppress(Exception):
            if self._ser is not None:
                self._ser.close()

    def _try_reconnect(self) -> None:
        time.sleep(0.05)
        if time.monotonic() - self._lost_at < 0.2:
            return
        self._lost_at = time.monotonic()
        try:
            ser = self._opener(self.port, self.baud)
        except (serial.SerialException, OSError, ValueError):
            return
        log.warning("%s: serial port '%s' is back; call reset() to move again", self.name, self.port)
        self._rxbuf.clear()
        self._ser = ser
        self.status_time = 0.0
        self._banner.clear()
        self._expect_reset = True
        self.connected = True
        self.fault = "serial port was lost and came back; controller state unknown"
        self._write(SOFT_RESET)


# -- devices ---------------------------------------------------------------------------------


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
        travel = controller.settings.get(130 + self.index, 200.0)
        self._limits = spec.limits if spec.limits is not None else (spec.offset - travel, spec.offset + travel)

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


class _Output:
    """A controller output (spindle, flood or mist) shared by the devices on one controller."""

    def __init__(self, ctl: GrblController, kind: str, owner: _Owner) -> None:
        self.ctl, self.kind, self.owner = ctl, kind, owner
        self.on = False
        self.level = 1.0
        self.acked_at: float | None = 0.0  # controller time the last switch took effect; None: pending

    def _acked(self) -> None:
        self.acked_at = self.ctl._now()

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
        return GripperState.CLOSED if self._closed else GripperState.OPEN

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
        """Whether it was last switched on."""
        return self._out.on

    def level(self) -> float:
        """The level set."""
        return self._out.level

    def describe(self) -> dict[str, Any]:
        """Output used."""
        return {"name": self.name, "backend": "grbl", **self._out.ctl.describe(), "output": self._out.kind}


# -- backend ---------------------------------------------------------------------------------


def _parse_map(url: DeviceUrl, text: str, wanted: tuple[str, ...]) -> dict[str, tuple[str, float]]:
    out: dict[str, tuple[str, float]] = {}
    for item in text.split(","):
        key, _, letter = item.partition(":")
        key, letter = key.strip().lower(), letter.strip().upper()
        sign = -1.0 if letter.startswith("-") else 1.0
        letter = letter.lstrip("+-")
        if key not in wanted or len(letter) != 1 or letter not in LETTERS:
            raise url.error(f"option 'map' must look like {','.join(f'{k}:X' for k in wanted)} "
                            f"(HAL axis : optional '-' and a GRBL axis letter {LETTERS}), got '{item}'")
        out[key] = (letter, sign)
    missing = [k for k in wanted if k not in out]
    if missing:
        raise url.error(f"option 'map' lacks axis {', '.join(missing)}")
    return out


WORLD_AXES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")
_OUTPUT_ROLES = ("gripper", "front_light", "back_light")


class GrblBackend(Backend):
    """Opens GRBL devices; one :class:`GrblController` per port, shared by roles.

    ``backends.grbl.emulators`` starts GRBL emulators on pseudo-terminals, named by device
    strings ``grbl://emulator/NAME?...``; the driver opens their real ``/dev/pts/N``. An
    emulator with ``axes`` is bound to the simulated world (``clock: sim`` only, in lock-step,
    see :mod:`pinsert.hal.emulators.world_link`); without, it moves its own axes::

        emulators:
          effector:
            axes: {X: wrist.x, Z: wrist.z, Y: platform}   # GRBL letter: world axis ('-' flips)
            pins: {P: beam1, D: beam2}                      # status-report pins: beams
            outputs: {flood: gripper, spindle: front_light, mist: back_light}
            settings: {10: 3}                               # GRBL $-settings of the emulator
    """

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)
        self.controllers: dict[str, GrblController] = {}
        self._outputs: dict[str, list[_Output]] = {}
        yamlio.check_keys(ctx.options, ["axes", "emulators"], "backends.grbl")
        self._axes_cfg = yamlio.get(ctx.options, "axes", yamlio.LocDict, None)
        self._emu_cfg = yamlio.get(ctx.options, "emulators", yamlio.LocDict, None)
        self.opener: Callable[[str, int], serial.SerialBase] | None = ctx.overrides.get("opener")
        self.emulators: dict[str, Any] = {}
        self._links: list[Any] = []
        self._world_axes: dict[str, dict[str, tuple[str, float]]] = {}  # port -> letter -> world axis

    def _emulator_config(self, name: str, url: DeviceUrl) -> yamlio.LocDict:
        if self._emu_cfg is None or name not in self._emu_cfg:
            known = ", ".join(self._emu_cfg or []) or "none"
            raise url.error(f"no emulator '{name}' in backends.grbl.emulators (configured: {known})")
        cfg = self._emu_cfg[name]
        if cfg is None:
            cfg = yamlio.loads("{}", str(self.ctx.path))
        if not isinstance(cfg, yamlio.LocDict):
            raise ConfigError(f"'backends.grbl.emulators.{name}' must be a mapping", self._emu_cfg.where(name))
        yamlio.check_keys(cfg, ["axes", "pins", "outputs", "settings"], f"backends.grbl.emulators.{name}")
        return cfg

    def _start_emulator(self, name: str, url: DeviceUrl) -> GrblController:
        from pinsert.hal.emulators.grbl_emulator import GrblEmulator

        cfg = self._emulator_config(name, url)
        what = f"backends.grbl.emulators.{name}"
        settings: dict[int, float] = {110: 12000.0, 111: 12000.0, 112: 12000.0, 10: 3}
        axes_cfg = yamlio.get(cfg, "axes", yamlio.LocDict, None)
        axes: dict[int, tuple[str, float]] = {}
        for letter, world_axis in (axes_cfg or {}).items():
            if letter not in "XYZ" or len(letter) != 1 or not isinstance(world_axis, str) \
                    or world_axis.lstrip("-") not in WORLD_AXES:
                raise ConfigError(f"'{what}.axes' maps a GRBL letter X, Y or Z to a world axis "
                                  f"({', '.join(WORLD_AXES)}, '-' to flip), got {letter}: {world_axis}",
                                  axes_cfg.where(letter) if axes_cfg is not None else cfg.where())
            axes["XYZ".index(letter)] = (world_axis.lstrip("-"), -1.0 if world_axis.startswith("-") else 1.0)
        pins = dict(yamlio.get(cfg, "pins", yamlio.LocDict, None) or {})
        for letter, beam in pins.items():
            if letter not in "XYZPDHRS" or beam not in ("beam1", "beam2"):
                raise ConfigError(f"'{what}.pins' maps a pin letter (P, D, ...) to beam1 or beam2, got {letter}: "
                                  f"{beam}", cfg.where("pins"))
        outputs = dict(yamlio.get(cfg, "outputs", yamlio.LocDict, None) or {})
        for kind, role in outputs.items():
            if kind not in _OUTPUTS or role not in _OUTPUT_ROLES:
                raise ConfigError(f"'{what}.outputs' maps spindle/flood/mist to {', '.join(_OUTPUT_ROLES)}, got "
                                  f"{kind}: {role}", cfg.where("outputs"))
        for key, value in (yamlio.get(cfg, "settings", yamlio.LocDict, None) or {}).items():
            if not str(key).isdigit() or not isinstance(value, int | float):
                raise ConfigError(f"'{what}.settings' maps GRBL setting numbers to numbers, got {key}: {value}",
                                  cfg.where("settings"))
            settings[int(key)] = float(value)
        clock = self.ctx.clock
        bound = bool(axes or pins or outputs)
        if bound and not clock.simulated:
            raise ConfigError(f"'{what}' is bound to the simulated world, which needs 'clock: sim'", cfg.where())
        drive = None
        letters: dict[str, tuple[str, float]] = {}
        if bound:
            from pinsert.hal.emulators.world_link import WorldDrive, sim_world

            world = sim_world(self.ctx)
            for i, (axis_name, sign) in axes.items():
                ap = world.axis_params[axis_name]
                settings[110 + i] = ap.max_speed * 60.0
                settings[120 + i] = ap.accel
                settings[130 + i] = max(abs(ap.limits[0]), abs(ap.limits[1]))
                letters["XYZ"[i]] = (axis_name, sign)
            drive = WorldDrive(world, axes, pins, outputs, settings.get(30, 1000.0))
        emu = GrblEmulator(settings, io=drive, drive=drive if axes else None, start=not clock.simulated,
                           boot=not clock.simulated)
        self.emulators[name] = emu
        timeout = url.option("timeout", float, 2.0)
        poll = url.option("poll_hz", float, 250.0 if clock.simulated else 50.0)
        if clock.simulated:
            from pinsert.hal.emulators.world_link import Lockstep

            ctl = GrblController(emu.port, timeout=timeout, poll_hz=poll, name=f"grbl emulator/{name}",
                                 clock=clock.now, pump=lambda: None)
            link = Lockstep(ctl, emu, clock)
            ctl.pump = link.pump
            self._links.append(link)
        else:
            ctl = GrblController(emu.port, timeout=timeout, poll_hz=poll, name=f"grbl emulator/{name}")
        ctl.open(home=url.option("home", bool, False), unlock=url.option("unlock", bool, True))
        if clock.simulated:
            link.attach()
        self._world_axes[url.target] = letters
        return ctl

    def _controller(self, url: DeviceUrl) -> GrblController:
        port = url.target
        if not port:
            raise url.error("missing serial port: expected grbl:///dev/ttyUSB0 or grbl://socket://host:port")
        if port not in self.controllers:
            if port.startswith("emulator/"):
                ctl = self._start_emulator(port.partition("/")[2], url)
            else:
                ctl = GrblController(
                    port,
                    baud=url.option("baud", int, 115200),
                    timeout=url.option("timeout", float, 2.0),
                    poll_hz=url.option("poll_hz", float, 50.0),
                    opener=self.opener,
                )
                ctl.open(home=url.option("home", bool, False), unlock=url.option("unlock", bool, False))
            self.controllers[port] = ctl
            self._outputs[port] = []
        return self.controllers[port]

    def _spec(self, role_axis: str, letter: str, sign: float, url: DeviceUrl, units: str) -> AxisSpec:
        cfg = self._axes_cfg.get(role_axis) if self._axes_cfg is not None else None
        bound = self._world_axes.get(url.target, {}).get(letter)
        if cfg is None and bound is not None:  # an emulator on the world: the world's limits
            ap = self.ctx.backends["sim"].world.axis_params[bound[0]]  # type: ignore[attr-defined]
            k = bound[1] * sign
            lo, hi = sorted((ap.limits[0] * k, ap.limits[1] * k))
            return AxisSpec(letter, sign, max_speed=ap.max_speed, limits=(lo, hi), units=units)
        if cfg is None:
            return AxisSpec(letter, sign, units=units)
        if not isinstance(cfg, yamlio.LocDict):
            raise ConfigError(f"'backends.grbl.axes.{role_axis}' must be a mapping", self._axes_cfg.where(role_axis))
        yamlio.check_keys(cfg, ["max_speed", "limits", "offset"], f"backends.grbl.axes.{role_axis}")
        limits = yamlio.get_vector(cfg, "limits", 2, None) if "limits" in cfg else None
        if limits is not None and limits[0] >= limits[1]:
            raise ConfigError(f"'limits' of {role_axis} must be [min, max] with min < max", cfg.where("limits"))
        return AxisSpec(
            letter, sign,
            offset=yamlio.get(cfg, "offset", float, 0.0),
            max_speed=yamlio.get(cfg, "max_speed", float, None),
            limits=(limits[0], limits[1]) if limits is not None else None,
            units=units,
        )

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open ``robot``, ``wrist``, ``platform``, ``gripper`` or a light on a GRBL controller."""
        if role in ("robot", "wrist"):
            wanted = ("x", "y", "z") if role == "robot" else ("x", "z")
            mapping = _parse_map(url, url.option("map", str, ",".join(f"{k}:{k.upper()}" for k in wanted)), wanted)
            ctl = self._controller(url)
            axes = {k: GrblAxis(ctl, f"{role}.{k}", self._spec(f"{role}.{k}", ltr, sg, url, "mm"))
                    for k, (ltr, sg) in mapping.items()}
            device: Device = GrblRobot(role, axes) if role == "robot" else GrblWrist(role, axes)
            if self._world_axes.get(url.target):
                # Behind an emulator bound to the simulated world: where the run report's oracle
                # (pinsert.hal.sim.oracle.oracle_for) finds the truth. Skills never look here.
                device._world = self.ctx.backends["sim"].world  # type: ignore[attr-defined]
            return device
        if role == "platform":
            letter = url.option("axis", str, "Y").upper()
            sign = -1.0 if letter.startswith("-") else 1.0
            letter = letter.lstrip("+-")
            if letter not in LETTERS or len(letter) != 1:
                raise url.error(f"option 'axis' must be a GRBL axis letter {LETTERS}, got '{letter}'")
            beams = url.option("beams", str, "P,D").upper().split(",")
            if len(beams) != 2 or any(len(b) != 1 or b not in "XYZPDHRS" for b in beams):
                raise url.error("option 'beams' must be two input-pin letters of the status report, e.g. P,D")
            radius = url.option("radius", float, 6.0)
            ctl = self._controller(url)
            axis = GrblAxis(ctl, "platform.axis", self._spec("platform", letter, sign, url, "deg"))
            return GrblPlatform(role, axis, (beams[0], beams[1]), radius)
        if role in ("gripper", "front_light", "back_light"):
            kind = url.option("output", str, "flood" if role == "gripper" else "spindle")
            if kind not in _OUTPUTS:
                raise url.error(f"option 'output' must be one of {', '.join(_OUTPUTS)}, got '{kind}'")
            ctl = self._controller(url)
            peers = self._outputs[url.target]
            if any(p.kind == kind for p in peers):
                raise url.error(f"output '{kind}' of {url.target} is already used by another device")
            owner = _Owner(role)
            ctl.register(owner)
            out = _Output(ctl, kind, owner)
            peers.append(out)
            if role == "gripper":
                settle = url.option("settle", float, 0.2)
                return GrblGripper(role, out, peers, settle, url.option("invert", bool, False))
            return GrblLight(role, out, peers)
        raise url.error(f"the grbl backend has no '{role}' device (it drives robot, wrist, platform, gripper, lights)")

    def close(self) -> None:
        """Close every controller, then the emulators it started."""
        for link in self._links:
            link.close()
        for ctl in self.controllers.values():
            ctl.close()
        self.controllers.clear()
        for emu in self.emulators.values():
            emu.close()
        self.emulators.clear()
