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

The controller is built in layers, one idea a module, each class deriving from the one below:
:mod:`.grbl_model` (build, settings, wiring, state), :mod:`.grbl_serial` (the pty and the RX
buffer), :mod:`.grbl_reports` (status reports, ``$$``, ``$I``), :mod:`.grbl_states` (boot,
reset, alarms, hold, door, homing), :mod:`.grbl_motion` (planner and axes),
:mod:`.grbl_gcode` (the G-code parser); this module adds the main loop, the ``$`` commands
and the test hooks.

Example::

    with GrblEmulator() as emu:
        port = serial.serial_for_url(emu.port, baudrate=115200)
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import time
from collections.abc import Callable

from pinsert.hal.emulators.grbl_gcode import GcodeParser
from pinsert.hal.emulators.grbl_model import (
    AXES,
    BANNER,
    DEFAULT_OPTIONS,
    DEFAULT_SETTINGS,
    PLANNER_BLOCKS,
    RX_BUFFER_SIZE,
    VERSION,
    AxisDrive,
    MachineIO,
)
from pinsert.hal.emulators.grbl_reports import HELP

__all__ = [
    "AXES", "BANNER", "DEFAULT_OPTIONS", "DEFAULT_SETTINGS", "PLANNER_BLOCKS", "RX_BUFFER_SIZE", "VERSION",
    "AxisDrive", "GrblEmulator", "MachineIO",
]

log = logging.getLogger(__name__)


class GrblEmulator(GcodeParser):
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
        super().__init__(settings, link=link, io=io, drive=drive, options=options)
        self._open_pty()
        if boot:
            self._boot()
        if start:
            self.start()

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

    def pump(self, now: float) -> None:
        """Advance the controller to time ``now`` (s): motion, then at most one line parsed.

        For a caller that drives time itself (a simulated clock); real-time bytes already
        received have been acted on in :meth:`receive_exactly`.
        """
        with self._lock:
            if self._batch is None:
                self._batch = bytearray()
            last = self._pump_last if self._pump_last is not None else now
            self._step(max(0.0, now - last), now)
            self._parse_one(now)
            self._pump_last = now
            self._flush()

    # -- lines and $ commands -----------------------------------------------------------------

    def _parse_one(self, now: float) -> None:
        """protocol.c: the next line of the RX buffer, executed unless the planner is full."""
        if self._critical or self._state in ("Home", "Door") or self._pending_sync is not None:
            return
        if self._state == "Hold" and self._current_speed() == 0:
            return  # protocol.c: protocol_exec_rt_suspend() parses nothing until '~'
        if now < self._next_parse:
            return
        if self._held_line is None:
            line = self._take_line()
            if line is None:
                return
            self._held_line = line
            self._next_parse = now + self.line_time
        line = self._held_line
        if (line.startswith("$J=") or line.startswith("G0") or line.startswith("G1")) \
                and self._planned_blocks() >= PLANNER_BLOCKS:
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
        """system.c ``system_execute_line``: a ``$`` command's reply (None: it comes later)."""
        reports = {"$": lambda: self._send(HELP), "$$": self._report_settings, "$I": self._report_build,
                   "$G": self._report_modes, "$#": self._report_offsets}
        if line in reports:
            reports[line]()
            return "ok"
        if line == "$X":
            if self.drive is not None:
                self.drive.reset()
            if self._state == "Alarm":
                self._state = "Idle"
                self._send("[MSG:Caution: Unlocked]")
            return "ok"
        if line == "$H":
            return self._home(now)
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

    def _home(self, now: float) -> str | None:
        """``$H``: start the homing cycle (its ``ok`` when it ends), or the refusal."""
        if not self.settings[22]:
            return "error:5"
        if self._state not in ("Idle", "Alarm"):
            return "error:8"
        self._state = "Home"
        self._home_until = now + (self.homing_time if self.homing_time is not None else self.homing_duration())
        if self.drive is not None:
            self.drive.stop()
        return None  # 'ok' when homing completes
