"""The ``grbl://`` backend's configuration, declared once: device-string options and ``backends.grbl``.

The declarations give the checks (:func:`~pinsert.hal.drivers.links.url_option` for the
options of a device string, :class:`~pinsert.base.schema.Section` for the cell file's
section), the defaults and the reference tables of ``docs/formats.md``.
"""

from __future__ import annotations

from pinsert.base.schema import OPTIONAL, Boolean, Integer, MapOf, Number, Raw, Schema, Section, String, Vector
from pinsert.base.yamlio import LocDict

DEFAULT_BEAMS = "P,Z"
"""The probe input and the Z limit input (the latter only on a controller that neither homes nor has hard limits)."""

OUTPUT_KINDS = ("flood", "mist", "spindle")
"""The controller outputs a gripper or a light can be on."""

DEVICE_OPTIONS = Section(
    {
        "baud": Integer(115200, min=300, max=4_000_000, unit="Bd", doc="serial speed (not for an emulator)"),
        "timeout": Number(2.0, gt=0, max=60, unit="s",
                          doc="an answer, status report or reconnect overdue by this much is a fault"),
        "poll_hz": Number(OPTIONAL, gt=0, max=1000, unit="Hz",
                          doc="status reports asked for per second (default 50; 250 on a simulated clock's emulator)"),
        "home": Boolean(False, doc="send $H at open"),
        "unlock": Boolean(OPTIONAL, doc="send $X at open when the controller starts locked "
                                        "(default: true for an emulator, false for a port)"),
        "map": String(OPTIONAL, doc="robot or wrist: HAL axis : optional '-' and a GRBL letter "
                                    "(default x:X,y:Y,z:Z; x:X,z:Z for the wrist)"),
        "axis": String("Y", doc="platform: its GRBL axis letter ('-' flips)"),
        "beams": String(DEFAULT_BEAMS, doc="platform: the two input-pin letters of the status report the beams are on"),
        "radius": Number(6.0, gt=0, max=100, unit="mm", doc="platform: the beams' radius"),
        "output": String(OPTIONAL, choices=OUTPUT_KINDS,
                         doc="gripper or light: the output it is on (default flood for the gripper, else spindle)"),
        "settle": Number(0.2, min=0, max=10, unit="s", doc="gripper: from the output switched to the fingers settled"),
        "invert": Boolean(False, doc="gripper: the output on opens the fingers"),
    },
    doc="the options of a grbl:// device string",
)
"""Every option of a ``grbl://PORT?OPTION=VALUE&...`` device string."""

AXIS = Section(
    {
        "max_speed": Number(OPTIONAL, gt=0, max=10000, unit="mm/s or deg/s", doc="top speed (default $11x / 60)"),
        "limits": Vector(2, OPTIONAL, item=Number(min=-100000, max=100000), ordered=True, unit="mm or deg",
                         doc="soft limits [low, high] in HAL units (default GRBL's machine space through sign and "
                             "offset)"),
        "offset": Number(0.0, min=-100000, max=100000, unit="mm or deg", doc="hal = sign * machine + offset"),
    },
    doc="one HAL axis on a GRBL controller",
)
"""``backends.grbl.axes.ROLE.AXIS``."""

BACKEND = Section(
    {
        "axes": MapOf(AXIS, key_name="ROLE.AXIS", doc="per HAL axis (robot.x, wrist.z, platform, ...)"),
        "emulators": Raw(OPTIONAL, kinds=(LocDict,), type_name="a mapping",
                         doc="GRBL emulators by name (grbl://emulator/NAME), read by the emulator link"),
    },
    title="backends.grbl",
)
"""The ``grbl`` section of a cell's ``backends:``."""

GRBL = Schema(
    "GRBL controllers (backends.grbl)", BACKEND,
    doc="The ``grbl`` section of a cell's ``backends:``: the HAL axes of GRBL controllers and the emulators.",
    example="axes:\n  robot.y: {max_speed: 50, limits: [-10, 120], offset: 100}",
)
"""The section's format, for the docs."""

GRBL_DEVICE = Schema(
    "grbl:// device options", DEVICE_OPTIONS,
    doc="The options after ``?`` of a ``grbl://PORT`` or ``grbl://emulator/NAME`` device string "
        "(``grbl:///dev/ttyUSB1?output=flood&settle=0.06``). Options that do not apply to a device are ignored.",
)
"""The device string's options, for the docs."""
