"""The insertion procedure's skills, under the module name they had before they were split.

The skills live in one module per step of the procedure (BRIEF.md, "The procedure"):
:mod:`~pinsert.skills.connector` (place the connector, locate the holes),
:mod:`~pinsert.skills.pin` (acquire, measure, return, reject and release a pin),
:mod:`~pinsert.skills.bend` (a bent pin),
:mod:`~pinsert.skills.reference` (the LED touch, the move above the reference),
:mod:`~pinsert.skills.servo` (the three image servos) and :mod:`~pinsert.skills.insert`.
New code imports them from there, or from :mod:`pinsert.skills`.
"""

from __future__ import annotations

from pinsert.skills.connector import LocateHoles, PlaceConnector, resolve_connector
from pinsert.skills.insert import InsertToDetent
from pinsert.skills.pin import AcquirePin, MeasureOrientation, ReleasePin, ReturnPin
from pinsert.skills.reference import LedTouch, MoveAboveReference, clear_column_offset
from pinsert.skills.servo import AdvanceToStrip, DescendToStrip, SidestepToHole, strip_target

__all__ = [
    "AcquirePin",
    "AdvanceToStrip",
    "DescendToStrip",
    "InsertToDetent",
    "LedTouch",
    "LocateHoles",
    "MeasureOrientation",
    "MoveAboveReference",
    "PlaceConnector",
    "ReleasePin",
    "ReturnPin",
    "SidestepToHole",
    "clear_column_offset",
    "resolve_connector",
    "strip_target",
]
