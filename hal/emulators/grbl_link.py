"""``grbl://emulator/NAME``: GRBL emulators started from a cell config, as device links.

The GRBL driver reaches an emulator through the link factory :func:`open_link`, registered
under the entry point group ``pinsert.hal.links`` as ``grbl`` (``pyproject.toml``), so the
driver never imports an emulator. The emulator's section of the cell config is read here::

    backends:
      grbl:
        emulators:
          effector:
            axes: {X: wrist.x, Z: wrist.z, Y: platform}   # GRBL letter: world axis ('-' flips)
            pins: {P: beam1, Z: beam2}                      # status-report pins: beams
            outputs: {flood: gripper, spindle: front_light}
            settings: {10: 3}                               # GRBL $-settings of the emulator
            options: V                                      # [OPT:] letters of its build (V: default)

An emulator with ``axes``, ``pins`` or ``outputs`` is bound to the simulated world
(``clock: sim`` only) and runs in lock-step with the cell clock
(:class:`~pinsert.hal.emulators.world_link.Lockstep`); without, it runs free on the wall clock.
"""

from __future__ import annotations

import logging
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.base.schema import OPTIONAL, MapOf, Number, Schema, Section, String, Values
from pinsert.hal.cellconfig import DeviceUrl, OpenContext
from pinsert.hal.drivers.grbl_options import BACKEND
from pinsert.hal.emulators.grbl_emulator import DEFAULT_OPTIONS, GrblEmulator
from pinsert.hal.emulators.world_link import Lockstep, WorldDrive, sim_world

log = logging.getLogger(__name__)

WORLD_AXES = ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z", "platform")
OUTPUT_KINDS = ("spindle", "flood", "mist")
OUTPUT_ROLES = ("gripper", "front_light", "back_light")
PIN_LETTERS = "XYZPDHRS"

EMULATOR = Section(
    {
        "axes": Section(
            {letter: String(OPTIONAL, choices=WORLD_AXES + tuple(f"-{a}" for a in WORLD_AXES),
                            doc=f"the world axis GRBL's {letter} drives ('-' flips it)") for letter in "XYZ"},
            doc="GRBL letter: world axis (binds the emulator to the simulated world)",
        ),
        "pins": Section(
            {pin: String(OPTIONAL, choices=("beam1", "beam2"), doc=f"the beam on input pin {pin}")
             for pin in PIN_LETTERS},
            doc="status-report input pin: beam (P probe, X/Y/Z limits, D door, ...)",
        ),
        "outputs": Section(
            {kind: String(OPTIONAL, choices=OUTPUT_ROLES, doc=f"the device on the {kind} output")
             for kind in OUTPUT_KINDS},
            doc="controller output: the gripper or a light on it",
        ),
        "settings": MapOf(Number(min=0, max=1e6, doc="its value"), key_name="N",
                          doc="GRBL $-settings of the emulator ($N: value)"),
        "options": String(DEFAULT_OPTIONS, doc="[OPT:] letters of its build (V: default; M mist, + door, "
                                               "Z HOMING_FORCE_SET_ORIGIN)"),
    },
)
"""One entry of ``backends.grbl.emulators``."""

GRBL_EMULATORS = Schema(
    "GRBL emulators (backends.grbl.emulators.NAME)", EMULATOR,
    doc="A GRBL emulator started by a ``grbl://emulator/NAME`` device string. One with ``axes``, ``pins`` or "
        "``outputs`` is bound to the simulated world (``clock: sim`` only); without, it moves its own axes.",
    example="axes: {X: wrist.x, Z: wrist.z, Y: platform}\npins: {P: beam1, Z: beam2}\n"
            "outputs: {flood: gripper, spindle: front_light}\nsettings: {10: 3}",
)
"""The emulator's section, for the docs."""


class GrblEmulatorLink:
    """A GRBL emulator as the GRBL driver's device link.

    Attributes:
        port: The pseudo-terminal the driver opens.
        simulated: Whether the driver runs in lock-step with the cell's simulated clock.
        emulator: The :class:`GrblEmulator`.
        machine_limits: GRBL letter -> machine range of a world-bound axis.
        origins: GRBL letter -> where the world's origin is in machine coordinates (a HAL
            offset of ``sign * origin`` makes HAL positions the world's).
        truth: The simulated world behind the devices (the run report's oracle), or None.
    """

    def __init__(self, emulator: GrblEmulator, clock: Any, world: Any, letters: dict[str, tuple[str, float]],
                 origins: dict[str, float]) -> None:
        self.emulator = emulator
        self.port = emulator.port
        self.simulated = bool(clock.simulated)
        self._clock = clock
        self.truth = world
        self.origins = origins
        self.machine_limits: dict[str, tuple[float, float]] = {}
        for letter, (axis_name, sign) in letters.items():
            lo, hi = world.axis_params[axis_name].limits
            a, b = sorted((sign * lo - origins.get(letter, 0.0), sign * hi - origins.get(letter, 0.0)))
            self.machine_limits[letter] = (a, b)
        self._lockstep: Lockstep | None = None

    def bind(self, controller: Any) -> None:
        """Before the driver opens: in lock-step, the driver pumps the link instead of a thread."""
        if self.simulated:
            self._lockstep = Lockstep(controller, self.emulator, self._clock)
            controller.pump = self._lockstep.pump

    def start(self) -> None:
        """After the driver opened: pump on every advance of the cell clock."""
        if self._lockstep is not None:
            self._lockstep.attach()

    def close(self) -> None:
        """Stop pumping and close the emulator."""
        if self._lockstep is not None:
            self._lockstep.close()
        self.emulator.close()


def emulator_config(ctx: OpenContext, name: str, url: DeviceUrl) -> Values:
    """The section ``backends.grbl.emulators.NAME``, read through :data:`EMULATOR`."""
    section = BACKEND.read(ctx.options, ctx.options.where(), "backends.grbl").emulators
    if section is None or name not in section:
        known = ", ".join(section or []) or "none"
        raise url.error(f"no emulator '{name}' in backends.grbl.emulators (configured: {known})")
    cfg = section[name]
    if cfg is None:
        cfg = yamlio.loads("{}", str(ctx.path))
    if not isinstance(cfg, yamlio.LocDict):
        raise ConfigError(f"'backends.grbl.emulators.{name}' must be a mapping", section.where(name))
    return EMULATOR.read(cfg, section.where(name), f"backends.grbl.emulators.{name}")


def _given(section: Values) -> dict[str, str]:
    """The keys written in a section of optional entries, in the file's order."""
    return {key: section[key] for key in section.source if section[key] is not None}


def _axes(cfg: Values) -> dict[int, tuple[str, float]]:
    return {
        "XYZ".index(letter): (world_axis.lstrip("-"), -1.0 if world_axis.startswith("-") else 1.0)
        for letter, world_axis in _given(cfg.axes).items()
    }


def _pins_outputs_settings(cfg: Values, what: str) -> tuple[dict[str, str], dict[str, str], dict[int, float]]:
    pins = _given(cfg.pins)
    outputs = _given(cfg.outputs)
    settings: dict[int, float] = {}
    for key, value in cfg.settings.items():
        if not str(key).isdigit():
            raise ConfigError(f"'{what}.settings' maps GRBL setting numbers to numbers, got {key}: {value}",
                              cfg.where("settings"))
        settings[int(key)] = float(value)
    return pins, outputs, settings


def open_link(ctx: OpenContext, name: str, url: DeviceUrl) -> GrblEmulatorLink:
    """Start the emulator ``backends.grbl.emulators.NAME`` and return its link (entry point ``grbl``).

    Raises:
        ConfigError: the section is missing or wrong, or a bound emulator without ``clock: sim``.
    """
    cfg = emulator_config(ctx, name, url)
    what = f"backends.grbl.emulators.{name}"
    axes = _axes(cfg)
    pins, outputs, extra = _pins_outputs_settings(cfg, what)
    settings: dict[int, float] = {110: 12000.0, 111: 12000.0, 112: 12000.0, 10: 3}
    clock = ctx.clock
    bound = bool(axes or pins or outputs)
    if bound and not clock.simulated:
        raise ConfigError(f"'{what}' is bound to the simulated world, which needs 'clock: sim'", cfg.where())
    drive = None
    world = None
    letters: dict[str, tuple[str, float]] = {}
    origins: dict[str, float] = {}
    if bound:
        world = sim_world(ctx)
        for i, (axis_name, sign) in axes.items():
            ap = world.axis_params[axis_name]
            settings[110 + i] = ap.max_speed * 60.0
            settings[120 + i] = ap.accel
            lo, hi = sorted((sign * ap.limits[0], sign * ap.limits[1]))
            settings[130 + i] = hi - lo  # GRBL's machine space [-$13x, 0] is the world's travel
            origins["XYZ"[i]] = hi
            letters["XYZ"[i]] = (axis_name, sign)
        settings.update(extra)
        drive = WorldDrive(world, axes, pins, outputs, settings.get(30, 1000.0),
                           origins={"XYZ".index(k): v for k, v in origins.items()})
    else:
        settings.update(extra)
    options = cfg.options
    emu = GrblEmulator(settings, io=drive, drive=drive if axes else None, start=not clock.simulated,
                       boot=not clock.simulated, options=options)
    return GrblEmulatorLink(emu, clock, world, letters, origins)
