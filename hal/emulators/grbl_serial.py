"""The emulated GRBL controller's serial side: the pseudo-terminal, the RX buffer, the replies.

serial.c of GRBL 1.1h: bytes from the host are picked off as they arrive; a real-time byte is
acted on at once (:meth:`SerialPort._realtime`, the state machine's), anything else goes into
the 128-byte RX buffer, and what does not fit is dropped. Lines are taken from the buffer one
at a time (:meth:`SerialPort._take_line`). Replies go out through :meth:`SerialPort._send`,
batched in lock-step use and optionally split or garbled (the test hooks).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import select
import time
import tty

from pinsert.hal.emulators.grbl_model import RX_BUFFER_SIZE, EmulatorCore

log = logging.getLogger(__name__)


class SerialPort(EmulatorCore):
    """The pty and the RX buffer of the emulated controller."""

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

    def _receive(self, data: bytes) -> None:
        """serial.c ``ISR(SERIAL_RX)``: real-time bytes acted on, the rest buffered (or dropped)."""
        for byte in data:
            if self.drop_input.get(byte, 0) > 0:
                self.drop_input[byte] -= 1  # lost on the wire (a test hook)
                continue
            if self._realtime(byte):
                continue
            if byte >= 0x80:
                continue  # other real-time overrides: accepted, not emulated
            if len(self._rx) >= RX_BUFFER_SIZE - 1:
                self.overflows += 1  # GRBL drops what it has no room for
            else:
                self._rx.append(byte)

    def _realtime(self, byte: int) -> bool:
        """Act on a real-time byte; whether ``byte`` was one (never buffered). None here."""
        return False

    def _take_line(self) -> str | None:
        """The next complete line of the RX buffer (comments and spaces removed, upper case)."""
        idx = self._rx.find(b"\n")
        if idx < 0:
            return None
        raw = bytes(self._rx[:idx])
        del self._rx[: idx + 1]
        line = raw.decode("ascii", "replace").replace("\r", "")
        line = re.sub(r"\(.*?\)", "", line).replace(" ", "").upper()
        if ";" in line:
            line = line.split(";", 1)[0]
        self.lines_received.append(line)
        return line
