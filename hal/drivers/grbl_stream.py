"""The GRBL driver's I/O: the serial thread, character-counted streaming, parsing responses.

:class:`GrblStream` holds one controller's state and does everything that happens on the
wire: the I/O thread (or :meth:`GrblStream.io_step` in lock-step), the send queue streamed
with GRBL's character-counting protocol, segmented jogs, and the handling of every response,
status report, alarm and banner. :class:`~pinsert.hal.drivers.grbl_controller.GrblController`
adds opening, the host-side API used by the devices, and reset.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable

import serial

from pinsert.base.errors import DeviceFault
from pinsert.hal.drivers.grbl_codes import alarm_meaning, error_meaning
from pinsert.hal.drivers.grbl_protocol import (
    JOG_CANCEL,
    RX_BUFFER_SIZE,
    SOFT_RESET,
    Status,
    _Line,
    _Motion,
    _Owner,
    parse_status,
)

log = logging.getLogger("pinsert.hal.drivers.grbl")


class GrblStream:
    """One GRBL controller's wire: state, I/O thread, streaming and response handling.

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
        self._stale = 0  # jogs sent before a cancel and not answered yet (see _Line.stale)
        self.held = False  # feed_hold() until resume(): nothing is streamed
        self.homing = False  # a $H is running: GRBL sends no status report meanwhile
        self._unanswered_since: float | None = None  # first '?' written since the last report
        self._last_io = 0.0
        self.starved = 0  # times the planner ran dry under a moving motion (a host stall)
        self.planner_blocks = 15  # [OPT:...,15,128]
        self.accessories: str | None = None  # A: letters of the newest report that told them
        self.accessories_time = 0.0
        self._banner = threading.Event()
        self._expect_reset = False
        self._reset_tries = 0
        self._reset_at = self._reset_first = 0.0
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
        if now - self._last_io > self.timeout / 4:
            self._unanswered_since = None  # the host itself stalled: that is not the controller's silence
        self._last_io = now
        poll = now - self._last_poll >= self.poll_period
        if poll:
            self._last_poll = now
            self._requests += 1
            if self._unanswered_since is None:
                self._unanswered_since = now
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
            self._reset_retry(now)
            if poll:
                self._write(b"?")
            return  # a reset is under way: whatever we send now would be flushed
        if self.held:
            if poll:
                self._write(b"?")
            return  # GRBL is held: a $J= now would be error:8
        if self._cancel_at is None:
            self._segments()
        busy = self.status is not None and self.status.state in ("Run", "Hold", "Door", "Home")
        while self._queue and self._cancel_at is None:
            line = self._queue[0]
            if line.motion is not None and busy:
                break  # a $J= outside Idle and Jog is error:8 (system.c, case 'J')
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
    """Least seconds of motion per streamed jog segment (jogging.md: 25-60 ms)."""
    LOOKAHEAD = 4
    """Least segments kept planned ahead of the axis."""
    STALL_TIME = 0.25
    """Seconds of motion kept planned ahead, so a host stall this long does not starve the planner."""

    def _segment_plan(self, m: _Motion) -> tuple[float, float]:
        """(segment length, distance kept planned ahead) for a motion (jogging.md).

        A segment lasts at least ``SEGMENT_TIME`` and ``v^2 / (2 a (N - 1))`` (N planner
        blocks: GRBL plans to a stop over what it holds); the look-ahead covers ``STALL_TIME``,
        the braking distance and ``LOOKAHEAD`` segments, within ``N - 2`` blocks so that no
        jog waits in the RX buffer for a full planner.
        """
        accel = max(self.settings.get(120 + m.index, 100.0), 1e-6)
        blocks = max(self.planner_blocks, 4)
        seg = max(m.rate * self.SEGMENT_TIME, m.rate * m.rate / (2 * accel * (blocks - 1)), 0.005)
        ahead = max(self.LOOKAHEAD * seg, 1.2 * m.rate * m.rate / (2 * accel), m.rate * self.STALL_TIME)
        return seg, min(ahead, (blocks - 2) * seg)

    def _planner_room(self) -> int:
        """Planner blocks free for another jog (from the last ``Bf:``, less the jogs sent since)."""
        if self.status is None or self.status.buffer is None:
            return self.planner_blocks
        return self.status.buffer[0] - sum(1 for x in self._inflight if x.motion is not None)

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
            seg, ahead = self._segment_plan(m)
            queued = sum(1 for x in self._queue if x.motion is m)
            room = self._planner_room()
            while queued < 2 and queued < room - 1 and abs(m.final - start) > 1e-6 \
                    and (start - pos) * direction < ahead:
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
            if item.stale:
                self._stale_answered(item, line)
                return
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

    RESET_TRIES = 5
    """Soft resets (0x18) sent, ``timeout / RESET_TRIES`` apart, before a missing banner is a fault."""

    def _soft_reset(self) -> None:
        """Write 0x18 and expect the banner; :meth:`_reset_retry` sends it again if it was lost."""
        self._expect_reset = True
        self._banner.clear()
        self._reset_tries = 1
        self._reset_at = self._reset_first = self._now()
        self._write(SOFT_RESET)

    def _reset_retry(self, now: float) -> None:
        if now - self._reset_at < self.timeout / self.RESET_TRIES:
            return
        if self._reset_tries >= self.RESET_TRIES:
            if self.fault is None or "soft reset" not in self.fault:
                self.fault = (f"no banner after {self._reset_tries} soft resets (0x18) in "
                              f"{now - self._reset_first:.1f} s: the controller does not answer")
                log.error("%s: %s", self.name, self.fault)
            return
        self._reset_tries += 1
        self._reset_at = now
        log.warning("%s: no banner %.2f s after a soft reset: sending 0x18 again (%d/%d)", self.name,
                    now - self._reset_first, self._reset_tries, self.RESET_TRIES)
        self._write(SOFT_RESET)

    def _stale_answered(self, item: _Line, line: str) -> None:
        """A jog from before a cancel was parsed: if GRBL took it, it is moving again: cancel again."""
        self._stale -= 1
        if line == "ok":
            log.info("%s: '%s' ran after the jog cancel; cancelling again", self.name, item.text)
            self._write(JOG_CANCEL)
        self._cancel_at = self._requests  # rest needs a report asked for after this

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
        self._stale = 0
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
        was_idle = self.status is not None and self.status.state == "Idle"
        self.status = status
        self.status_time = now
        self._unanswered_since = None
        if status.accessories is not None:
            self.accessories, self.accessories_time = status.accessories, now
        if status.state in ("Idle", "Alarm", "Door", "Sleep", "Check"):
            if status.state != "Check":
                self.velocity = tuple(0.0 for _ in self.velocity)
            if (self._cancel_at is not None and self._reports > self._cancel_at and status.state != "Jog"
                    and not self._stale):
                self._cancel_at = None
            if status.state == "Idle":
                for m in self._motions:
                    if m.acked_at_request is not None and self._reports > m.acked_at_request:
                        m.done = True
                    elif not was_idle and m.segmented and not m.cancelled and m.sent_to is not None and not self.held \
                            and not any(x.motion is m for x in self._inflight) and self._cancel_at is None:
                        # Idle mid-motion, nothing of it in flight: the planner ran dry (a host
                        # stall). Not a fault: the next segments start from rest.
                        self.starved += 1
                        log.info("%s: planner ran dry under %s; resuming", self.name, m.owners[0].name)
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
                    self._stale = 0
        self._motions = [m for m in self._motions if not m.done]
        for listener in self._listeners:
            try:
                listener(status)
            except Exception:
                log.exception("%s: status listener failed", self.name)

    def _watchdog(self, now: float) -> None:
        if not self._banner.is_set() or self.homing:
            return
        since = self._unanswered_since
        if since is not None and now - since > self.timeout and self.fault is None:
            self.fault = f"no status report for {now - since:.1f} s (controller not answering)"
            # Only a jog cancel: every motion is a jog, and a '!' reaching an Idle controller
            # would leave it in Hold:0, where every later $J= is error:8.
            log.error("%s: %s; sending jog cancel", self.name, self.fault)
            self._write(JOG_CANCEL)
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
            self._stale = 0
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
        self.connected = True
        self.fault = "serial port was lost and came back; controller state unknown"
        self._soft_reset()

