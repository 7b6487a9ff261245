"""Built-in skills: py_trees behaviours with ports, registered by name.

Each built-in registers in :data:`pinsert.bt.registry.SKILLS` through the ``pinsert.skills``
entry point group in ``pyproject.toml``, exactly as a skill of another package does.

The classes can be imported from here (``from pinsert.skills import LedTouch, CellSkill``);
a module is imported only when one of its names is first asked for, so importing
``pinsert.skills`` costs nothing.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_MODULES: dict[str, tuple[str, ...]] = {
    "base": ("CellSkill", "SkillPhase", "port"),
    "common": ("CheckValue", "Count", "Fail", "LogMessage", "SetValue", "Succeed", "Wait"),
    "connector": ("LocateHoles", "PlaceConnector"),
    "pin": ("AcquirePin", "MeasureOrientation", "RejectPin", "ReleasePin", "ReturnPin"),
    "bend": ("CheckBend",),
    "reference": ("LedTouch", "MoveAboveReference"),
    "servo": ("AdvanceToStrip", "DescendToStrip", "SidestepToHole"),
    "insert": ("InsertToDetent",),
    "recovery": ("AdjustLighting", "BeginWire", "CheckDetentDepth", "CheckLighting", "RecordInserted", "Retract",
                 "SetLight", "SkipHole"),
    "types": ("GraspInfo", "ImageGains", "Reference", "ServoPoint"),
}
"""Which module of this package defines each name it exports."""

_WHERE = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "AcquirePin",
    "AdjustLighting",
    "AdvanceToStrip",
    "BeginWire",
    "CellSkill",
    "CheckBend",
    "CheckDetentDepth",
    "CheckLighting",
    "CheckValue",
    "Count",
    "DescendToStrip",
    "Fail",
    "GraspInfo",
    "ImageGains",
    "InsertToDetent",
    "LedTouch",
    "LocateHoles",
    "LogMessage",
    "MeasureOrientation",
    "MoveAboveReference",
    "PlaceConnector",
    "RecordInserted",
    "Reference",
    "RejectPin",
    "ReleasePin",
    "Retract",
    "ReturnPin",
    "ServoPoint",
    "SetLight",
    "SetValue",
    "SidestepToHole",
    "SkillPhase",
    "SkipHole",
    "Succeed",
    "Wait",
    "port",
]

if TYPE_CHECKING:  # what the names are, for type checkers (at run time they load lazily)
    from pinsert.skills.base import CellSkill, SkillPhase, port
    from pinsert.skills.bend import CheckBend
    from pinsert.skills.common import CheckValue, Count, Fail, LogMessage, SetValue, Succeed, Wait
    from pinsert.skills.connector import LocateHoles, PlaceConnector
    from pinsert.skills.insert import InsertToDetent
    from pinsert.skills.pin import AcquirePin, MeasureOrientation, RejectPin, ReleasePin, ReturnPin
    from pinsert.skills.recovery import (
        AdjustLighting,
        BeginWire,
        CheckDetentDepth,
        CheckLighting,
        RecordInserted,
        Retract,
        SetLight,
        SkipHole,
    )
    from pinsert.skills.reference import LedTouch, MoveAboveReference
    from pinsert.skills.servo import AdvanceToStrip, DescendToStrip, SidestepToHole
    from pinsert.skills.types import GraspInfo, ImageGains, Reference, ServoPoint


def __getattr__(name: str) -> Any:
    """Import the module that defines ``name`` on first use (PEP 562)."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
