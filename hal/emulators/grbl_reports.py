"""The emulated GRBL controller's reports: the status report (``?``) and the answers to ``$$``, ``$I``, ``$G``, ``$#``.

report.c of GRBL 1.1h: the status report follows ``$10`` (MPos or WPos, ``Bf:``), shows
``FS:``, ``Pn:`` (the door only on a build with it), ``WCO:`` every 10 (idle) / 30 (busy)
reports and ``Ov:`` every 10 / 20 (never in the same report), with ``A:`` only inside an
``Ov:`` report.
"""

from __future__ import annotations

from pinsert.hal.emulators.grbl_model import PLANNER_BLOCKS, RX_BUFFER_SIZE, VERSION
from pinsert.hal.emulators.grbl_serial import SerialPort

HELP = "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]"
"""The answer to ``$``."""


class Reports(SerialPort):
    """What the emulated controller reports about itself."""

    def _state_word(self) -> str:
        if self._state == "Hold":
            return "Hold:0" if self._current_speed() == 0 else "Hold:1"
        if self._state == "Door":
            return "Door:1" if self._door_ajar() else "Door:0"
        return self._state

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
            blocks = self._planned_blocks()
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

    def _report_settings(self) -> None:
        """``$$``: every setting, integers below ``$100`` without decimals."""
        for key in sorted(self.settings):
            value = self.settings[key]
            text = f"{int(value)}" if float(value).is_integer() and key < 100 else f"{value:.3f}"
            self._send(f"${key}={text}")

    def _report_build(self) -> None:
        """``$I``: the version and the build's ``[OPT:letters,blocks,rx]``."""
        self._send(f"[VER:{VERSION}.20190830:]")
        self._send(f"[OPT:{self.options},{PLANNER_BLOCKS},{RX_BUFFER_SIZE}]")

    def _report_modes(self) -> None:
        """``$G``: the parser's modal state."""
        motion = "G91" if self._modal_g91 else "G90"
        units = "G20" if self._modal_inch else "G21"
        spindle = "M3" if self.spindle else "M5"
        cool = " ".join(c for c, on in (("M7", self.mist), ("M8", self.flood)) if on) or "M9"
        feed = f"F{self._feed * 60:.0f} S{self.spindle:.0f}"
        self._send(f"[GC:G0 G54 G17 {units} {motion} G94 {spindle} {cool} T0 {feed}]")

    def _report_offsets(self) -> None:
        """``$#``: the work coordinate offset (G54 only)."""
        self._send("[G54:" + ",".join(f"{w:.3f}" for w in self.wco) + "]")
