"""Fingertip force sensors emulated on a python-can bus (``virtual`` by default).

Publishes each sensor's DBC message (``FingertipForce1``/``2`` of the shipped DBC) at its
sample rate with a rolling counter, Gaussian noise and optional faults. Two ways to run:

* free-running (``start()``): a thread on the wall clock publishes at ``rate``;
* bound (:meth:`ForceEmulator.publish_until`): the caller (a simulated clock listener)
  publishes every sample due up to a time, so a simulated run stays deterministic.

Forces come from a :class:`ForceSource` per sensor: the emulator's own (a settable value)
or a simulated world's fingertip force.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import can
import cantools

from pinsert.base.errors import ConfigError
from pinsert.base.schema import OPTIONAL, Boolean, Number, Schema, Section
from pinsert.hal.drivers.canforce import BACKEND

log = logging.getLogger(__name__)

EMULATOR = Section(
    {
        "world": Boolean(OPTIONAL, doc="publish the simulated world's fingertip samples (clock: sim only; "
                                       "the default then)"),
        "force": Number(0.0, min=-1000, max=1000, unit="N", doc="a free-running emulator's force"),
        "noise": Number(0.05, min=0, max=100, unit="N", doc="a free-running emulator's Gaussian noise (sd)"),
        "rate": Number(1000.0, gt=0, max=100000, unit="Hz", doc="a free-running emulator's samples per second"),
    },
    title="backends.canforce.emulator",
)
"""``backends.canforce.emulator``."""

FORCE_EMULATOR = Schema(
    "CAN force emulator (backends.canforce.emulator)", EMULATOR,
    doc="A force emulator on every CAN channel a ``canforce://`` device names: the simulated world's "
        "forces, or a free-running constant force with noise on the wall clock.",
    example="world: true          # or {force: 0.5, noise: 0.05, rate: 1000}",
)
"""The emulator's section, for the docs."""

ForceSource = Callable[[float], float]
"""``force(t)`` in newtons at time ``t`` (s)."""


class ForceEmulator:
    """Emulated fingertip force sensors on a CAN bus.

    Args:
        channel: The bus channel.
        interface: The python-can interface.
        sensors: Sensor numbers to publish (their messages are ``FingertipForce<n>``).
        rate: Samples per second per sensor.
        noise: Standard deviation of the added noise (N).
        dbc: The DBC file (default: the shipped one).
        seed: Seed of the noise.
    """

    def __init__(
        self,
        channel: str = "pinsert",
        interface: str = "virtual",
        sensors: tuple[int, ...] = (1, 2),
        *,
        rate: float = 1000.0,
        noise: float = 0.05,
        dbc: str | Path | None = None,
        seed: int = 0,
    ) -> None:
        if dbc is None:
            from pinsert.hal.drivers.canforce import default_dbc

            dbc = default_dbc()
        self.db: Any = cast(Any, cantools.database.load_file(str(dbc), database_format="dbc"))
        self.bus = can.Bus(interface=interface, channel=channel)
        self.rate = rate
        self.noise = noise
        self._rng = random.Random(seed)
        self.messages = {n: self.db.get_message_by_name(f"FingertipForce{n}") for n in sensors}
        self.forces: dict[int, float] = dict.fromkeys(sensors, 0.0)
        self.sources: dict[int, ForceSource | None] = dict.fromkeys(sensors)
        self.faults: dict[int, bool] = dict.fromkeys(sensors, False)
        self.paused = False
        self.sent = 0
        self._counter = 0
        self._next_t: float | None = None
        self._running = False
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def set_force(self, sensor: int, force: float) -> None:
        """Set the force the sensor measures (N), when it has no source."""
        self.forces[sensor] = force

    def set_source(self, sensor: int, source: ForceSource | None) -> None:
        """Take the sensor's force from ``source(t)`` (e.g. a simulated world)."""
        self.sources[sensor] = source

    def set_fault(self, sensor: int, fault: bool = True) -> None:
        """Set the sensor's fault flag."""
        self.faults[sensor] = fault

    def error_frame(self) -> None:
        """Put an error frame on the bus."""
        self.bus.send(can.Message(is_error_frame=True, arbitration_id=0, is_extended_id=False))

    def publish(self, t: float) -> None:
        """Publish one sample of every sensor, for time ``t``."""
        with self._lock:
            if self.paused:
                return
            self._counter = (self._counter + 1) % 256
            for n, message in self.messages.items():
                source = self.sources[n]
                force = source(t) if source is not None else self.forces[n]
                force += self._rng.gauss(0.0, self.noise) if self.noise else 0.0
                force = max(-32.768, min(32.767, force))
                data = message.encode(
                    {"Force": force, "Counter": self._counter, "Overload": int(abs(force) > 30.0),
                     "SensorFault": int(self.faults[n])}
                )
                self.bus.send(can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False))
                self.sent += 1

    def publish_values(self, t: float, forces: dict[int, float]) -> None:
        """Publish given forces (no added noise) for time ``t``: one frame per sensor given."""
        with self._lock:
            if self.paused:
                return
            self._counter = (self._counter + 1) % 256
            for n, force in forces.items():
                message = self.messages[n]
                f = max(-32.768, min(32.767, force))
                data = message.encode({"Force": f, "Counter": self._counter, "Overload": int(abs(f) > 30.0),
                                       "SensorFault": int(self.faults[n])}, strict=False)
                self.bus.send(can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False))
                self.sent += 1

    def publish_until(self, t: float) -> None:
        """Publish every sample due up to ``t`` (bind to ``SimClock.on_advance``)."""
        if self._next_t is None:
            self._next_t = t
        while self._next_t <= t + 1e-12:
            self.publish(self._next_t)
            self._next_t += 1.0 / self.rate

    def bind(self, clock: Any) -> None:
        """Publish on a simulated clock: every sample due is sent when the clock advances."""
        self._next_t = float(clock.now())
        clock.on_advance(self.publish_until)

    def start(self) -> None:
        """Publish on the wall clock from a thread."""
        if self._thread is not None:
            return
        self._running = True
        self._thread = threading.Thread(target=self._run, name="force-emulator", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        n = 0
        while self._running:
            now = time.monotonic() - t0
            while n / self.rate <= now and self._running:
                self.publish(n / self.rate)
                n += 1
            time.sleep(max(0.0, (n / self.rate) - (time.monotonic() - t0)))

    def close(self) -> None:
        """Stop and shut the bus down. Safe twice."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.bus is not None:
            self.bus.shutdown()

    def __enter__(self) -> ForceEmulator:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ForceEmulatorLink:
    """A force emulator started for the CAN driver (``backends.canforce.emulator``).

    Attributes:
        emulator: The :class:`ForceEmulator`.
    """

    def __init__(self, emulator: ForceEmulator, world_link: Any = None) -> None:
        self.emulator = emulator
        self._world_link = world_link

    def close(self) -> None:
        """Stop publishing, then close the emulator."""
        if self._world_link is not None:
            self._world_link.close()
        self.emulator.close()


def open_link(ctx: Any, interface: str, channel: str) -> ForceEmulatorLink:
    """Start a force emulator on ``interface``/``channel`` (entry point ``canforce`` of ``pinsert.hal.links``).

    ``backends.canforce.emulator``: ``{world: true}`` publishes the simulated world's fingertip
    samples (``clock: sim`` only; the default then), otherwise a free-running emulator reads
    ``force`` with ``noise`` at ``rate`` on the wall clock (declared in :data:`EMULATOR`).

    Raises:
        ConfigError: a wrong section, or ``world`` without ``clock: sim``.
    """
    section = BACKEND.read(ctx.options, ctx.options.where(), "backends.canforce").emulator
    assert section is not None
    cfg = EMULATOR.read(section, ctx.options.where("emulator"), "backends.canforce.emulator")
    clock = ctx.clock
    world = cfg.world if cfg.world is not None else bool(clock.simulated)
    if world and not clock.simulated:
        raise ConfigError("'backends.canforce.emulator.world' needs 'clock: sim'", cfg.where("world"))
    rate = cfg.rate
    if world:
        from pinsert.hal.emulators.world_link import WorldForceLink, sim_world

        w = sim_world(ctx)
        emu = ForceEmulator(channel, interface, noise=0.0, rate=1.0 / w.params.step)
        return ForceEmulatorLink(emu, WorldForceLink(w, emu, clock))
    emu = ForceEmulator(channel, interface, rate=rate, noise=cfg.noise, seed=ctx.seed)
    for n in emu.messages:
        emu.set_force(n, cfg.force)
    if clock.simulated:
        emu.bind(clock)
    else:
        emu.start()
    return ForceEmulatorLink(emu)
