"""The ``grbl://`` backend: device strings to controllers and devices."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, Protocol

import serial

from pinsert.base.errors import ConfigError
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext
from pinsert.hal.drivers.grbl_controller import GrblController
from pinsert.hal.drivers.grbl_devices import (
    AxisSpec,
    GrblAxis,
    GrblGripper,
    GrblLight,
    GrblPlatform,
    GrblRobot,
    GrblWrist,
    _Output,
)
from pinsert.hal.drivers.grbl_options import BACKEND, DEFAULT_BEAMS, DEVICE_OPTIONS
from pinsert.hal.drivers.grbl_protocol import LETTERS, _Owner
from pinsert.hal.drivers.links import link_factory, url_option
from pinsert.hal.interfaces import Device

log = logging.getLogger("pinsert.hal.drivers.grbl")

__all__ = ["DEFAULT_BEAMS", "GrblBackend", "GrblLink", "beam_pin_problem"]


def _opt(url: DeviceUrl, name: str) -> Any:
    return url_option(url, DEVICE_OPTIONS, name)


def _parse_map(url: DeviceUrl, text: str, wanted: tuple[str, ...]) -> dict[str, tuple[str, float]]:
    out: dict[str, tuple[str, float]] = {}
    for item in text.split(","):
        key, _, letter = item.partition(":")
        key, letter = key.strip().lower(), letter.strip().upper()
        sign = -1.0 if letter.startswith("-") else 1.0
        letter = letter.lstrip("+-")
        if key not in wanted or len(letter) != 1 or letter not in LETTERS:
            raise url.error(f"option 'map' must look like {','.join(f'{k}:X' for k in wanted)} "
                            f"(HAL axis : optional '-' and a GRBL axis letter {LETTERS}), got '{item}'")
        out[key] = (letter, sign)
    missing = [k for k in wanted if k not in out]
    if missing:
        raise url.error(f"option 'map' lacks axis {', '.join(missing)}")
    return out


def beam_pin_problem(pin: str, ctl: GrblController) -> str | None:
    """Why interrupting a beam on status-report input ``pin`` could stop the machine, or None.

    The probe input ``P`` is read only by G38 probing (probe.c). A limit input ``X``/``Y``/``Z``
    is an alarm with hard limits (``$21=1``: ALARM:1) and a homing switch with ``$22=1``. The
    control inputs act: ``H`` feed hold, ``S`` cycle start, ``R`` reset; ``D`` is the safety door
    (protocol.c: Door state, spindle and coolant off), reported only by builds with ``[OPT:+]``.
    """
    if pin == "P":
        return None
    if pin in "XYZ":
        hard, homing = ctl.settings.get(21, 0.0), ctl.settings.get(22, 0.0)
        if hard or homing:
            return (f"it is the {pin} limit switch input, and this controller has $21={hard:g} (hard limits: "
                    f"an interruption is ALARM:1) and $22={homing:g} (homing uses it); both must be 0")
        return None
    return {
        "D": "it is the safety door: with [OPT:+] an interruption puts GRBL into Door, which stops spindle "
             "and coolant (the gripper and the lights); a default build never reports D",
        "H": "it is the feed hold input: an interruption holds the machine",
        "S": "it is the cycle start input",
        "R": "it is the reset input: an interruption resets the controller",
    }[pin]


class GrblLink(Protocol):
    """A device link: what ``grbl://emulator/NAME`` opens instead of a serial port.

    Link factories are registered under the entry point group ``pinsert.hal.links`` (name
    ``grbl``) by the package that provides them: the driver never imports an emulator.
    """

    port: str
    simulated: bool
    machine_limits: dict[str, tuple[float, float]]
    origins: dict[str, float]
    truth: Any
    emulator: Any

    def bind(self, controller: GrblController) -> None:
        """Called before the controller opens (a lock-step link sets ``controller.pump``)."""

    def start(self) -> None:
        """Called after the controller opened."""

    def close(self) -> None:
        """Release the link (after the controller closed)."""


class GrblBackend(Backend):
    """Opens GRBL devices; one :class:`GrblController` per port, shared by roles.

    ``grbl://emulator/NAME?...`` opens a device link instead of a serial port: the link factory
    registered as ``grbl`` in the entry point group ``pinsert.hal.links``
    (:mod:`pinsert.hal.emulators.grbl_link` reads ``backends.grbl.emulators.NAME``, starts the
    emulator on a pseudo-terminal and the driver opens its real ``/dev/pts/N``).
    """

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)
        self.controllers: dict[str, GrblController] = {}
        self._outputs: dict[str, list[_Output]] = {}
        self._cfg = BACKEND.read(ctx.options, ctx.options.where(), "backends.grbl")
        self._axes_cfg: dict[str, Any] = self._cfg.axes
        self.opener: Callable[[str, int], serial.SerialBase] | None = ctx.overrides.get("opener")
        self.emulators: dict[str, Any] = {}
        self._links: dict[str, GrblLink] = {}  # port -> link

    def _start_emulator(self, name: str, url: DeviceUrl) -> GrblController:
        factory = link_factory("grbl", url)
        link: GrblLink = factory(self.ctx, name, url)
        self._links[url.target] = link
        self.emulators[name] = link.emulator
        timeout = _opt(url, "timeout")
        poll = _opt(url, "poll_hz") or (250.0 if link.simulated else 50.0)
        clock = self.ctx.clock.now if link.simulated else None
        pump = (lambda: None) if link.simulated else None
        ctl = GrblController(link.port, timeout=timeout, poll_hz=poll, name=f"grbl emulator/{name}",
                             clock=clock, pump=pump)
        link.bind(ctl)
        unlock = _opt(url, "unlock")
        ctl.open(home=_opt(url, "home"), unlock=True if unlock is None else unlock)
        link.start()
        return ctl

    def _controller(self, url: DeviceUrl) -> GrblController:
        port = url.target
        if not port:
            raise url.error("missing serial port: expected grbl:///dev/ttyUSB0 or grbl://socket://host:port")
        if port not in self.controllers:
            if port.startswith("emulator/"):
                ctl = self._start_emulator(port.partition("/")[2], url)
            else:
                ctl = GrblController(
                    port,
                    baud=_opt(url, "baud"),
                    timeout=_opt(url, "timeout"),
                    poll_hz=_opt(url, "poll_hz") or 50.0,
                    opener=self.opener,
                )
                ctl.open(home=_opt(url, "home"), unlock=bool(_opt(url, "unlock")))
            self.controllers[port] = ctl
            self._outputs[port] = []
        return self.controllers[port]

    def _spec(self, role_axis: str, letter: str, sign: float, url: DeviceUrl, units: str) -> AxisSpec:
        cfg = self._axes_cfg.get(role_axis)
        link = self._links.get(url.target)
        if cfg is None and link is not None and letter in link.machine_limits:
            # a link's machine (an emulator on the simulated world): its travel and origin
            offset = sign * link.origins.get(letter, 0.0)
            lo, hi = sorted(sign * m + offset for m in link.machine_limits[letter])
            return AxisSpec(letter, sign, offset=offset, limits=(lo, hi), units=units)
        if cfg is None:
            return AxisSpec(letter, sign, units=units)
        limits = cfg.limits
        if limits is not None and limits[0] >= limits[1]:
            raise ConfigError(f"'limits' of {role_axis} must be [min, max] with min < max", cfg.where("limits"))
        return AxisSpec(
            letter, sign,
            offset=cfg.offset,
            max_speed=cfg.max_speed,
            limits=(limits[0], limits[1]) if limits is not None else None,
            units=units,
        )

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open ``robot``, ``wrist``, ``platform``, ``gripper`` or a light on a GRBL controller."""
        if role in ("robot", "wrist"):
            wanted = ("x", "y", "z") if role == "robot" else ("x", "z")
            mapping = _parse_map(url, _opt(url, "map") or ",".join(f"{k}:{k.upper()}" for k in wanted), wanted)
            ctl = self._controller(url)
            axes = {k: GrblAxis(ctl, f"{role}.{k}", self._spec(f"{role}.{k}", ltr, sg, url, "mm"))
                    for k, (ltr, sg) in mapping.items()}
            device: Device = GrblRobot(role, axes) if role == "robot" else GrblWrist(role, axes)
            link = self._links.get(url.target)
            if link is not None and link.truth is not None and link.machine_limits:
                # Behind a link to a simulated machine: where the run report's oracle
                # (pinsert.hal.sim.oracle.oracle_for) finds the truth. Skills never look here.
                device._world = link.truth  # type: ignore[attr-defined]
            return device
        if role == "platform":
            letter = _opt(url, "axis").upper()
            sign = -1.0 if letter.startswith("-") else 1.0
            letter = letter.lstrip("+-")
            if letter not in LETTERS or len(letter) != 1:
                raise url.error(f"option 'axis' must be a GRBL axis letter {LETTERS}, got '{letter}'")
            beams = _opt(url, "beams").upper().split(",")
            if len(beams) != 2 or beams[0] == beams[1] or any(len(b) != 1 or b not in "XYZPDHRS" for b in beams):
                raise url.error("option 'beams' must be two different input-pin letters of the status report, "
                                f"e.g. {DEFAULT_BEAMS}")
            radius = _opt(url, "radius")
            ctl = self._controller(url)
            for pin in beams:
                why = beam_pin_problem(pin, ctl)
                if why:
                    raise url.error(f"a beam cannot be on input '{pin}' ({why})")
            axis = GrblAxis(ctl, "platform.axis", self._spec("platform", letter, sign, url, "deg"))
            return GrblPlatform(role, axis, (beams[0], beams[1]), radius)
        if role in ("gripper", "front_light", "back_light"):
            kind = _opt(url, "output") or ("flood" if role == "gripper" else "spindle")
            ctl = self._controller(url)
            if kind == "mist" and "M" not in ctl.build_options:
                raise url.error(f"output mist (M7) is not in this controller's build: [OPT:{ctl.options}] has no 'M' "
                                f"(ENABLE_M7 is off in a default GRBL 1.1h; M7 is error:20): use spindle or flood")
            peers = self._outputs[url.target]
            if any(p.kind == kind for p in peers):
                raise url.error(f"output '{kind}' of {url.target} is already used by another device")
            owner = _Owner(role)
            ctl.register(owner)
            out = _Output(ctl, kind, owner)
            peers.append(out)
            if role == "gripper":
                return GrblGripper(role, out, peers, _opt(url, "settle"), _opt(url, "invert"))
            return GrblLight(role, out, peers)
        raise url.error(f"the grbl backend has no '{role}' device (it drives robot, wrist, platform, gripper, lights)")

    def close(self) -> None:
        """Close every controller, then the links (emulators) it started."""
        for ctl in self.controllers.values():
            ctl.close()
        self.controllers.clear()
        for link in self._links.values():
            link.close()
        self._links.clear()
        self.emulators.clear()
