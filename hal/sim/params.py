"""Every number of the simulated cell, read from ``backends: sim:`` of a cell config.

The defaults are the brief's table (``../shared/BRIEF.md``); ``configs/cells/sim.yaml``
documents each of them. Every mistake is a :class:`~pinsert.base.errors.ConfigError` with the
file, line and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.hal.interfaces import StationPoses, Vec3
from pinsert.hal.sim.optics import CONFIG_KEYS, CameraModel

__all__ = [
    "AxisParams",
    "CameraParams",
    "FixtureParams",
    "ForceParams",
    "GripperParams",
    "LedPinParams",
    "LightParams",
    "PinType",
    "SimParams",
    "parse_sim_params",
    "to_locdict",
]


@dataclass(frozen=True)
class AxisParams:
    """One axis: top speed (units/s), acceleration (units/s^2), soft limits, latencies (s)."""

    max_speed: float
    accel: float
    limits: tuple[float, float]
    command_latency: float = 0.004
    stop_latency: float = 0.004


@dataclass(frozen=True)
class GripperParams:
    """Pneumatic fingers: closing and opening times (s), pick-up radius around a station (mm)."""

    close_time: float = 0.05
    open_time: float = 0.05
    pick_radius: float = 1.5


@dataclass(frozen=True)
class FixtureParams:
    """How uncertain the connector's placement is, and how long loading takes."""

    position_error: float = 1.0
    """Half-range of the face centre's error in ``xw`` and ``zw``, mm."""
    rotation_error: float = 15.0
    """Half-range of the rotation about ``yw``, degrees."""
    height_error: float = 2.0
    """Half-range of the surface height error, mm."""
    load_time: float = 1.0
    """Seconds from ``load_connector`` to LOADED."""
    plate_depth: float = 12.0
    """How far below the nominal face the fixture plate is when no connector is loaded, mm."""


@dataclass(frozen=True)
class PinType:
    """A production pin type the feeder presents."""

    name: str
    finish: str
    diameter: float
    protrusion: tuple[float, float]


@dataclass(frozen=True)
class LedPinParams:
    """The LED pin: wider than the holes, fixed length, small grasp errors."""

    diameter: float = 1.5
    length: float = 20.0
    offset: float = 0.3
    angle: float = 2.0


@dataclass(frozen=True)
class ForceParams:
    """Fingertip force sensors and the contact model (N, mm, s)."""

    sample_rate: float = 1000.0
    noise: float = 0.05
    offset: float = 0.02
    timeout: float = 0.01
    history: float = 10.0
    detent_peak: tuple[float, float] = (3.0, 6.0)
    detent_drop: tuple[float, float] = (0.5, 0.7)
    drop_width: float = 0.15
    friction_at_detent: tuple[float, float] = (0.8, 1.5)
    rise_width: float = 0.6
    after_detent: float = 0.3
    hard_stop: float = 1.0
    hard_stiffness: float = 200.0
    face_stiffness: float = 20.0
    compliance: float = 0.05
    grasp_friction_limit: float = 12.0


@dataclass(frozen=True)
class CameraParams:
    """The fixed camera: its optics (the renderer's :class:`CameraModel`) and its timing."""

    model: CameraModel
    timeout: float = 0.1
    """``latest()`` raises DeviceTimeout when the newest frame arrived longer ago than this, s."""
    exposure: float = 1.0
    gain: float = 1.0

    @property
    def fps(self) -> float:
        """Frames per second."""
        return self.model.frame_rate


@dataclass(frozen=True)
class LightParams:
    """Front and back lights: initial state, level and the front light's direction."""

    front_on: bool = True
    front_level: float = 1.0
    front_elevation: float = 10.0
    front_azimuth: float = 0.0
    back_on: bool = False
    back_level: float = 1.0


@dataclass(frozen=True)
class SimParams:
    """Every number of the simulated world."""

    stations: StationPoses
    connectors_dir: Path
    robot: dict[str, AxisParams]
    wrist: dict[str, AxisParams]
    platform: AxisParams
    platform_radius: float
    gripper: GripperParams
    fixture: FixtureParams
    pin_types: dict[str, PinType]
    led_pin: LedPinParams
    force: ForceParams
    camera: CameraParams
    lights: LightParams
    feed_time: float = 0.2
    step: float = 0.001
    render: Any = None
    """The ``render`` section (a LocDict) for :class:`~pinsert.hal.sim.render.Renderer`."""
    faults: list[Any] = field(default_factory=list)
    """Raw fault entries (``LocDict``); :mod:`pinsert.hal.sim.faults` parses them."""


def to_locdict(value: Any, where: Location) -> Any:
    """Turn plain dicts/lists (CLI or test overrides) into LocDict/LocList at ``where``."""
    if isinstance(value, yamlio.LocDict | yamlio.LocList):
        return value
    if isinstance(value, dict):
        d = yamlio.LocDict()
        d.loc = where
        d.key_locs = {}
        d.value_locs = {}
        for k, v in value.items():
            d[str(k)] = to_locdict(v, where)
        return d
    if isinstance(value, list | tuple):
        lst = yamlio.LocList(to_locdict(v, where) for v in value)
        lst.loc = where
        lst.item_locs = [where] * len(lst)
        return lst
    return value


def merge(base: yamlio.LocDict, over: yamlio.LocDict) -> yamlio.LocDict:
    """Deep-merge ``over`` into a copy of ``base`` (mappings merge, other values replace)."""
    out = yamlio.LocDict(base)
    out.loc = base.loc
    out.key_locs = dict(base.key_locs)
    out.value_locs = dict(base.value_locs)
    for k, v in over.items():
        if isinstance(v, yamlio.LocDict) and isinstance(out.get(k), yamlio.LocDict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
        out.key_locs[k] = over.where(k, value=False)
        out.value_locs[k] = over.where(k)
    return out


def _section(d: yamlio.LocDict, key: str, allowed: list[str], what: str) -> yamlio.LocDict:
    if key not in d:
        empty = yamlio.LocDict()
        empty.loc = d.where()
        empty.key_locs = {}
        empty.value_locs = {}
        return empty
    sec = yamlio.get(d, key, yamlio.LocDict, what=what)
    yamlio.check_keys(sec, allowed, what)
    return sec


def _pos(d: yamlio.LocDict, key: str, default: float, what: str, *, zero_ok: bool = False) -> float:
    value = yamlio.get(d, key, float, default, what=f"{what}.{key}")
    if value < 0 or (value == 0 and not zero_ok):
        raise ConfigError(f"'{what}.{key}' must be {'>= 0' if zero_ok else '> 0'}, got {value}", d.where(key))
    return value


def _range(d: yamlio.LocDict, key: str, default: tuple[float, float], what: str) -> tuple[float, float]:
    lo, hi = yamlio.get_vector(d, key, 2, default)
    if lo > hi:
        raise ConfigError(f"'{what}.{key}' must be [low, high] with low <= high, got [{lo}, {hi}]", d.where(key))
    return (lo, hi)


_AXIS_KEYS = ["max_speed", "accel", "limits", "command_latency", "stop_latency"]


def _axis(d: yamlio.LocDict, key: str, default: AxisParams, what: str) -> AxisParams:
    sec = _section(d, key, _AXIS_KEYS, what)
    return AxisParams(
        max_speed=_pos(sec, "max_speed", default.max_speed, what),
        accel=_pos(sec, "accel", default.accel, what),
        limits=_range(sec, "limits", default.limits, what),
        command_latency=_pos(sec, "command_latency", default.command_latency, what, zero_ok=True),
        stop_latency=_pos(sec, "stop_latency", default.stop_latency, what, zero_ok=True),
    )


def _stations(config: yamlio.LocDict) -> StationPoses:
    st = yamlio.get(config, "stations", yamlio.LocDict)
    return StationPoses(
        fixture=Vec3(*yamlio.get_vector(st, "fixture", 3)),
        feeder=Vec3(*yamlio.get_vector(st, "feeder", 3)),
        led_rest=Vec3(*yamlio.get_vector(st, "led_rest", 3)),
        safe_height=yamlio.get(st, "safe_height", float),
    )


_TOP_KEYS = [
    "robot", "wrist", "platform", "gripper", "fixture", "pin_types", "led_pin", "force", "camera",
    "lights", "faults", "feed_time", "step", "render", "connectors_dir",
]


def parse_sim_params(
    config: yamlio.LocDict, options: yamlio.LocDict, path: Path, overrides: dict[str, Any] | None = None
) -> SimParams:
    """Read the simulated world's numbers.

    Args:
        config: The whole cell config (for ``stations:``).
        options: The ``backends.sim`` section.
        path: The cell config file (``connectors_dir`` is relative to it).
        overrides: Plain-dict overrides merged over ``options`` (CLI, trials, tests).

    Raises:
        ConfigError: with file:line for any unknown key or bad value.
    """
    d = options
    if overrides:
        d = merge(options, to_locdict(overrides, Location("<overrides>")))
    yamlio.check_keys(d, _TOP_KEYS, "backends.sim")

    robot_sec = _section(d, "robot", ["x", "y", "z"], "backends.sim.robot")
    gross = AxisParams(200.0, 2000.0, (-200.0, 200.0))
    robot = {
        "x": _axis(robot_sec, "x", gross, "backends.sim.robot.x"),
        "y": _axis(robot_sec, "y", AxisParams(50.0, 2000.0, (-50.0, 200.0)), "backends.sim.robot.y"),
        "z": _axis(robot_sec, "z", gross, "backends.sim.robot.z"),
    }
    wrist_sec = _section(d, "wrist", ["x", "z"], "backends.sim.wrist")
    lead = AxisParams(20.0, 500.0, (-30.0, 30.0))
    wrist = {
        "x": _axis(wrist_sec, "x", lead, "backends.sim.wrist.x"),
        "z": _axis(wrist_sec, "z", lead, "backends.sim.wrist.z"),
    }
    plat_sec = _section(d, "platform", [*_AXIS_KEYS, "radius"], "backends.sim.platform")
    platform = _axis_without(plat_sec, "backends.sim.platform")
    radius = _pos(plat_sec, "radius", 8.0, "backends.sim.platform")

    g = _section(d, "gripper", ["close_time", "open_time", "pick_radius"], "backends.sim.gripper")
    gripper = GripperParams(
        close_time=_pos(g, "close_time", 0.05, "backends.sim.gripper", zero_ok=True),
        open_time=_pos(g, "open_time", 0.05, "backends.sim.gripper", zero_ok=True),
        pick_radius=_pos(g, "pick_radius", 1.5, "backends.sim.gripper"),
    )
    f = _section(
        d, "fixture", ["position_error", "rotation_error", "height_error", "load_time", "plate_depth"],
        "backends.sim.fixture",
    )
    fixture = FixtureParams(
        position_error=_pos(f, "position_error", 1.0, "backends.sim.fixture", zero_ok=True),
        rotation_error=_pos(f, "rotation_error", 15.0, "backends.sim.fixture", zero_ok=True),
        height_error=_pos(f, "height_error", 2.0, "backends.sim.fixture", zero_ok=True),
        load_time=_pos(f, "load_time", 1.0, "backends.sim.fixture", zero_ok=True),
        plate_depth=_pos(f, "plate_depth", 12.0, "backends.sim.fixture"),
    )
    default_range = (10.0, 40.0)
    pin_types: dict[str, PinType] = {}
    if "pin_types" in d:
        pts = yamlio.get(d, "pin_types", yamlio.LocDict, what="backends.sim.pin_types")
        for name in pts:
            what = f"backends.sim.pin_types.{name}"
            pt = yamlio.get(pts, name, yamlio.LocDict, what=what)
            yamlio.check_keys(pt, ["finish", "diameter", "protrusion"], what)
            finish = yamlio.get(pt, "finish", str, "silver", what=f"{what}.finish")
            if finish not in ("silver", "gold"):
                raise ConfigError(f"'{what}.finish' must be 'silver' or 'gold', got '{finish}'", pt.where("finish"))
            prot = _range(pt, "protrusion", default_range, what)
            if prot[0] <= 0:
                raise ConfigError(
                    f"'{what}.protrusion' must be positive lengths, got {list(prot)}", pt.where("protrusion")
                )
            pin_types[name] = PinType(name, finish, _pos(pt, "diameter", 0.64, what), prot)
    else:
        pin_types = {
            "silver_064": PinType("silver_064", "silver", 0.64, default_range),
            "gold_064": PinType("gold_064", "gold", 0.64, default_range),
        }
    led = _section(d, "led_pin", ["diameter", "length", "offset", "angle"], "backends.sim.led_pin")
    led_pin = LedPinParams(
        diameter=_pos(led, "diameter", 1.5, "backends.sim.led_pin"),
        length=_pos(led, "length", 20.0, "backends.sim.led_pin"),
        offset=_pos(led, "offset", 0.3, "backends.sim.led_pin", zero_ok=True),
        angle=_pos(led, "angle", 2.0, "backends.sim.led_pin", zero_ok=True),
    )
    fo = _section(d, "force", list(ForceParams.__dataclass_fields__), "backends.sim.force")
    fd = ForceParams()
    w = "backends.sim.force"
    force = ForceParams(
        sample_rate=_pos(fo, "sample_rate", fd.sample_rate, w),
        noise=_pos(fo, "noise", fd.noise, w, zero_ok=True),
        offset=_pos(fo, "offset", fd.offset, w, zero_ok=True),
        timeout=_pos(fo, "timeout", fd.timeout, w),
        history=_pos(fo, "history", fd.history, w),
        detent_peak=_range(fo, "detent_peak", fd.detent_peak, w),
        detent_drop=_range(fo, "detent_drop", fd.detent_drop, w),
        drop_width=_pos(fo, "drop_width", fd.drop_width, w),
        friction_at_detent=_range(fo, "friction_at_detent", fd.friction_at_detent, w),
        rise_width=_pos(fo, "rise_width", fd.rise_width, w),
        after_detent=_pos(fo, "after_detent", fd.after_detent, w, zero_ok=True),
        hard_stop=_pos(fo, "hard_stop", fd.hard_stop, w),
        hard_stiffness=_pos(fo, "hard_stiffness", fd.hard_stiffness, w),
        face_stiffness=_pos(fo, "face_stiffness", fd.face_stiffness, w),
        compliance=_pos(fo, "compliance", fd.compliance, w, zero_ok=True),
        grasp_friction_limit=_pos(fo, "grasp_friction_limit", fd.grasp_friction_limit, w),
    )
    if not (force.detent_drop[0] >= 0.0 and force.detent_drop[1] < 1.0):
        raise ConfigError(
            f"'{w}.detent_drop' must lie in [0, 1), got {list(force.detent_drop)}", fo.where("detent_drop")
        )
    if force.friction_at_detent[1] >= force.detent_peak[0]:
        raise ConfigError(
            f"'{w}.friction_at_detent' must stay below the detent peak {list(force.detent_peak)}",
            fo.where("friction_at_detent"),
        )
    own = ["timeout", "exposure", "gain"]
    ca = _section(d, "camera", [*CONFIG_KEYS, *own], "backends.sim.camera")
    w = "backends.sim.camera"
    optics = yamlio.LocDict({k: v for k, v in ca.items() if k not in own})
    optics.loc = ca.loc
    optics.key_locs = {k: v for k, v in ca.key_locs.items() if k not in own}
    optics.value_locs = {k: v for k, v in ca.value_locs.items() if k not in own}
    stations = _stations(config)
    if "target" not in optics:
        optics["target"] = to_locdict(list(stations.fixture.as_tuple()), ca.where())
    camera = CameraParams(
        model=CameraModel.from_config(optics),
        timeout=_pos(ca, "timeout", 0.1, w),
        exposure=_pos(ca, "exposure", 1.0, w),
        gain=_pos(ca, "gain", 1.0, w),
    )
    li = _section(d, "lights", ["front", "back"], "backends.sim.lights")
    fr = _section(li, "front", ["lit", "level", "elevation", "azimuth"], "backends.sim.lights.front")
    bk = _section(li, "back", ["lit", "level"], "backends.sim.lights.back")
    lights = LightParams(
        front_on=yamlio.get(fr, "lit", bool, True, what="backends.sim.lights.front.lit"),
        front_level=_level(fr, "backends.sim.lights.front"),
        front_elevation=yamlio.get(fr, "elevation", float, 10.0, what="backends.sim.lights.front.elevation"),
        front_azimuth=yamlio.get(fr, "azimuth", float, 0.0, what="backends.sim.lights.front.azimuth"),
        back_on=yamlio.get(bk, "lit", bool, False, what="backends.sim.lights.back.lit"),
        back_level=_level(bk, "backends.sim.lights.back"),
    )
    cdir = yamlio.get(d, "connectors_dir", str, "../connectors", what="backends.sim.connectors_dir")
    connectors_dir = (path.parent / cdir).resolve()
    step = _pos(d, "step", 0.001, "backends.sim")
    if step > 0.01:
        raise ConfigError(f"'backends.sim.step' must be at most 0.01 s, got {step}", d.where("step"))
    faults = list(yamlio.get(d, "faults", list, [], what="backends.sim.faults"))
    render = yamlio.get(d, "render", yamlio.LocDict, None, what="backends.sim.render")
    if render is None:
        render = to_locdict({}, d.where())
    return SimParams(
        stations=stations,
        connectors_dir=connectors_dir,
        robot=robot,
        wrist=wrist,
        platform=platform,
        platform_radius=radius,
        gripper=gripper,
        fixture=fixture,
        pin_types=pin_types,
        led_pin=led_pin,
        force=force,
        camera=camera,
        lights=lights,
        feed_time=_pos(d, "feed_time", 0.2, "backends.sim", zero_ok=True),
        step=step,
        render=render,
        faults=faults,
    )


def _axis_without(sec: yamlio.LocDict, what: str) -> AxisParams:
    default = AxisParams(180.0, 3600.0, (-720.0, 720.0))
    return AxisParams(
        max_speed=_pos(sec, "max_speed", default.max_speed, what),
        accel=_pos(sec, "accel", default.accel, what),
        limits=_range(sec, "limits", default.limits, what),
        command_latency=_pos(sec, "command_latency", default.command_latency, what, zero_ok=True),
        stop_latency=_pos(sec, "stop_latency", default.stop_latency, what, zero_ok=True),
    )


def _level(d: yamlio.LocDict, what: str) -> float:
    value = yamlio.get(d, "level", float, 1.0, what=f"{what}.level")
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"'{what}.level' must be in [0, 1], got {value}", d.where("level"))
    return value
