"""The GRBL controller: opening, the host-side API used by the devices, reset.

One :class:`GrblController` per serial port, shared by every device on it; its wire (I/O
thread, streaming, parsing) is :class:`~pinsert.hal.drivers.grbl_stream.GrblStream`.
"""

from __future__ import annotations

import contextlib
import logging
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import serial

from pinsert.base.errors import DeviceFault, DeviceNotFound, DeviceTimeout
from pinsert.hal.drivers.grbl_codes import alarm_meaning, error_meaning
from pinsert.hal.drivers.grbl_protocol import (
    CYCLE_START,
    FEED_HOLD,
    JOG_CANCEL,
    Status,
    _Line,
    _Motion,
    _Owner,
)
from pinsert.hal.drivers.grbl_stream import GrblStream

log = logging.getLogger("pinsert.hal.drivers.grbl")


class GrblController(GrblStream):
    """One GRBL controller on one serial port, shared by the devices on it.

    Constructed as :class:`~pinsert.hal.drivers.grbl_stream.GrblStream` (port, ``baud``,
    ``timeout``, ``poll_hz``, ``name``, ``opener``, ``clock``, ``pump``); :meth:`open` connects.
    """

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
                    self.home()
                elif unlock:
                    self.command_sync("$X")
                self._wait_status()
                if self.status is not None and self.status.state != "Alarm":
                    self.alarm = None
                    self.fault = None
        except BaseException:
            self.close()
            raise

    HOMING_CYCLES: tuple[tuple[int, ...], ...] = ((2,), (0, 1))
    """config.h's default homing cycles: Z first, then X and Y together."""

    def homing_timeout(self) -> float:
        """The longest a ``$H`` can take, from ``$$`` (limits.c limits_go_home()), with a margin.

        Per cycle: the search over 1.5 x the longest ``$13x`` at ``$25``, two pull-offs ``$27`` at
        ``$25``, the locate over 5 x ``$27`` at ``$24``, and ``$26`` ms of debounce after each move.
        """
        st = self.settings
        seek, feed = max(st.get(25, 500.0), 1.0) / 60, max(st.get(24, 25.0), 1.0) / 60
        pulloff, debounce = st.get(27, 1.0), st.get(26, 250.0) / 1000
        total = 0.0
        for cycle in self.HOMING_CYCLES:
            search = 1.5 * max(st.get(130 + i, 200.0) for i in cycle)
            total += search / seek + 2 * pulloff / seek + 5 * pulloff / feed + 4 * debounce
        return 1.2 * total + self.timeout

    def home(self) -> None:
        """Run ``$H`` and wait for it (set-up only), with :meth:`homing_timeout` as the bound.

        GRBL answers no ``?`` while it homes (limits.c: no protocol_execute_realtime() in the
        homing loop), so the status watchdog is off meanwhile: a real-time byte it would send
        would act only after the homing (a ``!`` would leave GRBL in Hold).

        Raises:
            DeviceFault: ``$H`` refused, or a homing alarm (ALARM:6-10).
            DeviceTimeout: no ``ok`` within the bound.
        """
        self.homing = True
        try:
            self.command_sync("$H", timeout=self.homing_timeout())
        finally:
            self.homing = False
            self._unanswered_since = None  # the watchdog counts from the end of the homing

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
            self._soft_reset()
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
                parts = self.options.split(",")
                if len(parts) >= 2 and parts[1].isdigit():
                    self.planner_blocks = int(parts[1])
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
            self._cancel_jogs(lambda m: owner is not None and owner not in m.owners)
        self._write(JOG_CANCEL)

    def _cancel_jogs(self, keep: Callable[[_Motion], bool]) -> None:
        """Drop queued jogs; motions ``keep`` says are kept resume from where the cancel leaves them."""
        again: list[_Line] = []
        for line in list(self._queue):
            if line.motion is not None:
                self._queue.remove(line)
                if keep(line.motion):
                    again.append(line)
                else:
                    line.motion.cancelled = True
                    line.motion.done = True
        active = [m for m in self._motions if not m.done]
        for m in active:
            if keep(m) and m.segmented:
                again = [x for x in again if x.motion is not m]
                m.sent_to = None  # resumes from wherever the cancel left it
                m.final_line = None
                m.acked_at_request = None
            elif keep(m) and m.text and all(x.motion is not m for x in again):
                again.insert(0, _Line(m.text, m.owners[0], m, epoch=self._epoch))
                m.acked_at_request = None
            elif not keep(m):
                m.cancelled = True
        # Jogs sent and not answered are still in GRBL's serial RX buffer: they will be
        # parsed, and run, after the cancel. The cancel is complete once each is answered
        # (each 'ok' is met with another 0x85) and a later report says Idle.
        for line in self._inflight:
            if line.motion is not None and not line.stale:
                line.stale = True
                self._stale += 1
        if active or self._stale or (self.status is not None and self.status.state == "Jog"):
            self._cancel_at = self._requests
        self._queue.extendleft(reversed(again))

    def write_realtime(self, data: bytes) -> None:
        """Write real-time command bytes now (they bypass the line stream)."""
        self._write(data)

    def feed_hold(self) -> None:
        """Hold every motion of the controller until :meth:`resume`.

        The driver's motions are jogs, and GRBL cancels a jog on ``!`` (protocol.c: in Jog
        any hold is SUSPEND_JOG_CANCEL): they are cancelled and kept, to go on from where they
        stop. ``!`` also holds a G-code motion (Hold), and in Idle makes GRBL Hold:0. Nothing
        is streamed until :meth:`resume` (a ``$J=`` in Hold is ``error:8``).
        """
        with self._lock:
            self.held = True
            self._cancel_jogs(lambda m: True)
        self._write(JOG_CANCEL + FEED_HOLD)

    def resume(self) -> None:
        """Cycle start ``~``; held motions go on once GRBL reports Idle."""
        with self._lock:
            self.held = False
        self._write(CYCLE_START)

    def reset(self) -> None:
        """Clear an alarm or fault: soft reset when GRBL demands one, then ``$X`` (never blocks)."""
        with self._lock:
            if not self.connected:
                return
            self._epoch += 1
            if self.need_reset:
                self._soft_reset()  # sent again until the banner comes (a lost 0x18), within timeout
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

    @property
    def build_options(self) -> str:
        """The build's option letters (``[OPT:V,15,128]`` -> ``V``)."""
        return self.options.split(",", 1)[0]

    def machine_range(self, index: int) -> tuple[float, float]:
        """GRBL's machine space of an axis: ``[-$13x, 0]`` (system.c system_check_travel_limits).

        With ``HOMING_FORCE_SET_ORIGIN`` (``[OPT:Z]``) an axis that homes towards its negative
        end (its ``$23`` bit set) lives in ``[0, $13x]``.
        """
        travel = self.settings.get(130 + index, 200.0)
        if "Z" in self.build_options and int(self.settings.get(23, 0)) & (1 << index):
            return (0.0, travel)
        return (-travel, 0.0)

    def describe(self) -> dict[str, Any]:
        """Firmware and port."""
        return {"firmware": f"Grbl {self.version}" if self.version else "Grbl", "port": self.port,
                "options": self.options, "state": self.status.state if self.status else "?"}

