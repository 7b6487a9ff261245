"""The emulated GRBL controller's motion: the planner's blocks run by its own axes or a world's.

The planner (planner.c, stepper.c of GRBL 1.1h, simplified): blocks that continue in the same
direction are joined at speed, a corner stops; one trapezoid per straight run at the smallest
``$12x``; a hold or a jog cancel decelerates to rest (a cancel then flushes the planner).
Axes that move themselves (:class:`~.grbl_model.AxisDrive`, a simulated world's) get one move
per straight run. Homing's duration and the machine space (soft limits) live here too.
"""

from __future__ import annotations

import itertools
import math

from pinsert.hal.emulators.grbl_model import AxisDrive, Block, Sync
from pinsert.hal.emulators.grbl_states import StateMachine


class MotionModel(StateMachine):
    """The planner and the axes of the emulated controller."""

    def _run_blocks(self) -> list[Block]:
        """The head block and the blocks after it that continue in the same direction.

        GRBL's planner joins such blocks at speed (junction deviation); the emulator does
        the same for straight runs and stops at corners.
        """
        head = self._planner[0]
        assert isinstance(head, Block)
        prev = list(head.start) if head.start else list(self.mpos)
        run: list[Block] = []
        d0: list[float] | None = None
        for b in self._planner:
            if not isinstance(b, Block) or b.jog != head.jog:
                break
            vec = [t - s for t, s in zip(b.target, prev, strict=True)]
            length = math.sqrt(sum(v * v for v in vec))
            if length > 1e-12:
                u = [v / length for v in vec]
                if d0 is None:
                    d0 = u
                elif any(abs(a - c) > 1e-6 for a, c in zip(u, d0, strict=True)):
                    break
            run.append(b)
            prev = list(b.target)
        return run or [head]

    def _step(self, dt: float, now: float) -> None:
        if self._state == "Home":
            if now >= self._home_until:
                self._homed()
            return
        if self.door_enabled and not self._door and self._state not in ("Alarm", "Sleep", "Check") \
                and self._door_ajar():
            self._door_open()
        if self._state in ("Alarm", "Sleep", "Check"):
            return
        if self._state == "Door":
            if self.drive is not None:
                self.mpos = self.drive.positions()
            elif self._planner and isinstance(self._planner[0], Block):
                self._decelerate(self._planner[0], dt)
            return
        if self._pending_sync is not None:
            self._step_sync(self._pending_sync, now)
            return
        if self.drive is not None:
            self._step_driven(self.drive)
            return
        self._step_own(dt)

    def _step_sync(self, sync: Sync, now: float) -> None:
        """A planner-synchronised action: once the planner is empty, run it, dwell, then ``ok``."""
        if any(isinstance(b, Block) for b in self._planner):
            return
        if self._dwell_until == 0.0:
            sync.action()
            self._dwell_until = now + sync.dwell
        if now >= self._dwell_until:
            self._pending_sync = None
            self._dwell_until = 0.0
            self._send("ok")

    def _step_own(self, dt: float) -> None:
        """Move the emulator's own axes along the planner's head block for ``dt`` seconds."""
        if not self._planner:
            if self._state in ("Run", "Jog"):
                self._state = "Idle"
            return
        head = self._planner[0]
        if isinstance(head, Sync):  # not reached: syncs are held, never queued
            self._planner.popleft()
            return
        if not head.start:
            head.start = list(self.mpos)
            head.length = math.dist(head.start, head.target)
        if self._state in ("Idle",):
            self._state = "Jog" if head.jog else "Run"
        accel = min(self.settings[120 + i] for i in range(3))
        stopping = self._hold or self._cancel
        run = self._run_blocks()
        remaining = head.length - head.done + sum(math.dist(a.target, b.target) for a, b in itertools.pairwise(run))
        if stopping:
            head.speed = max(0.0, head.speed - accel * dt)
        else:
            brake = math.sqrt(max(0.0, 2 * accel * remaining))
            head.speed = min(head.rate, head.speed + accel * dt, brake if remaining > 1e-9 else 0.0)
            if remaining > 1e-9 and head.speed < accel * dt:
                head.speed = min(remaining / max(dt, 1e-6), accel * dt, head.rate)
        head.done = min(head.length, head.done + head.speed * dt)
        frac = head.done / head.length if head.length > 0 else 1.0
        self.mpos = [s + (t - s) * frac for s, t in zip(head.start, head.target, strict=True)]
        if stopping and head.speed == 0.0:
            if self._cancel:
                self._planner.clear()
                self._cancel = False
                self._state = "Idle"
            else:
                self._state = "Hold"
            return
        if self._state == "Hold" and not self._hold:
            self._state = "Jog" if head.jog else "Run"
        if head.done >= head.length - 1e-9:
            self.mpos = list(head.target)
            self._planner.popleft()
            if len(run) > 1:  # the next block continues the run: no stop at the junction
                run[1].start = list(head.target)
                run[1].length = math.dist(run[1].start, run[1].target)
                run[1].speed = min(head.speed, run[1].rate)
            if not self._planner:
                self._state = "Idle"
            else:
                nxt = self._planner[0]
                if isinstance(nxt, Block):
                    self._state = "Jog" if nxt.jog else "Run"

    def _decelerate(self, head: Block, dt: float) -> None:
        """Brake the head block to rest (Door state of the emulator's own axes); a jog is flushed."""
        if not head.start:
            return
        accel = min(self.settings[120 + i] for i in range(3))
        head.speed = max(0.0, head.speed - accel * dt)
        head.done = min(head.length, head.done + head.speed * dt)
        frac = head.done / head.length if head.length > 0 else 1.0
        self.mpos = [a + (b - a) * frac for a, b in zip(head.start, head.target, strict=True)]
        if head.speed == 0.0 and self._cancel:
            self._planner.clear()
            self._cancel = False

    def _step_driven(self, drive: AxisDrive) -> None:
        self.mpos = drive.positions()
        if drive.faulted():
            drive.stop()
            self._alarm(1, critical=True)  # a stall or limit of the driven axes: as a hard limit
            return
        head = self._planner[0] if self._planner else None
        if not isinstance(head, Block):
            if self._state in ("Run", "Jog") and drive.idle():
                self._state = "Idle"
            return
        run = self._run_blocks()
        target = list(run[-1].target)
        if not head.start:  # a new run of blocks begins
            head.start = list(self.mpos)
            self._driven_target = None
            if self._state in ("Idle", "Hold"):
                self._state = "Jog" if head.jog else "Run"
        if self._hold or self._cancel:
            if not self._stop_sent:
                drive.stop()
                self._stop_sent = True
        elif self._driven_target != target:
            # one world move to the end of the straight run; blocks added to it extend the move
            drive.start(list(self.mpos), target, run[-1].rate)
            self._driven_target = target
            head.speed = run[-1].rate
            return
        while self._planner and any(self._planner[0] is b for b in run[:-1]):
            passed = self._planner[0]
            assert isinstance(passed, Block)
            if not self._passed(passed):
                break
            self._planner.popleft()
            nxt = self._planner[0]
            assert isinstance(nxt, Block)
            nxt.start = list(passed.target)
        if not drive.idle():
            return
        self._stop_sent = False
        self._driven_target = None
        head = self._planner[0]
        assert isinstance(head, Block)
        head.speed = 0.0
        if self._cancel:
            self._planner.clear()
            self._cancel = False
            self._state = "Idle"
        elif self._hold:
            self._state = "Hold"
            head.start = []  # resume: re-issue the move from where it stopped
        else:
            for _ in run:
                if self._planner and isinstance(self._planner[0], Block):
                    self._planner.popleft()
            nxt_block = self._planner[0] if self._planner else None
            self._state = ("Jog" if nxt_block.jog else "Run") if isinstance(nxt_block, Block) else "Idle"

    def _passed(self, block: Block) -> bool:
        """Whether the machine has gone past ``block``'s end (along the block)."""
        if not block.start:
            return False
        vec = [t - s for t, s in zip(block.target, block.start, strict=True)]
        length = math.sqrt(sum(v * v for v in vec))
        if length <= 1e-12:
            return True
        along = sum((m - s) * v for m, s, v in zip(self.mpos, block.start, vec, strict=True)) / length
        return along >= length - 1e-6

    def homing_duration(self) -> float:
        """Seconds of ``limits_go_home()`` for the default cycles (Z, then X and Y).

        Each cycle: search to the switches at ``$25`` (from :attr:`switch_distance` of the
        travel), pull off ``$27`` at ``$25``, locate at ``$24``, pull off again; ``$26`` ms of
        debounce after each of the four moves.
        """
        st = self.settings
        seek, feed, pulloff, debounce = st[25] / 60, st[24] / 60, st[27], st[26] / 1000
        total = 0.0
        for cycle in ((2,), (0, 1)):
            search = max(self.switch_distance * st[130 + i] for i in cycle)
            total += search / seek + 2 * pulloff / seek + pulloff / feed + 4 * debounce
        return total

    def within_travel(self, target: list[float]) -> bool:
        """system.c: system_check_travel_limits(): machine space is ``[-$13x, 0]``.

        With ``HOMING_FORCE_SET_ORIGIN`` (``[OPT:Z]``), an axis whose ``$23`` homing direction
        bit is set lives in ``[0, $13x]`` instead.
        """
        mask = int(self.settings[23])
        for i in range(3):
            travel = self.settings[130 + i]
            lo, hi = (0.0, travel) if "Z" in self.options and mask & (1 << i) else (-travel, 0.0)
            if not lo - 1e-9 <= target[i] <= hi + 1e-9:
                return False
        return True

