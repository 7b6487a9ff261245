"""Open a cell from its configuration file: one URL-like string per device.

A cell config (``configs/cells/*.yaml``) names each device's backend with one string, in the
manner of pyserial URLs and python-can interfaces::

    spec: 1
    name: sim
    clock: sim                  # sim | wall
    tick_hz: 1000               # how often the runner ticks the tree
    options: {force_limit_n: 10.0}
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
"""

from __future__ import annotations

import abc
import logging
import urllib.parse
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.clock import SimClock, WallClock
from pinsert.base.errors import ConfigError, HalError, Location
from pinsert.base.registry import Registry, RegistryError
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
            return convert(text)
        except ValueError:
            raise self.error(f"option '{name}' must be {convert.__name__}, got '{text}'") from None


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


def _stations(d: yamlio.LocDict) -> StationPoses:
    yamlio.check_keys(d, ["fixture", "feeder", "led_rest", "safe_height"], "stations")
    return StationPoses(
        fixture=Vec3(*yamlio.get_vector(d, "fixture", 3)),
        feeder=Vec3(*yamlio.get_vector(d, "feeder", 3)),
        led_rest=Vec3(*yamlio.get_vector(d, "led_rest", 3)),
        safe_height=yamlio.get(d, "safe_height", float),
    )


def read_cell_config(path: str | Path) -> yamlio.LocDict:
    """Read and check the top level of a cell config (devices are checked when opened)."""
    p = Path(path)
    d = yamlio.load_mapping(p)
    yamlio.check_keys(
        d, ["spec", "name", "description", "clock", "tick_hz", "options", "stations", "devices", "backends"],
        "a cell config",
    )
    spec = yamlio.get(d, "spec", int)
    if spec != SPEC:
        raise ConfigError(f"unsupported cell spec {spec}; this pinsert reads spec {SPEC}", d.where("spec"))
    clock = yamlio.get(d, "clock", str, "wall")
    if clock not in ("sim", "wall"):
        raise ConfigError(f"'clock' must be 'sim' or 'wall', got '{clock}'", d.where("clock"))
    tick = yamlio.get(d, "tick_hz", float, 1000.0)
    if tick <= 0:
        raise ConfigError(f"'tick_hz' must be > 0, got {tick}", d.where("tick_hz"))
    devices = yamlio.get(d, "devices", yamlio.LocDict)
    for role in devices:
        if role not in ROLES:
            raise ConfigError(
                f"unknown device role '{role}'{yamlio.did_you_mean(role, ROLES)}; "
                f"a cell has: {', '.join(ROLES)}",
                devices.where(role, value=False),
            )
    missing = [r for r in ROLES if r not in devices]
    if missing:
        raise ConfigError(f"missing device(s): {', '.join(missing)}", devices.where())
    for role in ROLES:
        yamlio.get(devices, role, str, what=f"devices.{role}")
    _stations(yamlio.get(d, "stations", yamlio.LocDict))
    return d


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
    d = read_cell_config(p)
    clock: Any = SimClock() if yamlio.get(d, "clock", str, "wall") == "sim" else WallClock()
    devices_cfg: yamlio.LocDict = d["devices"]
    backends_cfg = yamlio.get(d, "backends", yamlio.LocDict, _empty(p))
    overrides = dict(overrides or {})

    backends: dict[str, Backend] = {}
    opened: list[Device] = []
    result: dict[str, Device] = {}

    def fail_cleanly() -> None:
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

    try:
        for role, expected in ROLES.items():
            raw = devices_cfg[role]
            url = parse_device_url(raw, devices_cfg.where(role))
            if url.scheme not in backends:
                try:
                    cls = BACKENDS.get(url.scheme)
                except RegistryError as exc:
                    raise ConfigError(
                        f"{exc}; known schemes: {', '.join(BACKENDS.names())}", url.location
                    ) from None
                section = backends_cfg.get(url.scheme)
                if section is None:
                    section = _empty(p)
                elif not isinstance(section, yamlio.LocDict):
                    raise ConfigError(f"'backends.{url.scheme}' must be a mapping", backends_cfg.where(url.scheme))
                ctx = OpenContext(p, d, clock, seed, section, dict(overrides.get(url.scheme, {})), backends, overrides)
                backends[url.scheme] = cls(ctx)
            device = backends[url.scheme].open(role, url)
            opened.append(device)
            if role == "wrist":
                ok = hasattr(device, "x") and hasattr(device, "z")
            else:
                ok = isinstance(device, expected)
            if not ok:
                raise ConfigError(
                    f"'{url.raw}' opened a {type(device).__name__}, which is not a {expected.__name__} "
                    f"(the '{role}' role needs one)",
                    url.location,
                )
            result[role] = device
    except (ConfigError, HalError):
        fail_cleanly()
        raise
    except BaseException:
        fail_cleanly()
        raise

    stations_poses = _stations(d["stations"])
    options = dict(yamlio.get(d, "options", yamlio.LocDict, _empty(p)))
    options.setdefault("tick_hz", yamlio.get(d, "tick_hz", float, 1000.0))
    options.setdefault("stations", stations_poses)
    cell = Cell(
        name=yamlio.get(d, "name", str, p.stem),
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


class _BackendCloser(Device):
    """Adapts a backend to the device list so the cell closes it after its devices."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.name = f"backend {type(backend).__name__}"

    def close(self) -> None:
        self.backend.close()
