"""A GRBL 1.1 controller emulated behind a real pseudo-terminal.

The emulator is written to GRBL 1.1's documented serial interface (``interface.md``,
``commands.md``, ``jogging.md``), not to pinsert's driver: a 128-byte serial RX buffer that
overflows (drops bytes) when a host sends too much, a 15-block planner, one line parsed per
millisecond, real-time commands picked off the stream as they arrive (``?``, ``!``, ``~``,
0x18, 0x85), the start-up banner, ``$$``/``$N=V`` settings, ``$X``, ``$H``, ``$I``, ``$G``,
``$J=`` jogs, ``G0``/``G1``/``G4`` motion, spindle and coolant M-codes (synchronised with the
planner, as GRBL does), status reports per ``$10``, and alarms (soft limits, injected hard
limits, reset during motion) with ``[MSG:Reset to continue]`` where GRBL demands a reset.

The emulator runs on the wall clock in its own thread (1 ms steps). It moves its own axes
(trapezoidal moves at the ``$110``/``$120`` rates and accelerations); a simulated world can
read :attr:`GrblEmulator.mpos` and drive :meth:`GrblEmulator.set_pins` (probe, limit or door
inputs) through a :class:`MachineIO` hook.

Example::

    with GrblEmulator() as emu:
        port = serial.serial_for_url(emu.port, baudrate=115200)
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import re
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

log = logging.getLogger(__name__)

VERSION = "1.1h"
DEFAULT_OPTIONS = "V"
"""``[OPT:]`` letters of a default 1.1h build (config.h: VARIABLE_SPINDLE only)."""
BANNER = f"Grbl {VERSION} ['$' for help]"
RX_BUFFER_SIZE = 128
PLANNER_BLOCKS = 15
AXES = "XYZ"

DEFAULT_SETTINGS: dict[int, float] = {
    0: 10, 1: 25, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0, 10: 1, 11: 0.010, 12: 0.002, 13: 0,
    20: 0, 21: 0, 22: 0, 23: 0, 24: 25.0, 25: 500.0, 26: 250, 27: 1.0, 30: 1000, 31: 0, 32: 0,
    100: 250.0, 101: 250.0, 102: 250.0,
    110: 12000.0, 111: 12000.0, 112: 12000.0,
    120: 2000.0, 121: 2000.0, 122: 2000.0,
    130: 400.0, 131: 400.0, 132: 400.0,
}  # fmt: skip
"""GRBL 1.1 settings (rates in units/min, accelerations in units/s^2, travel in units)."""

_WORD = re.compile(r"([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


class MachineIO(Protocol):
    """What the emulated controller is wired to (its own model, or a simulated world)."""

    def inputs(self) -> str:
        """Active input pins as GRBL letters (``P`` probe, ``X``/``Y``/``Z`` limits, ``D`` door)."""
        ...

    def outputs(self, spindle: float, flood: bool, mist: bool) -> None:
        """Called when the spindle speed (0 = off) or a coolant output changes."""
        ...


class AxisDrive(Protocol):
    """Axes that move themselves (a simulated world's), commanded by the emulated controller."""

    def positions(self) -> list[float]:
        """Machine positions of X, Y, Z now."""
        ...

    def start(self, start: list[float], target: list[float], rate: float) -> None:
        """Start a straight move from ``start`` to ``target`` at path speed ``rate`` (units/s)."""
        ...

    def stop(self) -> None:
        """Decelerate every axis to rest."""
        ...

    def idle(self) -> bool:
        """Whether every axis is at rest (no command pending)."""
        ...

    def faulted(self) -> bool:
        """Whether an axis faulted (stall, limit)."""
        ...

    def reset(self) -> None:
        """Clear axis faults (on ``$X``)."""
        ...


@dataclass(eq=False)
class _Block:
    target: list[float]
    rate: float  # units/s
    jog: bool
    start: list[float] = field(default_factory=list)
    length: float = 0.0
    done: float = 0.0  # distance travelled along the block
    speed: float = 0.0


@dataclass
class _Sync:
    """A planner-synchronised action (M-code, dwell): runs once the planner is empty."""

    action: Callable[[], None]
    dwell: float = 0.0


class GrblEmulator:
    """An emulated GRBL 1.1 controller on a pseudo-terminal.

    Args:
        settings: Overrides of :data:`DEFAULT_SETTINGS` (``{110: 6000.0, 22: 1}``).
        link: A path to keep pointing at the current pty (survives :meth:`reconnect`).
        io: The machine the controller is wired to (inputs and outputs), or None.
        drive: Axes that move themselves (a simulated world), instead of the emulator's own.
        start: Start the emulator thread at once (False: the caller calls :meth:`pump`).
        boot: Print the banner at once (False: stay silent until the host's soft reset, as a
            controller whose banner was sent before the host opened the port).
        options: The build's ``[OPT:]`` letters (config.h): ``V`` is a default 1.1h build;
            ``M`` adds mist (``ENABLE_M7``), ``+`` the safety door input
            (``ENABLE_SAFETY_DOOR_INPUT_PIN``), ``Z`` ``HOMING_FORCE_SET_ORIGIN``.
    """

    def __init__(
        self,
        settings: dict[int, float] | None = None,
        *,
        link: str | None = None,
        io: MachineIO | None = None,
        drive: AxisDrive | None = None,
        start: bool = True,
        boot: bool = True,
        options: str = DEFAULT_OPTIONS,
    ) -> None:
        self.options = options
        self.settings = dict(DEFAULT_SETTINGS)
        self.settings.update(settings or {})
        self.link = link
        self.io = io
        self.drive = drive
        self.bytes_in = 0
        self.bytes_out = 0
        self.mpos = drive.positions() if drive is not None else [0.0, 0.0, 0.0]
        self.wco = [0.0, 0.0, 0.0]
        self.pins = ""
        self.spindle = 0.0
        self.flood = False
        self.mist = False
        self.lines_received: list[str] = []
        self.overflows = 0
        self.homing_time: float | None = None
        """Seconds a ``$H`` takes; None: from ``$24``-``$27`` and the travel, as the firmware moves."""
        self.switch_distance = 0.5
        """Where the machine sits before homing: this fraction of ``$13x`` from its switches."""
        self.line_time = 0.0
        """Extra seconds to parse and plan one line (a busy 8-bit controller: lines wait in RX)."""
        self.drop_input: dict[int, int] = {}
        """Byte value -> how many of the next such bytes from the host are lost on the wire."""
        self._batch: bytearray | None = None  # lock-step: replies of one pump go out in one write
        self.write_chunk = 0
        """When > 0, replies are written in pieces of this many bytes (lines split across reads)."""
        self._manipulator: Callable[[bytes], bytes] | None = None
        self._lock = threading.RLock()
        self._rx = bytearray()
        self._planner: deque[_Block | _Sync] = deque()
        self._state = "Idle"
        self._hold = False  # feed hold requested/active
        self._cancel = False  # jog cancel in progress
        self._critical = False  # waiting for a reset ([MSG:Reset to continue])
        self._dwell_until = 0.0
        self._home_until = 0.0
        self._next_parse = 0.0
        self._report_pending = False  # '?' during homing: answered when homing ends
        self._hold_pending = False  # '!' during homing: executed when homing ends
        self._door = False  # in the Door state (door_enabled only)
        self._door_restore: tuple[float, bool, bool] | None = None
        self._ovr_counter = 0  # report.c: sys.report_ovr_counter
        self._wco_counter = 0  # report.c: sys.report_wco_counter
        self._pending_sync: _Sync | None = None
        self._held_line: str | None = None
        self._driven_target: list[float] | None = None
        self._stop_sent = False
        self._modal_g91 = False
        self._modal_inch = False
        self._feed = 0.0
        self._reports = 0
        self._running = False
        self._thread: threading.Thread | None = None
        self._master = -1
        self._slave = -1
        self.port = ""
        self._open_pty()
        if boot:
            self._boot()
        if start:
            self.start()

    # -- pty ---------------------------------------------------------------------------------

    def _open_pty(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        if self.link:
            tmp = f"{self.link}.tmp"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self.port, tmp)
            os.replace(tmp, self.link)
        log.debug("GRBL emulator on %s", self.port)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    @property
    def path(self) -> str:
        """The device path a driver should open (the link when one was given)."""
        return self.link or self.port

    def disconnect(self) -> None:
        """Make the port disappear (as a USB cable pulled out): the host's reads fail."""
        with self._lock:
            self._close_pty()
            if self.link:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link)

    def reconnect(self) -> None:
        """Bring the port back (a new pty; the link points at it) and reset, as a USB re-plug does."""
        with self._lock:
            self._close_pty()
            self._open_pty()
            self._reset()

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Start the emulator thread."""
        if self._thread is not None:
            return
        self._running = True
        self._thread = threading.Thread(target=self._run, name=f"grbl-emulator {self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and close the pty. Safe to call twice."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            self._close_pty()
            if self.link:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link)

    def __enter__(self) -> GrblEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- test and world hooks ----------------------------------------------------------------

    def set_manipulator(self, fn: Callable[[bytes], bytes] | None) -> None:
        """Pass every outgoing chunk through ``fn`` (split, drop or garble bytes in flight)."""
        self._manipulator = fn

    def set_pins(self, letters: str) -> None:
        """Set the active input pins (``"P"``, ``"X"``, ...) when no :class:`MachineIO` is wired."""
        self.pins = letters

    def push(self, line: str) -> None:
        """Send an unsolicited line (``[MSG:...]``, garbage) to the host."""
        with self._lock:
            self._send(line)

    def trigger_alarm(self, code: int = 1) -> None:
        """Raise an alarm now (1: hard limit): motion halts at once, GRBL waits for a reset."""
        with self._lock:
            if self.drive is not None:
                self.drive.stop()
            self._alarm(code, critical=code in (1, 2))

    @property
    def state(self) -> str:
        """The machine state word a status report would show."""
        return self._state_word()

    # -- output ------------------------------------------------------------------------------

    def _send(self, line: str) -> None:
        data = (line + "\r\n").encode("ascii", "replace")
        if self._batch is not None:
            self._batch.extend(data)
            return
        self._write_out(data)

    def _flush(self) -> None:
        if self._batch:
            data = bytes(self._batch)
            self._batch.clear()
            self._write_out(data)

    def _write_out(self, data: bytes) -> None:
        if self._manipulator is not None:
            data = self._manipulator(data)
        if self._master < 0 or not data:
            return
        try:
            self.bytes_out += len(data)
            if self.write_chunk > 0:
                for i in range(0, len(data), self.write_chunk):
                    os.write(self._master, data[i : i + self.write_chunk])
                    time.sleep(0.0002)
            else:
                os.write(self._master, data)
        except OSError:
            log.debug("GRBL emulator: host side gone")

    # -- boot, reset, alarms -----------------------------------------------------------------

    def _boot(self) -> None:
        self._send("")
        self._send(BANNER)
        if self.settings[22]:
            self._state = "Alarm"
            self._send("[MSG:'$H'|'$X' to unlock]")
        else:
            self._state = "Idle"

    def _moving(self) -> bool:
        return any(isinstance(b, _Block) for b in self._planner) and self._state in ("Run", "Jog", "Hold", "Home")

    def _reset(self) -> None:
        homing = self._state == "Home"
        was_moving = self._moving() or homing
        if self.drive is not None:
            was_moving = was_moving or not self.drive.idle()
            self.drive.stop()
        self._planner.clear()
        self._rx.clear()
        self._held_line = None
        self._pending_sync = None
        self._hold = self._cancel = False
        self._report_pending = self._hold_pending = False
        self._door, self._door_restore = False, None
        self._modal_g91 = self._modal_inch = False
        self.spindle, self.flood, self.mist = 0.0, False, False
        self._notify_outputs()
        if was_moving:
            self._send("ALARM:6" if homing else "ALARM:3")  # motion_control.c: mc_reset()
        self._critical = False
        self._send("")
        self._send(BANNER)
        if was_moving or self.settings[22] or self._state == "Alarm":
            self._state = "Alarm"
            self._send("[MSG:'$H'|'$X' to unlock]")
        else:
            self._state = "Idle"

    def _alarm(self, code: int, *, critical: bool) -> None:
        self._planner.clear()
        self._pending_sync = None
        self._held_line = None
        self._hold = self._cancel = False
        self._state = "Alarm"
        self._send(f"ALARM:{code}")
        if critical:
            self._critical = True
            self._send("[MSG:Reset to continue]")

    def _notify_outputs(self) -> None:
        if self.io is not None:
            self.io.outputs(self.spindle, self.flood, self.mist)

    # -- main loop ---------------------------------------------------------------------------

    def _run(self) -> None:
        last = time.monotonic()
        while self._running:
            self._read_available(0.001)
            now = time.monotonic()
            with self._lock:
                self._step(now - last, now)
                self._parse_one(now)
            last = now

    def _read_available(self, wait: float) -> int:
        master = self._master
        if master < 0:
            time.sleep(wait)
            return 0
        try:
            ready, _, _ = select.select([master], [], [], wait)
        except (OSError, ValueError):
            return 0
        if not ready:
            return 0
        try:
            data = os.read(master, 4096)
        except OSError:
            return 0
        self.bytes_in += len(data)
        with self._lock:
            self._receive(data)
        return len(data)

    def receive_exactly(self, total: int, timeout: float = 1.0) -> bool:
        """Read from the host until :attr:`bytes_in` reaches ``total`` (lock-step use).

        Returns:
            False when the bytes did not arrive within ``timeout`` wall seconds.
        """
        deadline = time.monotonic() + timeout
        if self._batch is None:
            self._batch = bytearray()
        while self.bytes_in < total:
            if time.monotonic() > deadline:
                return False
            self._read_available(0.01)
        return True

    def pump(self, now: float) -> None:
        """Advance the controller to time ``now`` (s): motion, then at most one line parsed.

        For a caller that drives time itself (a simulated clock); real-time bytes already
        received have been acted on in :meth:`receive_exactly`.
        """
        with self._lock:
            if self._batch is None:
                self._batch = bytearray()
            last = getattr(self, "_pump_last", now)
            self._step(max(0.0, now - last), now)
            self._parse_one(now)
            self._pump_last = now
            self._flush()

    def _receive(self, data: bytes) -> None:
        for byte in data:
            if self.drop_input.get(byte, 0) > 0:
                self.drop_input[byte] -= 1  # lost on the wire (a test hook)
                continue
            if byte == ord("?"):
                if self._state == "Home":
                    self._report_pending = True  # limits.c: no protocol_execute_realtime() while homing
                else:
                    self._report()
            elif byte == ord("!"):
                self._feed_hold()
            elif byte == ord("~"):
                self._cycle_start()
            elif byte == 0x18:
                self._reset()
            elif byte == 0x85:
                if self._state == "Jog":
                    self._cancel = True
            elif byte in (0xA0, 0xA1):  # coolant toggles, honoured in Idle, Run and Hold
                if byte == 0xA1 and not self.mist_enabled:
                    continue  # serial.c: no CMD_COOLANT_MIST_OVR_TOGGLE without ENABLE_M7
                if self._state in ("Idle", "Run", "Hold"):
                    if byte == 0xA0:
                        self.flood = not self.flood
                    else:
                        self.mist = not self.mist
                    self._outputs_changed()
            elif byte >= 0x80:
                continue  # other real-time overrides: accepted, not emulated
            elif len(self._rx) >= RX_BUFFER_SIZE - 1:
                self.overflows += 1  # GRBL drops what it has no room for
            else:
                self._rx.append(byte)

    def _feed_hold(self) -> None:
        """protocol.c, EXEC_FEED_HOLD: a hold in Jog is a jog cancel; in Idle, Hold:0 at once."""
        if self._state == "Home":
            self._hold_pending = True  # acted on when the homing cycle returns
        elif self._state == "Jog":
            self._cancel = True  # a feed hold cancels a jog (state stays Jog, then Idle)
        elif self._state == "Run" or (self._state == "Idle" and self._planner):
            self._hold = True
        elif self._state == "Idle":
            self._hold = True  # sys.suspend = SUSPEND_HOLD_COMPLETE: Hold:0 until '~'
            self._state = "Hold"

    def _cycle_start(self) -> None:
        if self._state == "Door" and self._door and not self._door_ajar():
            self._door_close()
        elif self._hold and self._state == "Hold" and self._current_speed() == 0:
            self._hold = False
            if not any(isinstance(b, _Block) for b in self._planner):
                self._state = "Idle"  # nothing to resume

    @property
    def mist_enabled(self) -> bool:
        """Whether the build has mist coolant (``[OPT:M]``, ``ENABLE_M7``)."""
        return "M" in self.options

    @property
    def door_enabled(self) -> bool:
        """Whether the build reads a safety door input (``[OPT:+]``)."""
        return "+" in self.options

    def _inputs(self) -> str:
        pins = self.io.inputs() if self.io is not None else self.pins
        if not self.door_enabled:
            pins = pins.replace("D", "")  # report.c: 'D' only with ENABLE_SAFETY_DOOR_INPUT_PIN
        return pins

    def _door_ajar(self) -> bool:
        return "D" in self._inputs()

    def _door_open(self) -> None:
        """protocol.c EXEC_SAFETY_DOOR: stop (a jog is cancelled first), spindle and coolant off."""
        self._send("[MSG:Check Door]")
        if self._state == "Jog":
            self._cancel = True
        elif self._state == "Run":
            self._hold = True
        if self.drive is not None:
            self.drive.stop()
        self._door = True
        self._door_restore = (self.spindle, self.flood, self.mist)
        self._state = "Door"
        if self.spindle or self.flood or self.mist:
            self.spindle, self.flood, self.mist = 0.0, False, False
            self._outputs_changed()

    def _door_close(self) -> None:
        """'~' with the door closed: re-energise spindle and coolant, resume or go Idle."""
        self._door = False
        if self._door_restore is not None:
            self.spindle, self.flood, self.mist = self._door_restore
            self._door_restore = None
            self._outputs_changed()
        self._cancel = False
        if any(isinstance(b, _Block) for b in self._planner):
            self._hold = False
            head = self._planner[0]
            self._state = "Jog" if isinstance(head, _Block) and head.jog else "Run"
            if isinstance(head, _Block):
                head.start = []
        else:
            self._hold = False
            self._state = "Idle"

    def _outputs_changed(self) -> None:
        self._ovr_counter = 0  # coolant_control.c / spindle_control.c: "report change immediately"
        self._notify_outputs()

    def _state_word(self) -> str:
        if self._state == "Hold":
            return "Hold:0" if self._current_speed() == 0 else "Hold:1"
        if self._state == "Door":
            return "Door:1" if self._door_ajar() else "Door:0"
        return self._state

    def _current_speed(self) -> float:
        head = self._planner[0] if self._planner else None
        return head.speed if isinstance(head, _Block) else 0.0

    def _report(self) -> None:
        self._reports += 1
        mask = int(self.settings[10])
        scale = 1 / 25.4 if self.settings[13] else 1.0
        if mask & 1:
            pos = "MPos:" + ",".join(f"{v * scale:.3f}" for v in self.mpos)
        else:
            pos = "WPos:" + ",".join(f"{(v - w) * scale:.3f}" for v, w in zip(self.mpos, self.wco, strict=True))
        parts = [self._state_word(), pos]
        if mask & 2:
            blocks = sum(1 for b in self._planner if isinstance(b, _Block))
            parts.append(f"Bf:{PLANNER_BLOCKS - blocks},{RX_BUFFER_SIZE - 1 - len(self._rx)}")
        parts.append(f"FS:{self._current_speed() * 60 * scale:.0f},{self.spindle:.0f}")
        pins = self._inputs()
        if pins:
            parts.append(f"Pn:{pins}")
        parts.extend(self._report_counters(scale))
        self._send("<" + "|".join(parts) + ">")

    def _report_counters(self, scale: float) -> list[str]:
        """report.c: WCO every 10 (idle) / 30 (busy) reports; Ov every 10 / 20, with A: in it."""
        busy = self._state in ("Home", "Run", "Hold", "Jog", "Door")
        out: list[str] = []
        if self._wco_counter > 0:
            self._wco_counter -= 1
        else:
            self._wco_counter = (30 if busy else 10) - 1
            if self._ovr_counter == 0:
                self._ovr_counter = 1  # overrides on the next report
            out.append("WCO:" + ",".join(f"{w * scale:.3f}" for w in self.wco))
        if self._ovr_counter > 0:
            self._ovr_counter -= 1
        else:
            self._ovr_counter = (20 if busy else 10) - 1
            out.append("Ov:100,100,100")
            acc = ("S" if self.spindle else "") + ("F" if self.flood else "") + ("M" if self.mist else "")
            if acc:
                out.append(f"A:{acc}")
        return out

    # -- motion ------------------------------------------------------------------------------

    def _run_blocks(self) -> list[_Block]:
        """The head block and the blocks after it that continue in the same direction.

        GRBL's planner joins such blocks at speed (junction deviation); the emulator does
        the same for straight runs and stops at corners.
        """
        head = self._planner[0]
        assert isinstance(head, _Block)
        prev = list(head.start) if head.start else list(self.mpos)
        run: list[_Block] = []
        d0: list[float] | None = None
        for b in self._planner:
            if not isinstance(b, _Block) or b.jog != head.jog:
                break
            vec = [t - s for t, s in zip(b.target, prev, strict=True)]
            length = math.sqrt(sum(v * v for v in vec))
            if length > 1e-12:
                u = [v / length for v in vec]
                if d0 is None:
                    d0 = u
                elif any(abs(a - c) > 1e-6 for a, c in zip(u, d0, strict=True)):
                    break
            run.append(b)
            prev = list(b.target)
        return run or [head]

    def _step(self, dt: float, now: float) -> None:
        if self._state == "Home":
            if now >= self._home_until:
                self._homed()
            return
        if self.door_enabled and not self._door and self._state not in ("Alarm", "Sleep", "Check") \
                and self._door_ajar():
            self._door_open()
        if self._state in ("Alarm", "Sleep", "Check"):
            return
        if self._state == "Door":
            if self.drive is not None:
                self.mpos = self.drive.positions()
            elif self._planner and isinstance(self._planner[0], _Block):
                self._decelerate(self._planner[0], dt)
            return
        if self._pending_sync is not None:
            if any(isinstance(b, _Block) for b in self._planner):
                return
            if self._dwell_until == 0.0:
                self._pending_sync.action()
                self._dwell_until = now + self._pending_sync.dwell
            if now >= self._dwell_until:
                self._pending_sync = None
                self._dwell_until = 0.0
                self._send("ok")
            return
        if self.drive is not None:
            self._step_driven(self.drive)
            return
        if not self._planner:
            if self._state in ("Run", "Jog"):
                self._state = "Idle"
            return
        head = self._planner[0]
        if isinstance(head, _Sync):  # not reached: syncs are held, never queued
            self._planner.popleft()
            return
        if not head.start:
            head.start = list(self.mpos)
            head.length = math.dist(head.start, head.target)
        if self._state in ("Idle",):
            self._state = "Jog" if head.jog else "Run"
        accel = min(self.settings[120 + i] for i in range(3))
        stopping = self._hold or self._cancel
        run = self._run_blocks()
        remaining = head.length - head.done + sum(math.dist(a.target, b.target) for a, b in itertools.pairwise(run))
        if stopping:
            head.speed = max(0.0, head.speed - accel * dt)
        else:
            brake = math.sqrt(max(0.0, 2 * accel * remaining))
            head.speed = min(head.rate, head.speed + accel * dt, brake if remaining > 1e-9 else 0.0)
            if remaining > 1e-9 and head.speed < accel * dt:
                head.speed = min(remaining / max(dt, 1e-6), accel * dt, head.rate)
        head.done = min(head.length, head.done + head.speed * dt)
        frac = head.done / head.length if head.length > 0 else 1.0
        self.mpos = [s + (t - s) * frac for s, t in zip(head.start, head.target, strict=True)]
        if stopping and head.speed == 0.0:
            if self._cancel:
                self._planner.clear()
                self._cancel = False
                self._state = "Idle"
            else:
                self._state = "Hold"
            return
        if self._state == "Hold" and not self._hold:
            self._state = "Jog" if head.jog else "Run"
        if head.done >= head.length - 1e-9:
            self.mpos = list(head.target)
            self._planner.popleft()
            if len(run) > 1:  # the next block continues the run: no stop at the junction
                run[1].start = list(head.target)
                run[1].length = math.dist(run[1].start, run[1].target)
                run[1].speed = min(head.speed, run[1].rate)
            if not self._planner:
                self._state = "Idle"
            else:
                nxt = self._planner[0]
                if isinstance(nxt, _Block):
                    self._state = "Jog" if nxt.jog else "Run"

    def _decelerate(self, head: _Block, dt: float) -> None:
        """Brake the head block to rest (Door state of the emulator's own axes); a jog is flushed."""
        if not head.start:
            return
        accel = min(self.settings[120 + i] for i in range(3))
        head.speed = max(0.0, head.speed - accel * dt)
        head.done = min(head.length, head.done + head.speed * dt)
        frac = head.done / head.length if head.length > 0 else 1.0
        self.mpos = [a + (b - a) * frac for a, b in zip(head.start, head.target, strict=True)]
        if head.speed == 0.0 and self._cancel:
            self._planner.clear()
            self._cancel = False

    def _step_driven(self, drive: AxisDrive) -> None:
        self.mpos = drive.positions()
        if drive.faulted():
            drive.stop()
            self._alarm(1, critical=True)  # a stall or limit of the driven axes: as a hard limit
            return
        head = self._planner[0] if self._planner else None
        if not isinstance(head, _Block):
            if self._state in ("Run", "Jog") and drive.idle():
                self._state = "Idle"
            return
        run = self._run_blocks()
        target = list(run[-1].target)
        if not head.start:  # a new run of blocks begins
            head.start = list(self.mpos)
            self._driven_target = None
            if self._state in ("Idle", "Hold"):
                self._state = "Jog" if head.jog else "Run"
        if self._hold or self._cancel:
            if not self._stop_sent:
                drive.stop()
                self._stop_sent = True
        elif self._driven_target != target:
            # one world move to the end of the straight run; blocks added to it extend the move
            drive.start(list(self.mpos), target, run[-1].rate)
            self._driven_target = target
            head.speed = run[-1].rate
            return
        while self._planner and any(self._planner[0] is b for b in run[:-1]):
            passed = self._planner[0]
            assert isinstance(passed, _Block)
            if not self._passed(passed):
                break
            self._planner.popleft()
            nxt = self._planner[0]
            assert isinstance(nxt, _Block)
            nxt.start = list(passed.target)
        if not drive.idle():
            return
        self._stop_sent = False
        self._driven_target = None
        head = self._planner[0]
        assert isinstance(head, _Block)
        head.speed = 0.0
        if self._cancel:
            self._planner.clear()
            self._cancel = False
            self._state = "Idle"
        elif self._hold:
            self._state = "Hold"
            head.start = []  # resume: re-issue the move from where it stopped
        else:
            for _ in run:
                if self._planner and isinstance(self._planner[0], _Block):
                    self._planner.popleft()
            nxt_block = self._planner[0] if self._planner else None
            self._state = ("Jog" if nxt_block.jog else "Run") if isinstance(nxt_block, _Block) else "Idle"

    def _passed(self, block: _Block) -> bool:
        """Whether the machine has gone past ``block``'s end (along the block)."""
        if not block.start:
            return False
        vec = [t - s for t, s in zip(block.target, block.start, strict=True)]
        length = math.sqrt(sum(v * v for v in vec))
        if length <= 1e-12:
            return True
        along = sum((m - s) * v for m, s, v in zip(self.mpos, block.start, vec, strict=True)) / length
        return along >= length - 1e-6

    # -- homing and travel --------------------------------------------------------------------

    def homing_duration(self) -> float:
        """Seconds of ``limits_go_home()`` for the default cycles (Z, then X and Y).

        Each cycle: search to the switches at ``$25`` (from :attr:`switch_distance` of the
        travel), pull off ``$27`` at ``$25``, locate at ``$24``, pull off again; ``$26`` ms of
        debounce after each of the four moves.
        """
        st = self.settings
        seek, feed, pulloff, debounce = st[25] / 60, st[24] / 60, st[27], st[26] / 1000
        total = 0.0
        for cycle in ((2,), (0, 1)):
            search = max(self.switch_distance * st[130 + i] for i in cycle)
            total += search / seek + 2 * pulloff / seek + pulloff / feed + 4 * debounce
        return total

    def _homed(self) -> None:
        """limits.c, end of limits_go_home(): machine position at the switches, then pending flags."""
        pulloff = self.settings[27]
        mask = int(self.settings[23])
        for i in range(3):
            if "Z" in self.options:
                self.mpos[i] = 0.0  # HOMING_FORCE_SET_ORIGIN
            elif mask & (1 << i):
                self.mpos[i] = -self.settings[130 + i] + pulloff
            else:
                self.mpos[i] = -pulloff
        self._state = "Idle"
        self._send("ok")
        if self._report_pending:
            self._report_pending = False
            self._report()
        if self._hold_pending:
            self._hold_pending = False
            self._feed_hold()  # executed now, in Idle: Hold:0

    def within_travel(self, target: list[float]) -> bool:
        """system.c: system_check_travel_limits(): machine space is ``[-$13x, 0]``.

        With ``HOMING_FORCE_SET_ORIGIN`` (``[OPT:Z]``), an axis whose ``$23`` homing direction
        bit is set lives in ``[0, $13x]`` instead.
        """
        mask = int(self.settings[23])
        for i in range(3):
            travel = self.settings[130 + i]
            lo, hi = (0.0, travel) if "Z" in self.options and mask & (1 << i) else (-travel, 0.0)
            if not lo - 1e-9 <= target[i] <= hi + 1e-9:
                return False
        return True

    # -- line parsing ------------------------------------------------------------------------

    def _parse_one(self, now: float) -> None:
        if self._critical or self._state in ("Home", "Door") or self._pending_sync is not None:
            return
        if self._state == "Hold" and self._current_speed() == 0:
            return  # protocol.c: protocol_exec_rt_suspend() parses nothing until '~'
        if now < self._next_parse:
            return
        if self._held_line is None:
            idx = self._rx.find(b"\n")
            if idx < 0:
                return
            raw = bytes(self._rx[:idx])
            del self._rx[: idx + 1]
            line = raw.decode("ascii", "replace").replace("\r", "")
            line = re.sub(r"\(.*?\)", "", line).replace(" ", "").upper()
            if ";" in line:
                line = line.split(";", 1)[0]
            self.lines_received.append(line)
            self._held_line = line
            self._next_parse = now + self.line_time
        line = self._held_line
        blocks = sum(1 for b in self._planner if isinstance(b, _Block))
        if (line.startswith("$J=") or line.startswith("G0") or line.startswith("G1")) and blocks >= PLANNER_BLOCKS:
            return  # planner full: the line waits, its 'ok' is late
        self._held_line = None
        reply = self._execute(line, now)
        if reply is not None:
            self._send(reply)

    def _execute(self, line: str, now: float) -> str | None:
        if not line:
            return "ok"
        if line.startswith("$"):
            return self._system(line, now)
        if self._state == "Alarm" or self._state == "Jog":
            return "error:9"
        return self._gcode(line, jog=False)

    def _system(self, line: str, now: float) -> str | None:
        if line == "$":
            self._send("[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]")
            return "ok"
        if line == "$$":
            for key in sorted(self.settings):
                value = self.settings[key]
                text = f"{int(value)}" if float(value).is_integer() and key < 100 else f"{value:.3f}"
                self._send(f"${key}={text}")
            return "ok"
        if line == "$I":
            self._send(f"[VER:{VERSION}.20190830:]")
            self._send(f"[OPT:{self.options},{PLANNER_BLOCKS},{RX_BUFFER_SIZE}]")
            return "ok"
        if line == "$G":
            motion = "G91" if self._modal_g91 else "G90"
            units = "G20" if self._modal_inch else "G21"
            spindle = "M3" if self.spindle else "M5"
            cool = " ".join(c for c, on in (("M7", self.mist), ("M8", self.flood)) if on) or "M9"
            feed = f"F{self._feed * 60:.0f} S{self.spindle:.0f}"
            self._send(f"[GC:G0 G54 G17 {units} {motion} G94 {spindle} {cool} T0 {feed}]")
            return "ok"
        if line == "$#":
            self._send("[G54:" + ",".join(f"{w:.3f}" for w in self.wco) + "]")
            return "ok"
        if line == "$X":
            if self.drive is not None:
                self.drive.reset()
            if self._state == "Alarm":
                self._state = "Idle"
                self._send("[MSG:Caution: Unlocked]")
            return "ok"
        if line == "$H":
            if not self.settings[22]:
                return "error:5"
            if self._state not in ("Idle", "Alarm"):
                return "error:8"
            self._state = "Home"
            self._home_until = now + (self.homing_time if self.homing_time is not None else self.homing_duration())
            if self.drive is not None:
                self.drive.stop()
            return None  # 'ok' when homing completes
        if line.startswith("$J="):
            if self._state not in ("Idle", "Jog"):
                return "error:9" if self._state == "Alarm" else "error:8"
            return self._gcode(line[3:], jog=True)
        m = re.fullmatch(r"\$(\d+)=([-+]?\d*\.?\d+)", line)
        if m:
            if self._state != "Idle":
                return "error:8"
            key = int(m.group(1))
            if key not in self.settings:
                return "error:3"
            self.settings[key] = float(m.group(2))
            return "ok"
        return "error:3"

    def _gcode(self, line: str, *, jog: bool) -> str | None:
        """Execute one G-code block (or a ``$J=`` body): the reply, or None when it comes later."""
        words = _words(line)
        if isinstance(words, str):
            return words
        block = self._parse_block(words, jog)
        if isinstance(block, str):
            return block
        scale = 25.4 if block.inch else 1.0
        if not jog:
            self._modal_g91, self._modal_inch = block.g91, block.inch
        if block.feed is not None:
            if block.feed < 0:
                return "error:4"
            if not jog:
                self._feed = block.feed * scale / 60
        if jog and not block.target:
            return "error:26"
        if jog and block.feed is None:
            return "error:22"
        mcodes = block.mcodes
        if len([m for m in mcodes if m in (3, 4, 5)]) > 1 or len([m for m in mcodes if m in (7, 8, 9)]) > 1:
            return "error:21"
        if block.target or jog:
            refused = self._plan_motion(block, jog, scale)
            if refused != "ok":
                return refused or None  # "": an alarm was raised instead of a reply
        if block.spindle_s is not None and not mcodes:
            mcodes.append(-1)  # S alone changes the speed of a running spindle
        if mcodes or block.dwell is not None:
            self._pending_sync = _Sync(self._actions(mcodes, block.spindle_s), block.dwell or 0.0)
            return None  # 'ok' once the planner has emptied and the action ran
        return "ok"

    def _parse_block(self, words: list[tuple[str, float]], jog: bool) -> _Parsed | str:
        """The words of a block, checked as gcode.c does (an ``error:N`` string when refused)."""
        b = _Parsed(g91=self._modal_g91, inch=self._modal_inch)
        seen: set[str] = set()
        for letter, value in words:
            if letter in "XYZFSPN" and letter in seen:
                return "error:25"
            seen.add(letter)
            if letter == "G":
                refused = b.g_word(value, jog)
                if refused:
                    return refused
            elif letter in AXES:
                b.target[AXES.index(letter)] = value
            elif letter == "F":
                b.feed = value
            elif letter == "N":
                pass
            elif jog:
                return "error:16"
            elif letter == "M":
                if int(value) not in (2, 3, 4, 5, 7, 8, 9, 30) or (int(value) == 7 and not self.mist_enabled):
                    return "error:20"  # gcode.c: M7 only with ENABLE_M7
                b.mcodes.append(int(value))
            elif letter == "S":
                b.spindle_s = value
            elif letter == "P":
                if b.dwell is None:
                    return "error:36"
                b.dwell = value
            else:
                return "error:20"
        return b

    def _plan_motion(self, b: _Parsed, jog: bool, scale: float) -> str:
        """Plan the block's motion: ``ok``, or the refusal (soft limits, no feed rate)."""
        motion = b.motion
        if motion is None and not jog:
            motion = 0 if not self._feed else 1
        # The parser's position is where the planned blocks end, not where the machine is.
        tail = self._planner[-1] if self._planner else None
        here = list(tail.target) if isinstance(tail, _Block) else list(self.mpos)
        dest = list(here)
        for i, v in b.target.items():
            dest[i] = (here[i] if b.g91 else (0.0 if b.g53 else self.wco[i])) + v * scale
        if self.settings[20] and not self.within_travel(dest):
            if jog:
                return "error:15"  # jog.c: STATUS_TRAVEL_EXCEEDED
            self._alarm(2, critical=True)  # limits.c: limits_soft_check()
            return ""
        if jog:
            rate = b.feed * scale / 60 if b.feed else 0.0
        elif motion == 0:
            rate = min(self.settings[110 + i] for i in range(3)) / 60
        else:
            if not self._feed:
                return "error:22"
            rate = self._feed
        rate = min(rate, min(self.settings[110 + i] for i in b.target) / 60)
        if math.dist(here, dest) > 1e-9 and rate > 0:
            self._planner.append(_Block(dest, rate, jog))
            if self._state == "Idle":  # GRBL enters Run/Jog as soon as a block is planned
                self._state = "Jog" if jog else "Run"
        return "ok"

    def _actions(self, mcodes: list[int], new_s: float | None) -> Callable[[], None]:
        """The block's spindle and coolant changes, run once the planner is empty."""

        def act() -> None:
            for m in mcodes:
                if m in (3, 4):
                    self.spindle = new_s if new_s is not None else (self.spindle or 1000.0)
                elif m == -1 and self.spindle and new_s is not None:
                    self.spindle = new_s
                elif m in (5, 2, 30):
                    self.spindle = 0.0
                elif m == 7:
                    self.mist = True
                elif m == 8:
                    self.flood = True
                elif m == 9:
                    self.flood = self.mist = False
            self._outputs_changed()

        return act


def _words(line: str) -> list[tuple[str, float]] | str:
    """A block's letter-value words, or ``error:1``/``error:2`` as gcode.c reports them."""
    words: list[tuple[str, float]] = []
    pos = 0
    for m in _WORD.finditer(line):
        if m.start() != pos:
            return "error:1" if not line[pos].isalpha() else "error:2"
        words.append((m.group(1), float(m.group(2))))
        pos = m.end()
    if pos != len(line):
        return "error:2" if line[pos:pos + 1].isalpha() else "error:1"
    return words


@dataclass
class _Parsed:
    """One parsed block: modal words, motion, target words, feed, M-codes, S, dwell."""

    g91: bool
    inch: bool
    g53: bool = False
    motion: int | None = None
    dwell: float | None = None
    target: dict[int, float] = field(default_factory=dict)
    feed: float | None = None
    mcodes: list[int] = field(default_factory=list)
    spindle_s: float | None = None

    def g_word(self, code: float, jog: bool) -> str | None:
        """Apply one G word; the refusal (``error:16`` in a jog, ``error:20``) or None."""
        if code in (90, 91):
            self.g91 = code == 91
        elif code in (20, 21):
            self.inch = code == 20
        elif code == 53:
            self.g53 = True
        elif code in (0, 1) and not jog:
            self.motion = int(code)
        elif code == 4 and not jog:
            self.dwell = 0.0
        elif code in (17, 54, 94) and not jog:
            pass
        else:
            return "error:16" if jog else "error:20"
        return None
