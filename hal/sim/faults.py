"""Faults of the simulated cell, from config (``backends.sim.faults``) or injected at run time.

Each fault has a ``kind``, a trigger (``start`` time in seconds of the cell clock, or for
grasp faults ``on_force``: the true axial force in N that sets it off) and parameters.

Kinds: ``dropped_frames``, ``black_frames``, ``light_failure``, ``force_stuck``,
``force_noisy``, ``force_silent``, ``axis_stall``, ``pin_slip``, ``pin_drop``, ``bent_pin``,
``connector_missing``, ``connector_swap``, ``fixture_offset``; each one's parameters,
defaults and bounds are declared once in :data:`FAULT` and listed in ``docs/formats.md`` (generated from it).

Example::

    faults:
      - {kind: dropped_frames, start: 2.0, duration: 0.5}
      - {kind: pin_slip, on_force: 4.0, offset: 0.5}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import OPTIONAL, REQUIRED, Integer, Number, Section, String, Tagged, Values

__all__ = ["AXES", "FAULT", "KINDS", "Fault", "parse_fault", "parse_faults"]

AXES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")

_START = Number(0.0, min=0.0, unit="s", doc="cell time at which it starts")
_DURATION = Number(math.inf, gt=0.0, finite=False, unit="s", doc="how long it lasts (default: for good)")
_SENSOR = Integer(REQUIRED, choices=(1, 2), doc="which fingertip gauge")
_ON_FORCE = Number(OPTIONAL, gt=0.0, unit="N", doc="instead of ``start``: when the true axial force first reaches this")


def _fault(doc: str, **params: Any) -> Section:
    return Section({"start": _START, **params}, doc=doc)


FAULT = Tagged(
    {
        "dropped_frames": _fault("frames exposed in the window never arrive", duration=_DURATION),
        "black_frames": _fault("frames exposed in the window are black", duration=_DURATION),
        "light_failure": _fault(
            "a light's level drops to 0 (it still reads on)",
            light=String(REQUIRED, choices=("front", "back"), doc="which light"),
            duration=_DURATION,
        ),
        "force_stuck": _fault(
            "a gauge repeats one reading",
            sensor=_SENSOR,
            value=Number(OPTIONAL, unit="N", doc="the reading it repeats (default: its reading at the start)"),
            duration=_DURATION,
        ),
        "force_noisy": _fault(
            "a gauge's noise grows",
            sensor=_SENSOR,
            noise=Number(1.0, min=0.0, max=1000.0, unit="N", doc="standard deviation of the added noise"),
            duration=_DURATION,
        ),
        "force_silent": _fault("a gauge stops sending (its latest() times out)", sensor=_SENSOR, duration=_DURATION),
        "axis_stall": _fault(
            "an axis stalls: FAULT, DeviceFault until reset",
            axis=String(REQUIRED, choices=AXES, doc="which axis"),
        ),
        "pin_slip": _fault(
            "the gripped pin slips in the grasp",
            offset=Number(0.0, min=-10.0, max=10.0, unit="mm", doc="added to the grasp offset c"),
            angle=Number(0.0, min=-90.0, max=90.0, unit="deg", doc="added to the grasp angle theta"),
            protrusion=Number(0.0, min=-50.0, max=50.0, unit="mm", doc="added to the protrusion L"),
            on_force=_ON_FORCE,
        ),
        "pin_drop": _fault("the gripped pin falls", on_force=_ON_FORCE),
        "bent_pin": _fault(
            "every production pin gripped while it lasts is bent: its tip section kinked off the body's axis",
            bend=Number(0.5, min=-5.0, max=5.0, unit="mm", doc="how far the tip lies off the body's axis"),
            direction=Number(0.0, min=-360.0, max=360.0, unit="deg", doc="about the body's axis: 0 along the grasp "
                             "plane's normal (+zw when vertical), 90 along +xw"),
            section=Number(1.5, gt=0.0, max=20.0, unit="mm", doc="length of the bent tip section along the body"),
            duration=_DURATION,
        ),
        "connector_missing": _fault("load_connector does nothing: the fixture stays EMPTY"),
        "connector_swap": _fault(
            "load_connector places another connector than the one asked for",
            connector=String("same", doc="a connector type or layout file; 'same': the asked one; 'mirror': the asked "
                                         "layout mirrored left to right (u -> -u)"),
            pitch_scale=Number(1.0, gt=0.1, max=10.0, doc="the placed layout's hole and mark positions scaled by this "
                                                          "(a wrong pitch)"),
        ),
        "fixture_offset": _fault(
            "the connector is placed this far from where the fixture's pose says (on top of its uncertainty)",
            dx=Number(0.0, min=-50.0, max=50.0, unit="mm", doc="added to the face centre's xw"),
            dz=Number(0.0, min=-50.0, max=50.0, unit="mm", doc="added to the face centre's zw"),
        ),
    },
    what="fault kind",
    title="a {kind} fault",
    doc="one fault",
)
"""The declaration of a fault entry (``backends.sim.faults[]``, or a mapping given to ``inject``)."""

KINDS: dict[str, tuple[str, ...]] = {
    kind: tuple(k for k in sec.fields if k not in ("kind", "start")) for kind, sec in FAULT.variants.items()
}
"""Every fault kind and the parameters it takes (besides ``kind`` and ``start``)."""

@dataclass
class Fault:
    """One fault: what, when, and its parameters.

    Attributes:
        kind: One of :data:`KINDS`.
        start: Cell time at which it starts (s); ``-inf`` with ``on_force``.
        duration: How long it lasts (s); ``inf`` for good.
        params: The kind's parameters.
        on_force: For ``pin_slip``/``pin_drop``: trigger when the true force exceeds this (N).
        fired: Whether a one-shot fault has happened.
    """

    kind: str
    start: float = 0.0
    duration: float = math.inf
    params: dict[str, Any] = field(default_factory=dict)
    on_force: float | None = None
    fired: bool = False

    def active(self, t: float) -> bool:
        """Whether the fault is in force at ``t`` (for windowed kinds)."""
        return self.start <= t < self.start + self.duration

    @property
    def end(self) -> float:
        """When it ends."""
        return self.start + self.duration


def parse_fault(d: Any, where: Location | None = None) -> Fault:
    """Read one fault entry (a mapping); a bad entry is a ConfigError at its location."""
    loc = where or Location("<fault>")
    if isinstance(d, Fault):
        return d
    if not isinstance(d, yamlio.LocDict):
        if not isinstance(d, dict):
            raise ConfigError(f"a fault must be a mapping with a 'kind', got {yamlio.kind(d)}", loc)
        d = yamlio.to_locdict(d, loc)
    kind = d.get("kind")
    v: Values = FAULT.read(d, d.where(), kind if isinstance(kind, str) else "fault")
    params = {k: v[k] for k in KINDS[v.kind] if k not in ("duration", "on_force") and v[k] is not None}
    return Fault(kind=v.kind, start=v.start, duration=v.get("duration", math.inf), params=params,
                 on_force=v.get("on_force"))


def parse_faults(items: list[Any], where: Location | None = None) -> list[Fault]:
    """Read a list of fault entries."""
    out = []
    for i, item in enumerate(items):
        loc = items.where(i) if isinstance(items, yamlio.LocList) else where
        out.append(parse_fault(item, loc))
    return out
