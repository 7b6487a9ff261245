"""Fingertip force sensors over CAN, decoded with a DBC file (python-can + cantools).

Device strings name the python-can interface and channel, then options::

    force1: canforce://socketcan/can0?sensor=1
    force2: canforce://virtual/pinsert?sensor=2&timeout=0.02
    force1: canforce://pcan/PCAN_USBBUS1?sensor=1&bitrate=500000&dbc=/etc/cell/gauge.dbc&message=Gauge&signal=Fy

The options (``sensor``, ``dbc``, ``message``, ``signal``, ``scale``, ``sign``, ``timeout``,
``rate``, ``history``, ``bitrate``, ``fault_signal``, ``overload_signal``, ``counter_signal``)
are declared once in :data:`DEVICE_OPTIONS`: their defaults, bounds and meanings are there
and in ``docs/formats.md``.

One python-can bus per interface/channel, shared by the sensors on it. With the wall clock a
python-can :class:`can.Notifier` thread keeps the latest sample and a short history; with a
simulated clock the sensor drains the bus when asked (no thread, so a run stays
deterministic) and dates a batch of frames back from now at the sample period.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from importlib import resources
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import numpy.typing as npt

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, DeviceFault, DeviceNotFound, DeviceTimeout
from pinsert.base.schema import OPTIONAL, Integer, Number, Raw, Schema, Section, String
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext, cell_safety
from pinsert.hal.drivers.links import link_factory, url_option
from pinsert.hal.interfaces import Device, ForceSample, ForceSensor

log = logging.getLogger(__name__)


def default_dbc() -> Path:
    """Path of the DBC of the default fingertip sensor shipped with pinsert."""
    return Path(str(resources.files("pinsert.hal.drivers").joinpath("fingertip_force.dbc")))


def load_dbc(path: str | Path, where: DeviceUrl | None = None) -> Any:
    """Load a DBC file; a missing or malformed file is a ConfigError (at the device string)."""
    try:
        return cantools.database.load_file(str(path), database_format="dbc")
    except FileNotFoundError:
        msg = f"no such DBC file: {path}"
    except Exception as exc:
        msg = f"cannot read DBC file {path}: {exc}"
    raise (where.error(msg) if where is not None else ConfigError(msg))


DEVICE_OPTIONS = Section(
    {
        "sensor": Integer(1, min=1, max=255, doc="the sensor's number (its default message FingertipForce<sensor>)"),
        "dbc": String(OPTIONAL, doc="the DBC file (default: the shipped fingertip_force.dbc)"),
        "message": String(OPTIONAL, doc="the DBC message (default FingertipForce<sensor>)"),
        "signal": String("Force", doc="the message's force signal"),
        "scale": Number(1.0, min=-1e6, max=1e6, doc="multiplies the force after the DBC's own scaling"),
        "sign": Number(1.0, min=-1, max=1, doc="multiplies the force too (-1 flips the gauge)"),
        "timeout": Number(0.05, gt=0, max=60, unit="s",
                          doc="older data is stale (at most the cell's safety.max_device_timeout_s)"),
        "rate": Number(1000.0, gt=0, max=100000, unit="Hz", doc="the sensor's sample rate"),
        "history": Number(2.0, gt=0, max=3600, unit="s", doc="how much of the past is kept"),
        "bitrate": Integer(0, min=0, max=10_000_000, unit="bit/s", doc="the bus's bitrate (0: the interface's own)"),
        "fault_signal": String("SensorFault", doc="the sensor-fault flag, when the message has it"),
        "overload_signal": String("Overload", doc="the overload flag, when the message has it"),
        "counter_signal": String("Counter", doc="the rolling counter (lost-frame counting), when the message has it"),
    },
    doc="the options of a canforce:// device string",
)
"""Every option of a ``canforce://INTERFACE/CHANNEL?OPTION=VALUE&...`` device string."""

BACKEND = Section(
    {"emulator": Raw(OPTIONAL, kinds=(yamlio.LocDict,), type_name="a mapping",
                     doc="start a force emulator on every channel a sensor names (read by the emulator link)")},
    title="backends.canforce",
)
"""The ``canforce`` section of a cell's ``backends:``."""

CANFORCE_DEVICE = Schema(
    "canforce:// device options", DEVICE_OPTIONS,
    doc="The options after ``?`` of a ``canforce://INTERFACE/CHANNEL`` device string "
        "(``canforce://socketcan/can0?sensor=1&timeout=0.02``).",
)
"""The device string's options, for the docs."""


class _BusHandle:
    """One python-can bus and its dispatch to sensors, by arbitration id."""

    def __init__(self, interface: str, channel: str, bitrate: int | None, threaded: bool) -> None:
        kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
        if bitrate:
            kwargs["bitrate"] = bitrate
        self.interface, self.channel = interface, channel
        try:
            self.bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise DeviceNotFound(f"CAN {interface}/{channel}", f"cannot open the bus: {exc}") from None
        self.sensors: dict[int, CanForceSensor] = {}
        self.error: str | None = None
        self.notifier: can.Notifier | None = None
        if threaded:
            self.notifier = can.Notifier(self.bus, [self._on_message], timeout=0.05)
            self.notifier.add_listener(_ErrorListener(self))

    def _on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.error = f"error frame on {self.interface}/{self.channel}"
            return
        sensor = self.sensors.get(msg.arbitration_id)
        if sensor is not None:
            sensor._receive(msg, batch_index=0, batch_size=1)

    def drain(self) -> None:
        """Read every frame waiting (simulated-clock mode)."""
        frames: list[can.Message] = []
        try:
            while True:
                msg = self.bus.recv(timeout=0)
                if msg is None:
                    break
                frames.append(msg)
        except (can.CanError, OSError) as exc:
            self.error = f"bus error: {exc}"
        per_id: dict[int, list[can.Message]] = {}
        for msg in frames:
            if msg.is_error_frame:
                self.error = f"error frame on {self.interface}/{self.channel}"
                continue
            per_id.setdefault(msg.arbitration_id, []).append(msg)
        for arb, msgs in per_id.items():
            sensor = self.sensors.get(arb)
            if sensor is not None:
                for i, msg in enumerate(msgs):
                    sensor._receive(msg, batch_index=i, batch_size=len(msgs))

    def close(self) -> None:
        if self.notifier is not None:
            self.notifier.stop(timeout=1.0)
            self.notifier = None
        self.bus.shutdown()


class _ErrorListener(can.Listener):
    def __init__(self, handle: _BusHandle) -> None:
        self.handle = handle

    def on_message_received(self, msg: can.Message) -> None:
        """Handled by the dispatcher."""

    def on_error(self, exc: Exception) -> None:
        """The notifier's recv failed: a bus error."""
        self.handle.error = f"bus error: {exc}"


class CanForceSensor(ForceSensor):
    """One fingertip force sensor: a DBC message on a CAN bus.

    Args:
        name: Device name.
        handle: The shared bus.
        message: The cantools message.
        signal: The force signal's name.
        clock: The cell clock (timestamps).
        scale: Factor after the DBC scaling (use ``-1`` for a gauge mounted upside down).
        timeout: Oldest acceptable sample age (s).
        rate: Sample rate (Hz).
        history: Seconds of samples kept.
        fault_signal: Signal that flags a sensor fault, if any.
        overload_signal: Signal that flags an overload, if any.
        counter_signal: Rolling counter signal, if any.
    """

    def __init__(
        self,
        name: str,
        handle: _BusHandle,
        message: Any,
        signal: str,
        clock: Any,
        *,
        scale: float = 1.0,
        timeout: float = 0.05,
        rate: float = 1000.0,
        history: float = 2.0,
        fault_signal: str | None = None,
        overload_signal: str | None = None,
        counter_signal: str | None = None,
    ) -> None:
        self.name = name
        self._handle = handle
        self._message = message
        self._signal = signal
        self._clock = clock
        self._scale = scale
        self._timeout = timeout
        self._rate = rate
        self._fault_signal = fault_signal
        self._overload_signal = overload_signal
        self._counter_signal = counter_signal
        self._lock = threading.Lock()
        self._samples: deque[tuple[float, float]] = deque(maxlen=max(16, int(rate * history)))
        self._offset = 0.0
        self._fault: str | None = None
        self._overload = False
        self._counter: int | None = None
        self.lost_frames = 0
        self.decode_errors = 0
        self._closed = False

    @property
    def sample_rate(self) -> float:
        """Samples per second."""
        return self._rate

    def _stamp(self, msg: can.Message, batch_index: int, batch_size: int) -> float:
        now = float(self._clock.now())
        if getattr(self._clock, "simulated", False) or not msg.timestamp:
            return now - (batch_size - 1 - batch_index) / self._rate
        return now - max(0.0, time.time() - msg.timestamp)

    def _receive(self, msg: can.Message, *, batch_index: int, batch_size: int) -> None:
        try:
            values = self._message.decode(msg.data, decode_choices=False)
        except Exception as exc:
            self.decode_errors += 1
            if self.decode_errors in (1, 100, 10000):
                log.warning("%s: frame 0x%X does not decode as %s: %s", self.name, msg.arbitration_id,
                            self._message.name, exc)
            return
        t = self._stamp(msg, batch_index, batch_size)
        with self._lock:
            if self._counter_signal and self._counter_signal in values:
                c = int(values[self._counter_signal])
                if self._counter is not None:
                    gap = (c - self._counter - 1) % 256
                    self.lost_frames += gap
                self._counter = c
            if self._fault_signal and values.get(self._fault_signal):
                self._fault = f"the sensor flags a fault ({self._message.name}.{self._fault_signal})"
            self._overload = bool(self._overload_signal and values.get(self._overload_signal))
            self._samples.append((t, float(values[self._signal]) * self._scale))

    def _refresh(self) -> None:
        if self._closed:
            raise DeviceFault(self.name, "sensor is closed")
        if self._handle.notifier is None:
            self._handle.drain()
        if self._handle.error is not None:
            err, self._handle.error = self._handle.error, None
            raise DeviceFault(self.name, err)
        if self._fault is not None:
            err, self._fault = self._fault, None
            raise DeviceFault(self.name, err)

    def latest(self) -> ForceSample:
        """The newest tared sample; DeviceTimeout when none arrived or it is stale."""
        self._refresh()
        with self._lock:
            last = self._samples[-1] if self._samples else None
        if last is None:
            raise DeviceTimeout(
                self.name,
                f"no {self._message.name} frame (id 0x{self._message.frame_id:X}) received on "
                f"{self._handle.interface}/{self._handle.channel}",
            )
        age = float(self._clock.now()) - last[0]
        if age > self._timeout:
            raise DeviceTimeout(self.name, f"stale force data: newest sample is {age * 1e3:.0f} ms old "
                                           f"(limit {self._timeout * 1e3:.0f} ms)")
        if self._overload:
            log.warning("%s: sensor reports overload", self.name)
        return ForceSample(last[0], last[1] - self._offset)

    def history(self, seconds: float) -> npt.NDArray[np.float64]:
        """Tared samples of the last ``seconds``, ``(n, 2)`` of ``(t, force)``, oldest first."""
        self._refresh()
        now = float(self._clock.now())
        with self._lock:
            rows = [(t, f - self._offset) for t, f in self._samples if t >= now - seconds]
        return np.array(rows, dtype=np.float64).reshape(-1, 2)

    def tare(self) -> None:
        """Zero on the mean of the last 20 ms (at least the newest sample)."""
        self.latest()
        now = float(self._clock.now())
        with self._lock:
            recent = [f for t, f in self._samples if t >= now - 0.02] or [self._samples[-1][1]]
        self._offset = float(np.mean(recent))

    def describe(self) -> dict[str, Any]:
        """Bus, message and rate."""
        return {
            "name": self.name,
            "backend": "canforce",
            "bus": f"{self._handle.interface}/{self._handle.channel}",
            "message": f"{self._message.name} (0x{self._message.frame_id:X}).{self._signal}",
            "rate": self._rate,
        }

    def close(self) -> None:
        """Detach from the bus (the backend shuts the bus down). Safe twice."""
        self._closed = True


class CanForceBackend(Backend):
    """Opens ``canforce://INTERFACE/CHANNEL?sensor=N`` devices; one bus per interface/channel.

    ``backends.canforce.emulator`` starts a force emulator on every channel a sensor names,
    through the device link registered as ``canforce`` in the entry point group
    ``pinsert.hal.links`` (:func:`pinsert.hal.emulators.force_emulator.open_link`; the driver
    never imports an emulator): ``{world: true}`` publishes the simulated world's fingertip
    samples (``clock: sim`` only; the default then), otherwise a free-running emulator reads
    ``force`` with ``noise`` at ``rate`` on the wall clock (see ``docs/formats.md``).
    """

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)
        self.buses: dict[tuple[str, str], _BusHandle] = {}
        self._emu_cfg = BACKEND.read(ctx.options, ctx.options.where(), "backends.canforce").emulator
        self.emulators: dict[tuple[str, str], Any] = {}
        self._links: list[Any] = []

    def _start_emulator(self, interface: str, channel: str) -> None:
        link = link_factory("canforce")(self.ctx, interface, channel)
        self._links.append(link)
        self.emulators[(interface, channel)] = link.emulator

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open a force sensor."""
        if not role.startswith("force"):
            raise url.error(f"the canforce backend only opens force sensors, not '{role}'")
        interface, _, channel = url.target.partition("/")
        if not interface or not channel:
            raise url.error("expected canforce://INTERFACE/CHANNEL?sensor=N, e.g. canforce://socketcan/can0?sensor=1")
        if interface not in can.VALID_INTERFACES:
            known = ", ".join(sorted(can.VALID_INTERFACES))
            raise url.error(f"unknown python-can interface '{interface}'; known: {known}")
        def opt(name: str) -> Any:
            return url_option(url, DEVICE_OPTIONS, name)

        sensor = opt("sensor")
        db = load_dbc(opt("dbc") or str(default_dbc()), url)
        msg_name = opt("message") or f"FingertipForce{sensor}"
        try:
            message = db.get_message_by_name(msg_name)
        except KeyError:
            names = ", ".join(m.name for m in db.messages)
            raise url.error(f"the DBC has no message '{msg_name}'; it has: {names}") from None
        signals = {s.name for s in message.signals}
        signal = opt("signal")
        if signal not in signals:
            raise url.error(f"message '{msg_name}' has no signal '{signal}'; it has: {', '.join(sorted(signals))}")

        def optional(option: str) -> str | None:
            name = opt(option)
            if name in signals:
                return str(name)
            if option in url.query:
                raise url.error(f"message '{msg_name}' has no signal '{name}' (option '{option}')")
            return None

        limit = cell_safety(self.ctx.config).max_device_timeout_s
        timeout = url_option(url, DEVICE_OPTIONS, "timeout", Number(
            DEVICE_OPTIONS.fields["timeout"].default, gt=0, max=limit, unit="s"))
        rate = opt("rate")
        key = (interface, channel)
        if self._emu_cfg is not None and key not in self.emulators:
            self._start_emulator(interface, channel)
        if key not in self.buses:
            bitrate = opt("bitrate") or None
            self.buses[key] = _BusHandle(interface, channel, bitrate, threaded=not self.ctx.clock.simulated)
        handle = self.buses[key]
        if message.frame_id in handle.sensors:
            raise url.error(f"message 0x{message.frame_id:X} on {interface}/{channel} is already another sensor's")
        dev = CanForceSensor(
            role, handle, message, signal, self.ctx.clock,
            scale=opt("scale") * opt("sign"),
            timeout=timeout, rate=rate, history=opt("history"),
            fault_signal=optional("fault_signal"),
            overload_signal=optional("overload_signal"),
            counter_signal=optional("counter_signal"),
        )
        handle.sensors[message.frame_id] = dev
        return dev

    def close(self) -> None:
        """Shut every bus down, then the emulators."""
        for handle in self.buses.values():
            handle.close()
        self.buses.clear()
        for link in self._links:
            link.close()
        self._links.clear()
        self.emulators.clear()
