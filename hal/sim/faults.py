"""Faults of the simulated cell, from config (``backends.sim.faults``) or injected at run time.

Each fault has a ``kind``, a trigger (``start`` time in seconds of the cell clock, or for
grasp faults ``on_force``: the true axial force in N that sets it off) and parameters:

==================  ==========================================================================
kind                parameters
==================  ==========================================================================
dropped_frames      ``duration`` (s, default forever): frames exposed in the window never arrive
black_frames        ``duration``: frames exposed in the window are black
light_failure       ``light``: ``front`` or ``back``; its level drops to 0 (it still reads "on")
force_stuck         ``sensor``: 1 or 2; ``value`` (N, default: the reading at the start)
force_noisy         ``sensor``; ``noise`` (N standard deviation, default 1.0); ``duration``
force_silent        ``sensor``: the sensor stops sending (its ``latest()`` times out)
axis_stall          ``axis``: ``robot.x|y|z``, ``wrist.x|z``, ``platform``: FAULT, DeviceFault
pin_slip            ``offset`` (mm added to c), ``angle`` (deg added to theta),
                    ``protrusion`` (mm added to L); at ``start`` or ``on_force``
pin_drop            the gripped pin falls; at ``start`` or ``on_force``
connector_missing   ``load_connector`` does nothing: the fixture stays EMPTY
==================  ==========================================================================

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

__all__ = ["AXES", "KINDS", "Fault", "parse_fault", "parse_faults"]

KINDS: dict[str, tuple[str, ...]] = {
    "dropped_frames": ("duration",),
    "black_frames": ("duration",),
    "light_failure": ("light", "duration"),
    "force_stuck": ("sensor", "value", "duration"),
    "force_noisy": ("sensor", "noise", "duration"),
    "force_silent": ("sensor", "duration"),
    "axis_stall": ("axis",),
    "pin_slip": ("offset", "angle", "protrusion", "on_force"),
    "pin_drop": ("on_force",),
    "connector_missing": (),
}
"""Every fault kind and the parameters it takes (besides ``kind`` and ``start``)."""

AXES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")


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
        from pinsert.hal.sim.params import to_locdict

        if not isinstance(d, dict):
            raise ConfigError(f"a fault must be a mapping with a 'kind', got {yamlio.kind(d)}", loc)
        d = to_locdict(d, loc)
    kind = yamlio.get(d, "kind", str, what="fault kind")
    if kind not in KINDS:
        raise ConfigError(
            f"unknown fault kind '{kind}'{yamlio.did_you_mean(kind, KINDS)}; expected one of: "
            + ", ".join(KINDS),
            d.where("kind"),
        )
    yamlio.check_keys(d, ["kind", "start", *KINDS[kind]], f"a {kind} fault")
    start = yamlio.get(d, "start", float, 0.0, what=f"{kind}.start")
    duration = yamlio.get(d, "duration", float, math.inf, what=f"{kind}.duration")
    if start < 0 or duration <= 0:
        raise ConfigError(
            f"a fault needs start >= 0 and duration > 0, got start {start}, duration {duration}", d.where()
        )
    on_force = yamlio.get(d, "on_force", float, None, what=f"{kind}.on_force") if "on_force" in d else None
    params: dict[str, Any] = {}
    if kind in ("force_stuck", "force_noisy", "force_silent"):
        sensor = yamlio.get(d, "sensor", int, what=f"{kind}.sensor")
        if sensor not in (1, 2):
            raise ConfigError(f"'{kind}.sensor' must be 1 or 2, got {sensor}", d.where("sensor"))
        params["sensor"] = sensor
        if kind == "force_stuck" and "value" in d:
            params["value"] = yamlio.get(d, "value", float, what="force_stuck.value")
        if kind == "force_noisy":
            params["noise"] = yamlio.get(d, "noise", float, 1.0, what="force_noisy.noise")
    elif kind == "light_failure":
        light = yamlio.get(d, "light", str, what="light_failure.light")
        if light not in ("front", "back"):
            raise ConfigError(f"'light_failure.light' must be 'front' or 'back', got '{light}'", d.where("light"))
        params["light"] = light
    elif kind == "axis_stall":
        axis = yamlio.get(d, "axis", str, what="axis_stall.axis")
        if axis not in AXES:
            raise ConfigError(
                f"'axis_stall.axis' must be one of {', '.join(AXES)}, got '{axis}'{yamlio.did_you_mean(axis, AXES)}",
                d.where("axis"),
            )
        params["axis"] = axis
    elif kind == "pin_slip":
        for key in ("offset", "angle", "protrusion"):
            params[key] = yamlio.get(d, key, float, 0.0, what=f"pin_slip.{key}")
    return Fault(kind=kind, start=start, duration=duration, params=params, on_force=on_force)


def parse_faults(items: list[Any], where: Location | None = None) -> list[Fault]:
    """Read a list of fault entries."""
    out = []
    for i, item in enumerate(items):
        loc = items.where(i) if isinstance(items, yamlio.LocList) else where
        out.append(parse_fault(item, loc))
    return out
