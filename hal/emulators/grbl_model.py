"""The emulated GRBL controller's model: its build, settings, wiring, planner blocks and state.

:class:`EmulatorCore` holds everything the other parts of the emulator read and change (the
settings, the machine position, the planner, the RX buffer, the outputs and the flags of the
state machine); the parts are layered on it, one idea a module: :mod:`.grbl_serial` (the pty,
the RX buffer), :mod:`.grbl_reports` (status reports, ``$$``, ``$I``), :mod:`.grbl_states`
(boot, reset, alarms, hold, door, homing), :mod:`.grbl_motion` (the planner and the axes),
:mod:`.grbl_gcode` (the G-code parser) and :mod:`.grbl_emulator` (the main loop and ``$``
commands).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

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
class Block:
    """One planned straight move: its target, rate, and progress once it runs."""

    target: list[float]
    rate: float  # units/s
    jog: bool
    start: list[float] = field(default_factory=list)
    length: float = 0.0
    done: float = 0.0  # distance travelled along the block
    speed: float = 0.0


@dataclass
class Sync:
    """A planner-synchronised action (M-code, dwell): runs once the planner is empty."""

    action: Callable[[], None]
    dwell: float = 0.0


class EmulatorCore:
    """The state every part of the emulated controller shares (see :class:`.GrblEmulator`)."""

    def __init__(
        self,
        settings: dict[int, float] | None,
        *,
        link: str | None,
        io: MachineIO | None,
        drive: AxisDrive | None,
        options: str,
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
        self._planner: deque[Block | Sync] = deque()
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
        self._pending_sync: Sync | None = None
        self._held_line: str | None = None
        self._driven_target: list[float] | None = None
        self._stop_sent = False
        self._modal_g91 = False
        self._modal_inch = False
        self._feed = 0.0
        self._reports = 0
        self._running = False
        self._thread: threading.Thread | None = None
        self._pump_last: float | None = None
        self._master = -1
        self._slave = -1
        self.port = ""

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

    def _outputs_changed(self) -> None:
        self._ovr_counter = 0  # coolant_control.c / spindle_control.c: "report change immediately"
        self._notify_outputs()

    def _notify_outputs(self) -> None:
        if self.io is not None:
            self.io.outputs(self.spindle, self.flood, self.mist)

    def _current_speed(self) -> float:
        head = self._planner[0] if self._planner else None
        return head.speed if isinstance(head, Block) else 0.0

    def _planned_blocks(self) -> int:
        """How many motion blocks the planner holds."""
        return sum(1 for b in self._planner if isinstance(b, Block))
