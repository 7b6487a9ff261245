"""Every number of the simulated cell, read from ``backends: sim:`` of a cell config.

:data:`SIM` declares each of them once (type, default, unit, bounds, meaning;
:mod:`pinsert.base.schema`): the defaults are the brief's table (``../shared/BRIEF.md``),
``docs/formats.md`` lists them (generated from :data:`SIM`) and ``configs/cells/sim.yaml``
writes each out. Every mistake is a :class:`~pinsert.base.errors.ConfigError` with the file,
line and what was expected; every number must be finite.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import (
    OPTIONAL,
    Boolean,
    ListOf,
    MapOf,
    Number,
    Raw,
    Schema,
    Section,
    String,
    Values,
    Vector,
)
from pinsert.hal.cellconfig import STATIONS, cell_safety, station_poses
from pinsert.hal.interfaces import StationPoses
from pinsert.hal.sim.faults import FAULT
from pinsert.hal.sim.optics import CameraModel

__all__ = [
    "SIM",
    "AxisParams",
    "BentPinParams",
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

to_locdict = yamlio.to_locdict


@dataclass(frozen=True)
class AxisParams:
    """One axis: top speed (units/s), acceleration (units/s^2), soft limits, latencies (s)."""

    max_speed: float
    accel: float
    limits: tuple[float, float]
    command_latency: float
    stop_latency: float


@dataclass(frozen=True)
class GripperParams:
    """Pneumatic fingers: closing and opening times (s), pick-up radius around a station (mm)."""

    close_time: float
    open_time: float
    pick_radius: float


@dataclass(frozen=True)
class FixtureParams:
    """How uncertain the connector's placement is, and how long loading takes."""

    position_error: float
    """Half-range of the face centre's error in ``xw`` and ``zw``, mm."""
    rotation_error: float
    """Half-range of the rotation about ``yw``, degrees."""
    height_error: float
    """Half-range of the surface height error, mm."""
    load_time: float
    """Seconds from ``load_connector`` to LOADED."""
    plate_depth: float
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

    diameter: float
    length: float
    offset: float
    angle: float


@dataclass(frozen=True)
class BentPinParams:
    """Bent production pins: a defect of a pin, drawn for each pin the fingers grip.

    A bent pin's tip section (``section`` mm along its body) is kinked off the body's axis, so
    that its tip lies ``bend`` mm off that axis in a direction about it (0 deg: along the grasp
    plane's normal ``n``, i.e. ``+zw`` once the pin is vertical; 90 deg: ``+xw``).
    """

    first: float = 0.0
    """The bend of the first production pin gripped, mm (signed: negative is the direction + 180 deg)."""
    first_direction: float = 0.0
    """Its direction about the body's axis, deg."""
    rate: float = 0.0
    """The fraction of the other pins that are bent."""
    max: float = 0.5
    """Such a pin's bend is uniform in ``[0, max]`` mm, its direction uniform."""
    section: float = 1.5
    """The length of the bent tip section along the body's axis, mm."""
    reject_dx: float = 40.0
    """The feeder's reject bin lies this far along ``xw`` from the feeder, mm."""
    reject_radius: float = 10.0
    """A pin let go within this horizontal distance of the bin falls in, mm."""


@dataclass(frozen=True)
class ForceParams:
    """Fingertip force sensors and the contact model (N, mm, s)."""

    sample_rate: float
    noise: float
    offset: float
    timeout: float
    history: float
    detent_peak: tuple[float, float]
    detent_drop: tuple[float, float]
    drop_width: float
    friction_at_detent: tuple[float, float]
    rise_width: float
    after_detent: float
    hard_stop: float
    hard_stiffness: float
    face_stiffness: float
    compliance: float
    grasp_friction_limit: float


@dataclass(frozen=True)
class CameraParams:
    """The fixed camera: its optics (the renderer's :class:`CameraModel`) and its timing."""

    model: CameraModel
    timeout: float
    """``latest()`` raises DeviceTimeout when the newest frame arrived longer ago than this, s."""
    exposure: float
    gain: float

    @property
    def fps(self) -> float:
        """Frames per second."""
        return self.model.frame_rate


@dataclass(frozen=True)
class LightParams:
    """Front and back lights: initial state, level and the front light's direction."""

    front_on: bool
    front_level: float
    front_elevation: float
    front_azimuth: float
    back_on: bool
    back_level: float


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
    feed_time: float
    step: float
    bent_pins: BentPinParams = BentPinParams()
    """Bent production pins (none by default)."""
    render: Any = None
    """The ``render`` section (a LocDict) for :class:`~pinsert.hal.sim.render.Renderer`."""
    faults: list[Any] = field(default_factory=list)
    """Raw fault entries (``LocDict``); :mod:`pinsert.hal.sim.faults` parses them."""



def _axis(max_speed: float, accel: float, limits: tuple[float, float], unit: str, doc: str, **more: Any) -> Section:
    return Section(
        {
            "max_speed": Number(max_speed, gt=0.0, unit=f"{unit}/s", doc="top speed"),
            "accel": Number(accel, gt=0.0, unit=f"{unit}/s^2", doc="acceleration and deceleration"),
            "limits": Vector(2, limits, ordered=True, unit=unit, doc="soft limits [low, high]"),
            "command_latency": Number(0.004, min=0.0, max=1.0, unit="s", doc="from a command to the motion"),
            "stop_latency": Number(0.004, min=0.0, max=1.0, unit="s", doc="from stop() to decelerating"),
            **more,
        },
        doc=doc,
    )


def _check_force(v: Values) -> None:
    if not (v.detent_drop[0] >= 0.0 and v.detent_drop[1] < 1.0):
        raise ConfigError(
            f"'backends.sim.force.detent_drop' must lie in [0, 1), got {list(v.detent_drop)}", v.where("detent_drop")
        )
    if v.friction_at_detent[1] >= v.detent_peak[0]:
        raise ConfigError(
            f"'backends.sim.force.friction_at_detent' must stay below the detent peak {list(v.detent_peak)}",
            v.where("friction_at_detent"),
        )


_GROSS = ("mm", "robot axis (gross moves; the robot's position is the platform centre)")
_LEAD = ("mm", "wrist lead screw")
_OPTICS = "of :class:`~pinsert.hal.sim.optics.CameraModel` (default"
_FORCE = Section(
    {
        "sample_rate": Number(1000.0, gt=0.0, max=1e6, unit="1/s", doc="informational: samples come every `step`"),
        "noise": Number(0.05, min=0.0, max=100.0, unit="N", doc="per gauge, standard deviation"),
        "offset": Number(0.02, min=0.0, max=100.0, unit="N", doc="each gauge's fixed offset ~ N(0, offset)"),
        "timeout": Number(0.01, gt=0.0, max=10.0, unit="s", doc="latest() raises DeviceTimeout when the newest "
                          "sample is older"),
        "history": Number(10.0, gt=0.0, max=3600.0, unit="s", doc="seconds of samples kept per gauge"),
        "detent_peak": Vector(2, (3.0, 6.0), ordered=True, unit="N", doc="each pin's detent peak, uniform"),
        "detent_drop": Vector(2, (0.5, 0.7), ordered=True, doc="fraction the force drops after the peak, in [0, 1)"),
        "drop_width": Number(0.15, gt=0.0, max=100.0, unit="mm", doc="depth within which it drops"),
        "friction_at_detent": Vector(2, (0.8, 1.5), ordered=True, unit="N",
                                     doc="friction just before the detent's rise (below the peak)"),
        "rise_width": Number(0.6, gt=0.0, max=100.0, unit="mm", doc="depth over which the detent's rise builds"),
        "after_detent": Number(0.3, min=0.0, max=100.0, unit="mm", doc="informational"),
        "hard_stop": Number(1.0, gt=0.0, max=100.0, unit="mm", doc="hard stop this far below the detent"),
        "hard_stiffness": Number(200.0, gt=0.0, max=1e6, unit="N/mm", doc="beyond the hard stop"),
        "face_stiffness": Number(20.0, gt=0.0, max=1e6, unit="N/mm", doc="when a pin meets the face"),
        "compliance": Number(0.05, min=0.0, max=10.0, unit="mm", doc="fingertip compliance added to the capture "
                             "radius"),
        "grasp_friction_limit": Number(12.0, gt=0.0, max=1000.0, unit="N", doc="above this the pin slips back in "
                                       "the grasp"),
    },
    doc="fingertip force sensors and the contact model",
    check=_check_force,
)
_CAMERA = Section(
    {
        "focal_length": Number(OPTIONAL, gt=0.0, max=1e4, unit="mm", doc=f"{_OPTICS} {CameraModel.focal_length:g})"),
        "extender": Number(OPTIONAL, gt=0.0, max=1e4, unit="mm", doc=f"{_OPTICS} {CameraModel.extender:g})"),
        "distance": Number(OPTIONAL, gt=0.0, max=1e5, unit="mm", doc=f"{_OPTICS}: from the thin-lens law)"),
        "elevation": Number(OPTIONAL, min=0.0, lt=90.0, unit="deg", doc=f"{_OPTICS} {CameraModel.elevation_deg:g})"),
        "resolution": Vector(2, OPTIONAL, item=Number(min=2.0, max=1e5), unit="px",
                             doc=f"{_OPTICS} [{CameraModel.width}, {CameraModel.height}])"),
        "pixel_pitch": Number(OPTIONAL, gt=0.0, max=1.0, unit="mm", doc=f"{_OPTICS} {CameraModel.pixel_pitch:g})"),
        "target": Vector(3, OPTIONAL, unit="mm", doc="where the principal ray points (default: stations.fixture)"),
        "frame_rate": Number(OPTIONAL, gt=0.0, max=1e4, unit="1/s", doc=f"{_OPTICS} {CameraModel.frame_rate:g})"),
        "timeout": Number(0.1, gt=0.0, max=60.0, unit="s", doc="latest() raises DeviceTimeout when the newest "
                          "frame is older"),
        "exposure": Number(1.0, gt=0.0, max=100.0, doc="initial relative exposure"),
        "gain": Number(1.0, gt=0.0, max=100.0, doc="initial relative gain"),
    },
    doc="the fixed camera: optics and timing",
)
_LEVEL = Number(1.0, min=0.0, max=1.0, doc="level")
_LIGHTS = Section(
    {
        "front": Section(
            {
                "lit": Boolean(True, doc="on at the start"),
                "level": _LEVEL,
                "elevation": Number(10.0, min=-90.0, max=90.0, unit="deg", doc="above the horizontal"),
                "azimuth": Number(0.0, min=-360.0, max=360.0, unit="deg", doc="from the camera's side"),
            },
            doc="the front light (makes the pin bright)",
        ),
        "back": Section({"lit": Boolean(False, doc="on at the start"), "level": _LEVEL},
                        doc="the back light (holes bright through the face)"),
    },
    doc="front and back lights",
)
_PIN_TYPE = Section(
    {
        "finish": String("silver", choices=("silver", "gold"), doc="surface finish (how it shines)"),
        "diameter": Number(0.64, gt=0.0, max=10.0, unit="mm", doc="pin diameter"),
        "protrusion": Vector(2, (10.0, 40.0), item=Number(gt=0.0, max=1000.0), ordered=True, unit="mm",
                             doc="range of the protrusion from the fingertips, uniform"),
    },
    doc="a production pin type",
)
SIM = Schema(
    "simulated cell (backends.sim)",
    Section(
        {
            "step": Number(0.001, gt=0.0, max=0.01, unit="s", doc="physics and force-sample period"),
            "feed_time": Number(0.2, min=0.0, max=3600.0, unit="s", doc="feeder: from present_pin() to a pin waiting"),
            "connectors_dir": String("../connectors", doc="connector layouts, relative to the cell file"),
            "robot": Section({"x": _axis(200.0, 2000.0, (-200.0, 200.0), *_GROSS),
                              "y": _axis(50.0, 2000.0, (-50.0, 200.0), *_GROSS),
                              "z": _axis(200.0, 2000.0, (-200.0, 200.0), *_GROSS)}, doc="the robot's axes"),
            "wrist": Section({"x": _axis(20.0, 500.0, (-30.0, 30.0), *_LEAD),
                              "z": _axis(20.0, 500.0, (-30.0, 30.0), *_LEAD)}, doc="the wrist's lead screws"),
            "platform": _axis(180.0, 3600.0, (-720.0, 720.0), "deg", "the platform's stepper",
                              radius=Number(8.0, gt=0.0, max=1000.0, unit="mm", doc="rim radius R of the beam points")),
            "gripper": Section({
                "close_time": Number(0.05, min=0.0, max=60.0, unit="s", doc="fingers close in"),
                "open_time": Number(0.05, min=0.0, max=60.0, unit="s", doc="fingers open in"),
                "pick_radius": Number(1.5, gt=0.0, max=1000.0, unit="mm",
                                      doc="grasp within this distance of a station"),
            }, doc="pneumatic fingers"),
            "fixture": Section({
                "position_error": Number(1.0, min=0.0, max=100.0, unit="mm", doc="face centre error in xw, zw: +-"),
                "rotation_error": Number(15.0, min=0.0, max=180.0, unit="deg", doc="rotation about yw: +-"),
                "height_error": Number(2.0, min=0.0, max=100.0, unit="mm", doc="surface height: +-"),
                "load_time": Number(1.0, min=0.0, max=3600.0, unit="s", doc="LOADING this long, then LOADED"),
                "plate_depth": Number(12.0, gt=0.0, max=1000.0, unit="mm", doc="empty plate below the nominal face"),
            }, doc="how uncertain the connector's placement is"),
            "pin_types": MapOf(_PIN_TYPE, {
                "silver_064": {"finish": "silver", "diameter": 0.64, "protrusion": [10.0, 40.0]},
                "gold_064": {"finish": "gold", "diameter": 0.64, "protrusion": [10.0, 40.0]},
            }, doc="what the feeder presents, by name"),
            "led_pin": Section({
                "diameter": Number(1.5, gt=0.0, max=100.0, unit="mm", doc="wider than a hole: it meets the face"),
                "length": Number(20.0, gt=0.0, max=1000.0, unit="mm", doc="fixed protrusion"),
                "offset": Number(0.3, min=0.0, max=10.0, unit="mm", doc="grasp offset uniform +-"),
                "angle": Number(2.0, min=0.0, max=30.0, unit="deg", doc="grasp angle uniform +-"),
            }, doc="the LED pin"),
            "bent_pins": Section({
                "first": Number(0.0, min=-5.0, max=5.0, unit="mm", doc="bend of the first production pin gripped "
                                "(signed: negative turns its direction by 180 deg)"),
                "first_direction": Number(0.0, min=-360.0, max=360.0, unit="deg",
                                          doc="its direction about the body's axis: 0 along the grasp plane's normal "
                                              "(+zw when vertical), 90 along +xw"),
                "rate": Number(0.0, min=0.0, max=1.0, doc="fraction of the other pins that are bent"),
                "max": Number(0.5, min=0.0, max=5.0, unit="mm", doc="their bend, uniform 0..max, direction uniform"),
                "section": Number(1.5, gt=0.0, max=20.0, unit="mm", doc="length of the bent tip section along the "
                                  "body"),
                "reject_dx": Number(40.0, min=-500.0, max=500.0, unit="mm", doc="the feeder's reject bin lies this "
                                    "far along xw from the feeder"),
                "reject_radius": Number(10.0, gt=0.0, max=500.0, unit="mm", doc="a pin let go within this horizontal "
                                        "distance of the bin falls in"),
            }, doc="bent production pins: the tip section kinked off the body's axis, drawn per pin"),
            "force": _FORCE,
            "camera": _CAMERA,
            "lights": _LIGHTS,
            "render": Raw(OPTIONAL, kinds=(yamlio.LocDict,), type_name="a mapping",
                          doc="options of pinsert.hal.sim.render.Renderer (checked there)"),
            "faults": ListOf(FAULT, doc="faults to inject (see the fault format below)"),
        },
        title="backends.sim",
    ),
    doc="The ``sim`` section of a cell's ``backends:``: every number of the simulated world.",
)
"""The simulated world's parameters, declared once."""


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
    v = SIM.read(d, "backends.sim")
    stations = station_poses(STATIONS.read(yamlio.get(config, "stations", yamlio.LocDict), config.where("stations"),
                                           "stations"))
    safety = cell_safety(config)
    for name, sec in (("force", v.force), ("camera", v.camera)):
        if sec.timeout > safety.max_device_timeout_s:
            raise ConfigError(
                f"'backends.sim.{name}.timeout' {sec.timeout:g} s is longer than 'safety.max_device_timeout_s' "
                f"({safety.max_device_timeout_s:g} s)",
                sec.where("timeout"),
            )
    render = v.render if v.render is not None else to_locdict({}, d.where())
    return SimParams(
        stations=stations,
        connectors_dir=(path.parent / v.connectors_dir).resolve(),
        robot={k: AxisParams(**a) for k, a in v.robot.items()},
        wrist={k: AxisParams(**a) for k, a in v.wrist.items()},
        platform=AxisParams(**{k: x for k, x in v.platform.items() if k != "radius"}),
        platform_radius=v.platform.radius,
        gripper=GripperParams(**v.gripper),
        fixture=FixtureParams(**v.fixture),
        pin_types={name: PinType(name, pt.finish, pt.diameter, pt.protrusion) for name, pt in v.pin_types.items()},
        led_pin=LedPinParams(**v.led_pin),
        force=ForceParams(**v.force),
        bent_pins=BentPinParams(**v.bent_pins),
        camera=_camera(d, v.camera, stations),
        lights=LightParams(
            front_on=v.lights.front.lit,
            front_level=v.lights.front.level,
            front_elevation=v.lights.front.elevation,
            front_azimuth=v.lights.front.azimuth,
            back_on=v.lights.back.lit,
            back_level=v.lights.back.level,
        ),
        feed_time=v.feed_time,
        step=v.step,
        render=render,
        faults=list(d.get("faults", [])),
    )


def _camera(d: yamlio.LocDict, v: Values, stations: StationPoses) -> CameraParams:
    """The camera model from the optics keys as written (CameraModel reads them), and the timing."""
    own = ("timeout", "exposure", "gain")
    ca: yamlio.LocDict = v.source
    optics = yamlio.LocDict({k: x for k, x in ca.items() if k not in own})
    optics.loc = ca.loc
    optics.key_locs = {k: x for k, x in ca.key_locs.items() if k not in own}
    optics.value_locs = {k: x for k, x in ca.value_locs.items() if k not in own}
    if "target" not in optics:
        optics["target"] = to_locdict(list(stations.fixture.as_tuple()), ca.where())
    return CameraParams(model=CameraModel.from_config(optics), timeout=v.timeout, exposure=v.exposure, gain=v.gain)
