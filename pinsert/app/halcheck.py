"""``pinsert hal check CELL [--move]``: open every device of a cell, say what it is, read it.

Opens the cell config with :func:`pinsert.hal.cellconfig.open_cell`, prints one row per
device (its ``describe()``: firmware, bus, resolution, ...) with one reading of each sensor,
and with ``--move`` jogs each axis a small safe distance and back. Exits 0 when every device
answers, 1 naming the first device that does not, 2 when the config itself is wrong.
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

from rich.console import Console
from rich.table import Table

from pinsert.base import resources
from pinsert.base.errors import ConfigError, HalError, PinsertError
from pinsert.hal.cellconfig import open_cell, read_cell_config
from pinsert.hal.interfaces import Axis, Cell, MotionState

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_DEVICE = 1
EXIT_CONFIG = 2


class CheckFailed(PinsertError):
    """A device did not answer the check; ``role`` names it."""

    def __init__(self, role: str, message: str) -> None:
        self.role = role
        super().__init__(f"{role}: {message}")


def _pass_time(cell: Cell, seconds: float) -> None:
    clock = cell.clock
    clock.wait_until(clock.now() + seconds)


def _retry(cell: Cell, read: Callable[[], Any], seconds: float = 1.0) -> Any:
    """Read, letting cell time pass while the device has no data yet (timeouts)."""
    deadline = time.monotonic() + seconds
    t_end = cell.clock.now() + seconds
    while True:
        try:
            return read()
        except TimeoutError:
            if time.monotonic() > deadline or cell.clock.now() > t_end:
                raise
            _pass_time(cell, 0.005)


def _summary(desc: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in desc.items() if k != "name" and v not in ("", None))


def _read(role: str, dev: Any, cell: Cell) -> str:
    if role in ("robot", "wrist"):
        axes = ("x", "y", "z") if role == "robot" else ("x", "z")
        parts = [f"{a}={getattr(dev, a).position():.3f}" for a in axes]
        return " ".join(parts) + f" ({dev.state().value})"
    if role == "platform":
        b1, b2 = dev.beams_blocked()
        return f"angle={dev.axis.position():.2f} deg beams={'blocked' if b1 else 'clear'}/" \
               f"{'blocked' if b2 else 'clear'} ({dev.axis.state().value})"
    if role == "gripper":
        return str(dev.state().value)
    if role.endswith("_light"):
        return f"{'on' if dev.is_on() else 'off'} level={dev.level():.2f}"
    if role.startswith("force"):
        s = _retry(cell, dev.latest)
        return f"{s.force:+.3f} N at t={s.t:.3f} s ({dev.sample_rate:g} Hz)"
    if role == "camera":
        f = _retry(cell, dev.latest, seconds=max(1.0, 3.0 / max(dev.frame_rate, 1e-3)))
        h, w = f.image.shape[:2]
        return f"frame {f.number} {w}x{h} mean={float(f.image.mean()):.1f} ({dev.frame_rate:g} fps)"
    if role == "stations":
        p = dev.poses()
        return f"fixture={p.fixture.as_tuple()} {dev.fixture_state().value}"
    return ""


def _wait_idle(cell: Cell, axis: Axis, timeout: float) -> MotionState:
    deadline = time.monotonic() + timeout
    t_end = cell.clock.now() + timeout
    while True:
        state = axis.state()
        if state in (MotionState.IDLE, MotionState.FAULT):
            return state
        if time.monotonic() > deadline or cell.clock.now() > t_end:
            return state
        _pass_time(cell, 0.005)


def _jog_and_back(cell: Cell, name: str, axis: Axis, distance: float) -> str:
    start = axis.position()
    lo, hi = axis.limits
    step = distance if start + distance <= hi else -distance
    if not lo <= start + step <= hi:
        raise CheckFailed(name, f"no room for a {distance:g} move inside its limits [{lo:g}, {hi:g}]")
    speed = min(axis.max_speed, max(distance * 4.0, 1.0))
    moved = None
    for target in (start + step, start):
        axis.move_to(target, speed)
        state = _wait_idle(cell, axis, timeout=5.0 + 4 * abs(step) / speed)
        if state != MotionState.IDLE:
            axis.stop()
            raise CheckFailed(name, f"did not finish a move to {target:.3f} (state {state.value})")
        if abs(axis.position() - target) > max(0.05, abs(step) * 0.05):
            raise CheckFailed(name, f"asked for {target:.3f}, reports {axis.position():.3f}")
        if moved is None:
            moved = axis.position() - start
    return f"moved {moved:+.3f} and back"


def _axes(cell: Cell) -> list[tuple[str, Axis, float]]:
    return [
        ("robot.x", cell.robot.x, 1.0), ("robot.y", cell.robot.y, 1.0), ("robot.z", cell.robot.z, 1.0),
        ("wrist.x", cell.wrist.x, 1.0), ("wrist.z", cell.wrist.z, 1.0), ("platform", cell.platform.axis, 5.0),
    ]


def _roles_named(cfg_devices: dict[str, Any], exc: HalError) -> str:
    text = str(exc)
    roles = [r for r, raw in cfg_devices.items() if r == exc.device or (
        isinstance(raw, str) and raw.partition("://")[2].partition("?")[0] and raw.partition("://")[2].partition("?")[0]
        in text)]
    return roles[0] if roles else exc.device


def check(path: str, *, move: bool = False, seed: int = 0, console: Console | None = None) -> int:
    """Open and check the cell ``path`` (a file, or a name on the search path); return the exit status."""
    out = console or Console()
    try:
        path = str(resources.find("cell", path))
        cfg = read_cell_config(path)
    except ConfigError as exc:
        out.print(f"[red]{exc}[/red]", highlight=False)
        return EXIT_CONFIG
    table = Table(title=f"hal check: {path}")
    for col in ("role", "device", "reading", "status"):
        table.add_column(col)
    try:
        cell = open_cell(path, seed=seed)
    except ConfigError as exc:
        out.print(f"[red]{exc}[/red]", highlight=False)
        return EXIT_CONFIG
    except HalError as exc:
        role = _roles_named(dict(cfg["devices"]), exc)
        out.print(f"[red]FAIL {role}: does not answer: {exc}[/red]", highlight=False)
        return EXIT_DEVICE
    failed: str | None = None
    with cell:
        for role, dev in cell.devices().items():
            try:
                desc = _summary(dev.describe())
                reading = _read(role, dev, cell)
                table.add_row(role, desc, reading, "[green]ok[/green]")
            except HalError as exc:
                table.add_row(role, "", str(exc), "[red]FAIL[/red]")
                failed = failed or f"{role}: does not answer: {exc}"
        if move and failed is None:
            for name, axis, dist in _axes(cell):
                try:
                    table.add_row(name, "move", _jog_and_back(cell, name, axis, dist), "[green]ok[/green]")
                except (HalError, CheckFailed) as exc:
                    table.add_row(name, "move", str(exc), "[red]FAIL[/red]")
                    failed = f"{name}: {exc}" if not isinstance(exc, CheckFailed) else str(exc)
                    break
    out.print(table)
    if failed is not None:
        out.print(f"[red]FAIL {failed}[/red]", highlight=False)
        return EXIT_DEVICE
    out.print("[green]every device answered[/green]")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ``pinsert hal check CELL [--move] [--seed N]``.

    Returns:
        0 when every device answered, 1 naming the first device that did not, 2 for a bad config.
    """
    parser = argparse.ArgumentParser(prog="pinsert hal check", description=__doc__.splitlines()[0])
    parser.add_argument("cell", help="cell config: a file, or a name on the search path (e.g. sim)")
    parser.add_argument("--move", action="store_true", help="jog each axis a small safe distance and back")
    parser.add_argument("--seed", type=int, default=0, help="seed of simulated devices")
    args = parser.parse_args(list(argv) if argv is not None else None)
    return check(args.cell, move=args.move, seed=args.seed)
