"""The emulated GRBL controller's G-code parser: a block's words checked, its motion planned, its M-codes synchronised.

gcode.c of GRBL 1.1h, for what the emulator supports (``G0/G1/G4/G20/G21/G53/G90/G91``,
``M2/M3/M4/M5/M7/M8/M9/M30``, ``F``, ``S``, ``P``, ``N``; ``$J=`` bodies): the ``error:N`` of a
refused block as the firmware reports it; soft limits (``$20``) as ``error:15`` for a jog and
ALARM:2 for G-code (jog.c, limits.c); spindle and coolant changes and dwells wait until the
planner is empty.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

from pinsert.hal.emulators.grbl_model import AXES, Block, Sync
from pinsert.hal.emulators.grbl_motion import MotionModel

_WORD = re.compile(r"([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


class GcodeParser(MotionModel):
    """The G-code blocks of the emulated controller."""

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
            self._pending_sync = Sync(self._actions(mcodes, block.spindle_s), block.dwell or 0.0)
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
        here = list(tail.target) if isinstance(tail, Block) else list(self.mpos)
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
            self._planner.append(Block(dest, rate, jog))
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
