"""Bind the protocol emulators to the simulated world, in lock-step with a simulated clock.

Time. A simulated run advances a :class:`~pinsert.base.clock.SimClock` as fast as the CPU allows,
so an emulator running on the wall clock behind a pty would see commands at arbitrary cell
times. Instead, when the cell clock is simulated, nothing runs in a thread: on every clock
advance (after the world has stepped to the new time) a :class:`Lockstep` link

1. lets the GRBL driver stream its queued lines and ask for a status report when one is due
   (:meth:`GrblController.io_step`, cell time);
2. has the emulator read exactly the bytes the driver wrote, act on real-time bytes, move
   (its axes are the world's: :class:`WorldDrive`) and parse at most one line
   (:meth:`GrblEmulator.pump`, cell time);
3. has the driver read exactly the bytes the emulator wrote.

Bytes still cross a real pseudo-terminal, through the real driver, and the byte counts make
every exchange complete before the tick goes on, so the same seed gives the same run. A
command issued in a tick reaches the world at the next clock advance (one tick of latency,
plus the world's own command latency); a status report is as old as the poll period.

Forces. :class:`WorldForceLink` publishes the world's fingertip samples (its 1 kHz grid, its
noise) as CAN frames of the force emulator on every advance; the CAN driver, in simulated
mode, drains the bus when read.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import HalError
from pinsert.hal.cellconfig import BACKENDS, OpenContext

log = logging.getLogger(__name__)


def sim_world(ctx: OpenContext) -> Any:
    """The cell's simulated world: the ``sim`` backend's, made now (and shared) if need be."""
    backend = ctx.backends.get("sim")
    if backend is None:
        cls = BACKENDS.get("sim")
        section = None
        backends_cfg = ctx.config.get("backends")
        if isinstance(backends_cfg, yamlio.LocDict):
            section = backends_cfg.get("sim")
        if not isinstance(section, yamlio.LocDict):
            section = yamlio.loads("{}", str(ctx.path))
        sim_ctx = OpenContext(ctx.path, ctx.config, ctx.clock, ctx.seed, section,
                              dict(ctx.all_overrides.get("sim", {})), ctx.backends, ctx.all_overrides)
        backend = cls(sim_ctx)
        ctx.backends["sim"] = backend
    return backend.world  # type: ignore[attr-defined]


class WorldDrive:
    """The GRBL emulator's axes, outputs and input pins wired to the simulated world.

    Args:
        world: The :class:`~pinsert.hal.sim.world.World`.
        axes: GRBL axis index (0 = X) -> (world axis name, sign).
        pins: Input pin letter -> ``beam1`` or ``beam2``.
        outputs: ``spindle``/``flood``/``mist`` -> ``gripper``, ``front_light`` or ``back_light``.
        spindle_max: ``$30``: the spindle speed that is a light level of 1.
        origins: GRBL axis index -> the world axis's machine origin: machine position =
            ``sign * world - origin`` (GRBL's machine space is ``[-$13x, 0]``: the origin is the
            world's end of travel in the axis's positive direction).
    """

    def __init__(
        self,
        world: Any,
        axes: dict[int, tuple[str, float]],
        pins: dict[str, str] | None = None,
        outputs: dict[str, str] | None = None,
        spindle_max: float = 1000.0,
        origins: dict[int, float] | None = None,
    ) -> None:
        self.world = world
        self.axes = axes
        self.origins = origins or {}
        self.pins = pins or {}
        self.outputs_map = outputs or {}
        self.spindle_max = spindle_max
        self._error: str | None = None
        self._last_outputs: tuple[float, bool, bool] = (0.0, False, False)

    def positions(self) -> list[float]:
        """Machine positions (X, Y, Z) of the mapped world axes."""
        out = [0.0, 0.0, 0.0]
        for i, (name, sign) in self.axes.items():
            out[i] = sign * self.world.axis_reading(name)[0] - self.origins.get(i, 0.0)
        return out

    def _world(self, i: int, machine: float) -> float:
        return (machine + self.origins.get(i, 0.0)) * self.axes[i][1]

    def start(self, start: list[float], target: list[float], rate: float) -> None:
        """Command the world: one coordinated robot move, or a move per changed axis."""
        changed = {i: (name, sign) for i, (name, sign) in self.axes.items() if abs(target[i] - start[i]) > 1e-9}
        if not changed:
            return
        length = math.dist([start[i] for i in changed], [target[i] for i in changed])
        try:
            names = [name for name, _ in changed.values()]
            if len(changed) > 1 and all(n.startswith("robot.") for n in names):
                goal = {n: self.world.axis_reading(n)[0] for n in ("robot.x", "robot.y", "robot.z")}
                for i, (name, _sign) in changed.items():
                    goal[name] = self._world(i, target[i])
                self.world.command_robot_move((goal["robot.x"], goal["robot.y"], goal["robot.z"]), rate)
            else:
                for i, (name, _sign) in changed.items():
                    speed = rate * abs(target[i] - start[i]) / length if length > 0 else rate
                    self.world.command_move(name, self._world(i, target[i]), max(speed, 1e-6))
        except HalError as exc:
            log.error("GRBL emulator: the world refused a move: %s", exc)
            self._error = str(exc)

    def stop(self) -> None:
        """Stop every mapped axis."""
        for name, _ in self.axes.values():
            self.world.command_stop(name)

    def idle(self) -> bool:
        """Whether every mapped axis is at rest."""
        return all(self.world.axis_reading(name)[2].value in ("idle", "fault") for name, _ in self.axes.values())

    def faulted(self) -> bool:
        """Whether an axis faulted, or the world refused a move."""
        return self._error is not None or any(
            self.world.axis_reading(name)[2].value == "fault" for name, _ in self.axes.values())

    def reset(self) -> None:
        """Clear the axes' faults."""
        self._error = None
        for name, _ in self.axes.values():
            self.world.reset_axis(name)

    # MachineIO
    def inputs(self) -> str:
        """Input pins active now (the beams)."""
        if not self.pins:
            return ""
        blocked = self.world.beams_blocked()
        return "".join(letter for letter, beam in self.pins.items() if blocked[0 if beam == "beam1" else 1])

    def outputs(self, spindle: float, flood: bool, mist: bool) -> None:
        """Drive the gripper and the lights from the spindle and coolant outputs."""
        for kind, value in (("spindle", spindle), ("flood", flood), ("mist", mist)):
            role = self.outputs_map.get(kind)
            if role is None:
                continue
            on = bool(value)
            if role == "gripper":
                self.world.gripper_command(on)
            elif role in ("front_light", "back_light"):
                level = min(1.0, float(value) / self.spindle_max) if kind == "spindle" and on else None
                self.world.set_light(role.split("_")[0], on, level)


class Lockstep:
    """Runs one GRBL driver and its emulator in step with a simulated clock (see module doc).

    Args:
        controller: The driver's controller (made with ``pump=``).
        emulator: The emulator (made with ``start=False``).
        clock: The cell's simulated clock.
    """

    def __init__(self, controller: Any, emulator: Any, clock: Any) -> None:
        self.controller = controller
        self.emulator = emulator
        self.clock = clock
        self.closed = False

    def attach(self) -> None:
        """Pump on every advance of the clock."""
        self.clock.on_advance(self._on_advance)

    def _on_advance(self, t: float) -> None:
        self.pump()

    def pump(self) -> None:
        """One exchange: driver writes, emulator reads and acts, driver reads."""
        if self.closed:
            return
        ctl, emu = self.controller, self.emulator
        now = float(self.clock.now())
        ctl.io_step(now)
        if not emu.receive_exactly(ctl.bytes_out):
            log.error("%s: the emulator did not receive %d bytes", ctl.name, ctl.bytes_out - emu.bytes_in)
        emu.pump(now)
        if not ctl.read_exactly(emu.bytes_out):
            log.error("%s: %d bytes of the emulator did not arrive", ctl.name, emu.bytes_out - ctl.bytes_in)

    def close(self) -> None:
        """Stop pumping (the clock keeps the listener; it does nothing any more)."""
        self.closed = True


class WorldForceLink:
    """Publishes the world's fingertip force samples through a :class:`ForceEmulator`.

    Args:
        world: The simulated world.
        emulator: The force emulator (``noise=0``: the world's samples carry its noise).
        clock: The cell's simulated clock.
    """

    def __init__(self, world: Any, emulator: Any, clock: Any) -> None:
        self.world = world
        self.emulator = emulator
        self.closed = False
        self._last = -math.inf
        clock.on_advance(self._on_advance)
        self._on_advance(float(clock.now()))

    def _on_advance(self, t: float) -> None:
        if self.closed:
            return
        channels = self.world.forces
        series = {n: channels[n - 1].recent(self._last) for n in self.emulator.messages}
        times = sorted({float(row[0]) for arr in series.values() for row in arr if row[0] > self._last})
        if not times:
            return
        by_sensor = {n: {float(r[0]): float(r[1]) for r in arr} for n, arr in series.items()}
        for ts in times:
            self.emulator.publish_values(ts, {n: vals[ts] for n, vals in by_sensor.items() if ts in vals})
        self._last = times[-1]

    def close(self) -> None:
        """Stop publishing."""
        self.closed = True
