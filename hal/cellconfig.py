"""Open a cell from its configuration file: one URL-like string per device.

A cell config (``configs/cells/*.yaml``) names each device's backend with one string, in the
manner of pyserial URLs and python-can interfaces::

    spec: 1
    name: sim
    clock: sim                  # sim | wall
    tick_hz: 1000               # how often the runner ticks the tree
    safety: {force_limit_n: 10.0, sensor_range_n: 20.0, hardware_rating_n: 25.0}
    options: {led_protrusion_mm: 20.0}   # free-form settings the skills read
    stations: {fixture: [0, 0, 0], feeder: [60, 40, -40], led_rest: [-60, 40, -40], safe_height: 60}
    devices:
      robot: sim://robot
      camera: sim://camera
      force1: canforce://virtual/pinsert?sensor=1
      ...
    backends:                   # per-scheme options, e.g. the simulated world
      sim: {...}

The scheme picks a backend from :data:`BACKENDS` (built-ins, plus the ``pinsert.hal`` entry
point group). A backend class is instantiated once per cell (so it can share one simulated
world, or one serial port, among several devices) and asked to open each device that names
its scheme. Opening fails cleanly: devices already opened are closed, and the error names
the file, line and what was expected.

Every key of a cell file is declared once in :data:`CELL` (:mod:`pinsert.base.schema`): its
type, default, unit, bounds and meaning; ``docs/formats.md`` is generated from it. The
``safety:`` section (:data:`SAFETY`) holds the limits no configuration may go past: a force
limit above the sensors' range or the hardware's rating, a non-finite number, or a tick rate
too slow for the watchdog, is refused before any device opens.
"""

from __future__ import annotations

import abc
import logging
import math
import urllib.parse
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.clock import SimClock, WallClock
from pinsert.base.errors import ConfigError, Location
from pinsert.base.registry import Registry, RegistryError
from pinsert.base.schema import OPTIONAL, REQUIRED, Integer, Number, Raw, Schema, Section, String, Values, Vector
from pinsert.hal.interfaces import (
    Camera,
    Cell,
    Device,
    ForceSensor,
    Gripper,
    Light,
    Platform,
    Robot,
    StationPoses,
    Stations,
    Vec3,
)

log = logging.getLogger(__name__)

SPEC = 1

ROLES: dict[str, type[Device]] = {
    "robot": Robot,
    "wrist": Device,  # Wrist; checked by attribute below to allow driver-composed wrists
    "platform": Platform,
    "gripper": Gripper,
    "force1": ForceSensor,
    "force2": ForceSensor,
    "front_light": Light,
    "back_light": Light,
    "camera": Camera,
    "stations": Stations,
}
"""Every device a cell must have, with the interface it must implement."""


@dataclass(frozen=True)
class DeviceUrl:
    """A parsed device string such as ``grbl:///dev/ttyUSB0?baud=115200``.

    Attributes:
        raw: The string as written.
        scheme: ``sim``, ``mock``, ``grbl``, ...
        target: Everything between ``scheme://`` and ``?`` (host and path).
        query: The options after ``?`` (last value wins).
        location: Where the string stands in the config file.
    """

    raw: str
    scheme: str
    target: str
    query: Mapping[str, str]
    location: Location

    def error(self, message: str) -> ConfigError:
        """A ConfigError about this device string, at its location."""
        return ConfigError(f"{message} (in '{self.raw}')", self.location)

    def option(self, name: str, convert: type = str, default: Any = ...) -> Any:
        """Read a query option, converted; a bad or missing value is a ConfigError here."""
        if name not in self.query:
            if default is ...:
                raise self.error(f"missing option '{name}'")
            return default
        text = self.query[name]
        try:
            if convert is bool:
                if text.lower() in ("1", "true", "yes", "on"):
                    return True
                if text.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(text)
            value = convert(text)
        except ValueError:
            raise self.error(f"option '{name}' must be {convert.__name__}, got '{text}'") from None
        if convert is float and not math.isfinite(value):
            raise self.error(f"option '{name}' must be a finite number, got '{text}'")
        return value

    def number(self, name: str, field: Number) -> Any:
        """Read a numeric query option through its declaration (finite, within its bounds).

        ``url.number("timeout", Number(1.0, gt=0, max=60, unit="s"))``; an absent option
        gives the declared default.
        """
        try:
            if name not in self.query:
                return field.absent(self.location, name)
            return field.parse_text(self.query[name], self.location, name)
        except ConfigError as exc:
            raise self.error(f"option {exc.message}") from None


def parse_device_url(raw: str, location: Location) -> DeviceUrl:
    """Parse ``scheme://target?opt=value&...``; a malformed string is a ConfigError."""
    if "://" not in raw:
        raise ConfigError(
            f"device '{raw}' must have the form SCHEME://TARGET[?OPTION=VALUE&...], "
            f"for example sim://camera or grbl:///dev/ttyUSB0?baud=115200",
            location,
        )
    scheme, _, rest = raw.partition("://")
    target, _, query = rest.partition("?")
    if not scheme or not scheme.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"device '{raw}' has a malformed scheme '{scheme}'", location)
    try:
        pairs = urllib.parse.parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise ConfigError(f"device '{raw}' has malformed options '{query}' (expected a=1&b=2)", location) from None
    return DeviceUrl(raw, scheme.lower(), urllib.parse.unquote(target), dict(pairs), location)


@dataclass
class OpenContext:
    """What a backend gets to open its devices with.

    Attributes:
        path: The cell config file.
        config: The whole cell config (with locations).
        clock: The cell's clock (a :class:`SimClock` when ``clock: sim``).
        seed: The run's seed (simulated backends draw all randomness from it).
        options: The ``backends.<scheme>`` section for this backend (empty mapping if absent).
        overrides: Extra options given by the caller (CLI, trials), per scheme.
        backends: The cell's backends by scheme (shared, live).
        all_overrides: Every scheme's overrides.
    """

    path: Path
    config: yamlio.LocDict
    clock: Any
    seed: int
    options: yamlio.LocDict
    overrides: dict[str, Any] = field(default_factory=dict)
    backends: dict[str, Backend] = field(default_factory=dict)
    """The cell's backends by scheme, as they are made (live: a backend may look up, or make
    and add, another one, e.g. the GRBL emulators bind to the ``sim`` backend's world)."""
    all_overrides: dict[str, Any] = field(default_factory=dict)
    """Every scheme's overrides (for a backend that makes another scheme's backend)."""

    def timeout_option(self, url: DeviceUrl, default: float, name: str = "timeout") -> float:
        """A communication timeout from ``url``'s options, through its declaration.

        Finite, > 0 and at most the cell's ``safety.max_device_timeout_s``; a ConfigError at
        the device string otherwise. ``ctx.timeout_option(url, 1.0)`` in a backend's ``open``.
        """
        limit = cell_safety(self.config).max_device_timeout_s
        return float(url.number(name, Number(default, gt=0.0, max=limit, unit="s")))


class Backend(abc.ABC):
    """A device backend for one scheme, instantiated once per cell."""

    def __init__(self, ctx: OpenContext) -> None:
        self.ctx = ctx

    @abc.abstractmethod
    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open the device for ``role`` (``robot``, ``camera``, ...) named by ``url``.

        Raises:
            ConfigError: the string or its options are wrong (use ``url.error(...)``).
            HalError: the device is missing or does not answer.
        """

    def close(self) -> None:  # noqa: B027 - optional
        """Release what the backend shares among its devices (after the devices closed)."""


BACKENDS: Registry[type[Backend]] = Registry("HAL backend", group="pinsert.hal")
for _scheme, _target in {
    "sim": "pinsert.hal.sim.backend:SimBackend",
    "mock": "pinsert.hal.mock.backend:MockBackend",
    "grbl": "pinsert.hal.drivers.grbl:GrblBackend",
    "canforce": "pinsert.hal.drivers.canforce:CanForceBackend",
    "cv": "pinsert.hal.drivers.cvcamera:CvCameraBackend",
}.items():
    BACKENDS.add(_scheme, _target)


def _empty(path: Path) -> yamlio.LocDict:
    d = yamlio.LocDict()
    d.loc = Location(str(path))
    d.key_locs = {}
    d.value_locs = {}
    return d


FORCE_LIMIT_CEILING_N = 100.0
"""No cell's force limit may exceed this, whatever its sensors and hardware (N)."""


def _check_safety(v: Values) -> None:
    for key, what in (("sensor_range_n", "the force sensors' range"), ("hardware_rating_n", "the hardware's rating")):
        if v.force_limit_n > v[key]:
            raise ConfigError(
                f"'safety.force_limit_n' {v.force_limit_n:g} N is above {what} "
                f"('safety.{key}': {v[key]:g} N)",
                v.where("force_limit_n"),
            )


SAFETY = Section(
    {
        "force_limit_n": Number(10.0, gt=0.0, max=FORCE_LIMIT_CEILING_N, unit="N",
                                doc="the force the cell must never exceed; the force watchdog stops all motion at "
                                    "trip_fraction of it, and the skills stop well below it"),
        "sensor_range_n": Number(20.0, gt=0.0, max=1000.0, unit="N",
                                 doc="the fingertip force sensors' range (both gauges together): "
                                     "force_limit_n may not exceed it"),
        "hardware_rating_n": Number(25.0, gt=0.0, max=1000.0, unit="N",
                                    doc="the most force the cell's hardware (fingers, platform, fixture) is rated "
                                        "for: force_limit_n may not exceed it"),
        "trip_fraction": Number(0.85, gt=0.0, max=1.0,
                                doc="the watchdog trips at this fraction of force_limit_n (room for the stop latency)"),
        "min_watchdog_hz": Number(100.0, gt=0.0, max=100000.0, unit="Hz",
                                  doc="the force watchdog runs once per tick: tick_hz may not be lower"),
        "max_device_timeout_s": Number(1.0, gt=0.0, max=60.0, unit="s",
                                       doc="no device's communication timeout may be longer (the simulated force "
                                           "sensors' and camera's timeouts are checked against it)"),
        "surface_speed_mm_s": Number(30.0, gt=0.0, max=100.0, unit="mm/s",
                                     doc="a ceiling on every approach toward a surface within surface_zone_mm of "
                                         "it; the skills go no faster than the lower of this and the speed from "
                                         "which the cell can stop before force_limit_n (contact_stiffness_n_per_mm, "
                                         "stop_latency_s, stop_decel_mm_s2)"),
        "surface_zone_mm": Number(5.0, min=0.0, max=100.0, unit="mm",
                                  doc="how near a surface surface_speed_mm_s applies"),
        "contact_stiffness_n_per_mm": Number(25.0, gt=0.0, max=10000.0, unit="N/mm",
                                             doc="a bound of the contact's stiffness (the stiffest surface a pin "
                                                 "may meet): the force gained per mm of travel after contact"),
        "stop_latency_s": Number(0.005, gt=0.0, max=1.0, unit="s",
                                 doc="a bound of the time from a stop command to the axis decelerating"),
        "stop_decel_mm_s2": Number(2000.0, gt=0.0, max=1e6, unit="mm/s^2",
                                   doc="a bound (the lowest) of the axes' braking deceleration"),
    },
    doc="limits no configuration may go past",
    check=_check_safety,
)
"""The cell's safety parameters, with bounds that a configuration cannot go past."""

STATIONS = Section(
    {
        "fixture": Vector(3, unit="mm", doc="nominal connector face centre"),
        "feeder": Vector(3, unit="mm", doc="where the fingers close to pick a production pin"),
        "led_rest": Vector(3, unit="mm", doc="where the LED pin rests"),
        "safe_height": Number(min=-1e4, max=1e4, unit="mm", doc="travel height for gross moves"),
    },
    doc="the cell's taught robot positions (robot = world coordinates)",
    default=REQUIRED,
)
"""The ``stations:`` section."""


def station_poses(v: Values) -> StationPoses:
    """The :class:`StationPoses` of a ``stations:`` section read through :data:`STATIONS`."""
    return StationPoses(
        fixture=Vec3(*v.fixture), feeder=Vec3(*v.feeder), led_rest=Vec3(*v.led_rest), safe_height=v.safe_height
    )


def _check_cell(v: Values) -> None:
    if v.spec != SPEC:
        raise ConfigError(f"unsupported cell spec {v.spec}; this pinsert reads spec {SPEC}", v.where("spec"))
    for key in ("force_limit_n", "contact_stiffness_n_per_mm", "stop_latency_s", "stop_decel_mm_s2"):
        if key in v.options:  # options are free-form: a value left there would be ignored, silently
            raise ConfigError(
                f"'options.{key}' is now 'safety.{key}' (the safety section, with its bounds)",
                v.options.where(key),
            )
    if v.tick_hz < v.safety.min_watchdog_hz:
        raise ConfigError(
            f"'tick_hz' must be at least 'safety.min_watchdog_hz' ({v.safety.min_watchdog_hz:g} Hz): the force "
            f"watchdog runs once per tick, got {v.tick_hz:g}",
            v.where("tick_hz"),
        )


CELL = Schema(
    "cell",
    Section(
        {
            "spec": Integer(doc=f"the cell file format version ({SPEC})"),
            "name": String(OPTIONAL, doc="the cell's name (default: the file's stem)"),
            "description": String("", doc="one line about the cell"),
            "clock": String("wall", choices=("sim", "wall"), doc="simulated time (the runner advances it) or real"),
            "tick_hz": Number(1000.0, gt=0.0, max=100000.0, unit="Hz", doc="behaviour-tree ticks per second"),
            "safety": SAFETY,
            "options": Section({}, extra=Raw(OPTIONAL, doc="a value the skills read (numbers finite)"),
                               doc="free-form settings the skills read (cell.options)"),
            "stations": STATIONS,
            "devices": Section(
                {role: String(doc=f"the {role} device: SCHEME://TARGET[?OPTION=VALUE&...]") for role in ROLES},
                doc="one device string per role", default=REQUIRED,
            ),
            "backends": Section({}, extra=Raw(OPTIONAL, kinds=(yamlio.LocDict,), type_name="a mapping",
                                              doc="a backend's options, read by that backend"),
                                doc="options per device scheme (e.g. sim: the simulated world)"),
        },
        title="a cell config",
        check=_check_cell,
    ),
    doc="A cell (``configs/cells/*.yaml``): its clock, tick rate, safety limits, stations and one device string "
        "per role.",
)
"""The cell file format."""


def read_cell_config(path: str | Path) -> yamlio.LocDict:
    """Read and check a cell config (every key through :data:`CELL`; devices are opened later)."""
    d = yamlio.load_mapping(Path(path))
    CELL.read(d)
    return d


def cell_safety(config: yamlio.LocDict) -> Values:
    """The ``safety:`` section of a cell config (all defaults when it has none), checked."""
    safety = config.get("safety")
    if safety is None:
        return SAFETY.absent(config.where(), "safety")
    return SAFETY.read(safety, config.where("safety"), "safety")


def cell_values(config: yamlio.LocDict) -> Values:
    """A cell config's values (checked, defaults filled in) through :data:`CELL`."""
    return CELL.read(config)


def open_cell(
    path: str | Path,
    *,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
) -> Cell:
    """Open every device of the cell described by ``path``.

    Args:
        path: The cell config file.
        seed: Seed for everything random in simulated backends.
        overrides: Per-scheme option overrides, e.g. ``{"sim": {"faults": [...]}}``.

    Returns:
        The :class:`Cell`, a context manager that closes every device.

    Raises:
        ConfigError: the file is wrong (file:line:col and what was expected).
        HalError: a device is missing or does not answer; devices opened so far are closed.
    """
    p = Path(path)
    d = yamlio.load_mapping(p)
    values = CELL.read(d)
    clock: Any = SimClock() if values.clock == "sim" else WallClock()
    devices_cfg: yamlio.LocDict = d["devices"]
    backends_cfg = yamlio.get(d, "backends", yamlio.LocDict, _empty(p))
    overrides = dict(overrides or {})

    backends: dict[str, Backend] = {}
    opened: list[Device] = []
    result: dict[str, Device] = {}

    def backend_for(url: DeviceUrl) -> Backend:
        if url.scheme not in backends:
            try:
                cls = BACKENDS.get(url.scheme)
            except RegistryError as exc:
                raise ConfigError(f"{exc}; known schemes: {', '.join(BACKENDS.names())}", url.location) from None
            section = backends_cfg.get(url.scheme)
            if section is None:
                section = _empty(p)
            ctx = OpenContext(p, d, clock, seed, section, dict(overrides.get(url.scheme, {})), backends, overrides)
            backends[url.scheme] = cls(ctx)
        return backends[url.scheme]

    try:
        for role, expected in ROLES.items():
            url = parse_device_url(devices_cfg[role], devices_cfg.where(role))
            device = backend_for(url).open(role, url)
            opened.append(device)
            _check_role(role, expected, device, url)
            result[role] = device
    except BaseException:
        _close_quietly(opened, backends)
        raise

    options = dict(values.options)
    options["tick_hz"] = values.tick_hz
    options["stations"] = station_poses(values.stations)
    options["safety"] = values.safety
    options["force_limit_n"] = values.safety.force_limit_n  # what the skills read
    cell = Cell(
        name=values.name or p.stem,
        clock=clock,
        robot=result["robot"],  # type: ignore[arg-type]
        wrist=result["wrist"],  # type: ignore[arg-type]
        platform=result["platform"],  # type: ignore[arg-type]
        gripper=result["gripper"],  # type: ignore[arg-type]
        forces=(result["force1"], result["force2"]),  # type: ignore[arg-type]
        front_light=result["front_light"],  # type: ignore[arg-type]
        back_light=result["back_light"],  # type: ignore[arg-type]
        camera=result["camera"],  # type: ignore[arg-type]
        stations=result["stations"],  # type: ignore[arg-type]
        options=options,
    )
    # Closed in reverse: every device first, then the backends they share.
    cell._closers = [*(_BackendCloser(b) for b in backends.values()), *opened]
    return cell


def _check_role(role: str, expected: type[Device], device: Device, url: DeviceUrl) -> None:
    """Refuse a device that does not implement its role's interface."""
    ok = hasattr(device, "x") and hasattr(device, "z") if role == "wrist" else isinstance(device, expected)
    if not ok:
        raise ConfigError(
            f"'{url.raw}' opened a {type(device).__name__}, which is not a {expected.__name__} "
            f"(the '{role}' role needs one)",
            url.location,
        )


def _close_quietly(opened: list[Device], backends: dict[str, Backend]) -> None:
    """Close what a failed open had opened (devices in reverse, then the backends), logging failures."""
    for dev in reversed(opened):
        try:
            dev.close()
        except Exception:
            log.exception("closing %s after a failed open", getattr(dev, "name", dev))
    for backend in backends.values():
        try:
            backend.close()
        except Exception:
            log.exception("closing backend after a failed open")


class _BackendCloser(Device):
    """Adapts a backend to the device list so the cell closes it after its devices."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.name = f"backend {type(backend).__name__}"

    def close(self) -> None:
        self.backend.close()
