"""The emulated GRBL controller's state machine: boot, reset, alarms, feed hold, the door, homing's end.

protocol.c, motion_control.c and limits.c of GRBL 1.1h: the real-time bytes (``?``, ``!``,
``~``, 0x18, 0x85, the coolant toggles) act on the state at once; a reset during motion is
ALARM:3 (ALARM:6 while homing); ``!`` in Jog is a jog cancel, in Idle Hold:0; a door opened
(``[OPT:+]``) stops the motion and switches spindle and coolant off until ``~`` with it closed.
"""

from __future__ import annotations

from pinsert.hal.emulators.grbl_model import BANNER, Block
from pinsert.hal.emulators.grbl_reports import Reports


class StateMachine(Reports):
    """The machine states of the emulated controller and the real-time commands."""

    def _boot(self) -> None:
        self._send("")
        self._send(BANNER)
        if self.settings[22]:
            self._state = "Alarm"
            self._send("[MSG:'$H'|'$X' to unlock]")
        else:
            self._state = "Idle"

    def _moving(self) -> bool:
        return any(isinstance(b, Block) for b in self._planner) and self._state in ("Run", "Jog", "Hold", "Home")

    def _reset(self) -> None:
        homing = self._state == "Home"
        was_moving = self._moving() or homing
        if self.drive is not None:
            was_moving = was_moving or not self.drive.idle()
            self.drive.stop()
        self._planner.clear()
        self._rx.clear()
        self._held_line = None
        self._pending_sync = None
        self._hold = self._cancel = False
        self._report_pending = self._hold_pending = False
        self._door, self._door_restore = False, None
        self._modal_g91 = self._modal_inch = False
        self.spindle, self.flood, self.mist = 0.0, False, False
        self._notify_outputs()
        if was_moving:
            self._send("ALARM:6" if homing else "ALARM:3")  # motion_control.c: mc_reset()
        self._critical = False
        self._send("")
        self._send(BANNER)
        if was_moving or self.settings[22] or self._state == "Alarm":
            self._state = "Alarm"
            self._send("[MSG:'$H'|'$X' to unlock]")
        else:
            self._state = "Idle"

    def _alarm(self, code: int, *, critical: bool) -> None:
        self._planner.clear()
        self._pending_sync = None
        self._held_line = None
        self._hold = self._cancel = False
        self._state = "Alarm"
        self._send(f"ALARM:{code}")
        if critical:
            self._critical = True
            self._send("[MSG:Reset to continue]")

    def _realtime(self, byte: int) -> bool:
        """protocol.c: a real-time command acted on as it arrives; whether ``byte`` was one."""
        if byte == ord("?"):
            if self._state == "Home":
                self._report_pending = True  # limits.c: no protocol_execute_realtime() while homing
            else:
                self._report()
        elif byte == ord("!"):
            self._feed_hold()
        elif byte == ord("~"):
            self._cycle_start()
        elif byte == 0x18:
            self._reset()
        elif byte == 0x85:
            if self._state == "Jog":
                self._cancel = True
        elif byte in (0xA0, 0xA1):
            self._coolant_toggle(byte)
        else:
            return False
        return True

    def _coolant_toggle(self, byte: int) -> None:
        """0xA0 (flood) and 0xA1 (mist) toggles, honoured in Idle, Run and Hold."""
        if byte == 0xA1 and not self.mist_enabled:
            return  # serial.c: no CMD_COOLANT_MIST_OVR_TOGGLE without ENABLE_M7
        if self._state in ("Idle", "Run", "Hold"):
            if byte == 0xA0:
                self.flood = not self.flood
            else:
                self.mist = not self.mist
            self._outputs_changed()

    def _feed_hold(self) -> None:
        """protocol.c, EXEC_FEED_HOLD: a hold in Jog is a jog cancel; in Idle, Hold:0 at once."""
        if self._state == "Home":
            self._hold_pending = True  # acted on when the homing cycle returns
        elif self._state == "Jog":
            self._cancel = True  # a feed hold cancels a jog (state stays Jog, then Idle)
        elif self._state == "Run" or (self._state == "Idle" and self._planner):
            self._hold = True
        elif self._state == "Idle":
            self._hold = True  # sys.suspend = SUSPEND_HOLD_COMPLETE: Hold:0 until '~'
            self._state = "Hold"

    def _cycle_start(self) -> None:
        if self._state == "Door" and self._door and not self._door_ajar():
            self._door_close()
        elif self._hold and self._state == "Hold" and self._current_speed() == 0:
            self._hold = False
            if not any(isinstance(b, Block) for b in self._planner):
                self._state = "Idle"  # nothing to resume

    def _door_open(self) -> None:
        """protocol.c EXEC_SAFETY_DOOR: stop (a jog is cancelled first), spindle and coolant off."""
        self._send("[MSG:Check Door]")
        if self._state == "Jog":
            self._cancel = True
        elif self._state == "Run":
            self._hold = True
        if self.drive is not None:
            self.drive.stop()
        self._door = True
        self._door_restore = (self.spindle, self.flood, self.mist)
        self._state = "Door"
        if self.spindle or self.flood or self.mist:
            self.spindle, self.flood, self.mist = 0.0, False, False
            self._outputs_changed()

    def _door_close(self) -> None:
        """'~' with the door closed: re-energise spindle and coolant, resume or go Idle."""
        self._door = False
        if self._door_restore is not None:
            self.spindle, self.flood, self.mist = self._door_restore
            self._door_restore = None
            self._outputs_changed()
        self._cancel = False
        if any(isinstance(b, Block) for b in self._planner):
            self._hold = False
            head = self._planner[0]
            self._state = "Jog" if isinstance(head, Block) and head.jog else "Run"
            if isinstance(head, Block):
                head.start = []
        else:
            self._hold = False
            self._state = "Idle"

    def _homed(self) -> None:
        """limits.c, end of limits_go_home(): machine position at the switches, then pending flags."""
        pulloff = self.settings[27]
        mask = int(self.settings[23])
        for i in range(3):
            if "Z" in self.options:
                self.mpos[i] = 0.0  # HOMING_FORCE_SET_ORIGIN
            elif mask & (1 << i):
                self.mpos[i] = -self.settings[130 + i] + pulloff
            else:
                self.mpos[i] = -pulloff
        self._state = "Idle"
        self._send("ok")
        if self._report_pending:
            self._report_pending = False
            self._report()
        if self._hold_pending:
            self._hold_pending = False
            self._feed_hold()  # executed now, in Idle: Hold:0

