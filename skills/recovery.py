"""Recovery and bookkeeping skills: retract, lighting, checks, and the per-wire record.

Recovery *policies* live in the trees (YAML): these skills are the moves and checks the
recovery branches are made of.
"""

from __future__ import annotations

import enum
from typing import ClassVar

from pinsert.bt.skill import Param, PortInformation, Status
from pinsert.hal.interfaces import MotionState
from pinsert.perception import vision
from pinsert.skills.base import CellSkill, port
from pinsert.skills.connector import resolve_connector

__all__ = ["AdjustLighting", "BeginWire", "CheckDetentDepth", "CheckLighting", "RecordInserted", "Retract",
           "SetLight", "SkipHole"]



class Retract(CellSkill):
    """Stop the wrist and lift the robot straight up to the safe height (recovery)."""
    COMMANDS = frozenset({"robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"})

    EXPECTS_CONTACT = True
    """It touches on purpose: the contact guard lets it (:class:`pinsert.hal.safety.ContactGuard`)."""

    PARAMETERS = {
        "speed": Param(float, 30.0, "lift speed, mm/s", min=0.1),
        "extra_mm": Param(float, 0.0, "lift this much above the safe height, mm", min=0.0),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    class Phase(enum.Enum):
        """Stop, then lift."""

        WAITING = "waiting for rest"
        LIFTING = "lifting"

    def start(self) -> None:
        """Stop every axis; the lift starts once they are at rest."""
        self.c.wrist.stop()
        self.c.robot.stop()
        safe = self.c.stations.poses().safe_height + self.params["extra_mm"]
        self._target = max(safe, self.c.robot.y.position())
        self.set_phase(self.Phase.WAITING, 5.0)

    def step(self) -> Status:
        """Nothing goes on until the robot and the wrist are at rest; then the phase's handler."""
        if not self._at_rest():
            return self.wait_until(self._at_rest)
        return super().step()

    def _at_rest(self) -> bool:
        return self.robot_idle() and self.c.wrist.state() is MotionState.IDLE

    def on_waiting(self) -> Status:
        """At rest: lift."""
        robot = self.c.robot
        self._target = max(self._target, robot.y.position())
        self.motion.move_to(robot.y, self._target, self.params["speed"])
        self.set_phase(self.Phase.LIFTING, 10.0)
        return Status.RUNNING

    def on_lifting(self) -> Status:
        """Lifted and at rest."""
        return Status.SUCCESS


class SetLight(CellSkill):
    """Switch a light on or off (the front light is on for the whole procedure)."""
    COMMANDS = frozenset({"light.back", "light.front"})

    PARAMETERS = {
        "light": Param(str, "front", "which light", choices=("front", "back")),
        "lit": Param(bool, True, "on (true) or off (false); YAML reads a key 'on' as a boolean, hence 'lit'"),
        "level": Param(float, -1.0, "level 0-1 (negative: keep the level it has)", max=1.0),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def step(self) -> Status:
        """Switch it."""
        light = self.c.front_light if self.params["light"] == "front" else self.c.back_light
        level = self.params["level"]
        light.set(self.params["lit"], None if level < 0 else level)
        self.feedback_message = f"{self.params['light']} light {'on' if self.params['lit'] else 'off'}"
        return Status.SUCCESS


class CheckLighting(CellSkill):
    """Condition: is the pin bright enough against its background to servo on?"""
    COMMANDS = frozenset[str]()

    PARAMETERS = {"min_contrast": Param(float, 0.0, "override the vision's contrast threshold (0: its own)",
                                        min=0.0)}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    class Phase(enum.Enum):
        """One phase: the look at a fresh frame."""

        LOOKING = "looking"

    def start(self) -> None:
        """Wait for a frame exposed now."""
        self.want_frame_after()
        self.set_phase(self.Phase.LOOKING, 2.0)

    def on_looking(self) -> Status:
        """SUCCESS when the lighting is good enough."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        q = vision.lighting_quality(frame.image)
        ok = q.ok if self.params["min_contrast"] <= 0 else q.contrast >= self.params["min_contrast"]
        if q.dark:
            return self.fail("the frame is black: camera or front light failed")
        if not ok:
            return self.fail(f"contrast {q.contrast:.3f} too low (suggested gain x{q.suggested_gain:.2f})")
        self.feedback_message = f"contrast {q.contrast:.3f}"
        return Status.SUCCESS


class AdjustLighting(CellSkill):
    """Raise the front light or the camera's exposure until the pin stands out (recovery)."""
    COMMANDS = frozenset({"camera", "light.front"})

    PARAMETERS = {
        "attempts": Param(int, 4, "adjustments before giving up", min=1),
        "max_exposure": Param(float, 4.0, "largest relative exposure to use", min=1.0),
    }
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    class Phase(enum.Enum):
        """The first look, then one look after each adjustment (the tick log counts them)."""

        LOOKING = "looking"
        ADJUSTED = "adjusted"

    def start(self) -> None:
        """Look at a fresh frame."""
        self._tries = 0
        self.want_frame_after()
        self.set_phase(self.Phase.LOOKING, 3.0)

    def on_looking(self) -> Status:
        """Measure, adjust, repeat."""
        frame = self.fresh_frame()
        if frame is None:
            return Status.RUNNING
        q = vision.lighting_quality(frame.image)
        if q.ok and not q.dark:
            self.feedback_message = f"lighting ok: contrast {q.contrast:.3f}"
            return Status.SUCCESS
        if self._tries >= self.params["attempts"]:
            return self.fail(f"lighting still poor after {self._tries} adjustments (contrast {q.contrast:.3f})")
        self._tries += 1
        light = self.c.front_light
        gain = max(1.1, min(q.suggested_gain, 4.0)) if not q.dark else 2.0
        level = light.level()
        if not light.is_on() or level < 1.0:
            light.set(True, min(1.0, max(level, 0.05) * gain))
        else:
            cam = self.c.camera
            cam.set_exposure(min(self.params["max_exposure"], cam.exposure() * gain))
        self.want_frame_after()
        self.set_phase(self.Phase.ADJUSTED, 3.0, text=f"adjusted ({self._tries})")
        return Status.RUNNING

    on_adjusted = on_looking


class CheckDetentDepth(CellSkill):
    """Condition: was the detent felt at the connector's nominal depth? If not, the reference is suspect."""
    COMMANDS = frozenset[str]()

    PARAMETERS = {"tolerance_mm": Param(float, 1.5, "allowed difference from the layout's detent depth, mm",
                                        min=0.1)}
    INPUT_PORTS = {
        "connector": port(str, "connector type name or layout file"),
        "detent_depth": port(float, "depth at which the detent was felt, mm (none: nothing to check)",
                              required=False, default=-1.0),
    }
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def step(self) -> Status:
        """Compare (SUCCESS when no pin was inserted: there is nothing to judge the reference by)."""
        layout = resolve_connector(self.get_input("connector"))
        depth = self.get_input("detent_depth")
        if depth < 0:
            return Status.SUCCESS
        if abs(depth - layout.detent_depth) > self.params["tolerance_mm"]:
            return self.fail(
                f"detent felt at {depth:.2f} mm, expected {layout.detent_depth:.2f} mm: the reference is suspect"
            )
        return Status.SUCCESS


class BeginWire(CellSkill):
    """Start the record of one wire (for the job report)."""
    COMMANDS = frozenset[str]()

    PARAMETERS: ClassVar[dict[str, Param]] = {}
    INPUT_PORTS = {"hole": port(int, "the wire's hole")}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def step(self) -> Status:
        """Open the record."""
        if self.journal is not None:
            self.journal.begin_wire(self.get_input("hole"))
        self.feedback_message = f"wire into hole {self.get_input('hole')}"
        return Status.SUCCESS


class RecordInserted(CellSkill):
    """Close the wire's record: inserted; add its hole to the holes that hold a wire."""
    COMMANDS = frozenset[str]()

    PARAMETERS: ClassVar[dict[str, Param]] = {}
    INPUT_PORTS = {
        "peak_force": port(float, "peak insertion force, N", required=False, default=0.0),
        "hole": port(int, "the wire's hole", required=False, default=-1),
        "occupied": port(list, "holes that held a wire before this one", required=False, default=[]),
    }
    OUTPUT_PORTS = {"now_occupied": port(list, "holes that hold a wire now")}

    def step(self) -> Status:
        """Record."""
        hole = self.get_input("hole")
        occupied = list(self.get_input("occupied"))
        if hole >= 0 and hole not in occupied:
            occupied.append(hole)
        self.set_output("now_occupied", occupied)
        if self.journal is not None:
            self.journal.finish_wire(True, None, self.get_input("peak_force"))
        return Status.SUCCESS


class SkipHole(CellSkill):
    """Give up on this wire: record the hole as skipped, and why (the last failure seen)."""
    COMMANDS = frozenset[str]()

    PARAMETERS = {"reason": Param(str, "", "why, if not the last failure recorded")}
    INPUT_PORTS: dict[str, PortInformation] = {}
    OUTPUT_PORTS: dict[str, PortInformation] = {}

    def step(self) -> Status:
        """Record."""
        reason = self.params["reason"]
        if self.journal is not None:
            reason = reason or self.journal.last_failure() or "skipped"
            self.journal.finish_wire(False, reason, None)
        self.feedback_message = f"skipped: {reason}"
        return Status.SUCCESS

