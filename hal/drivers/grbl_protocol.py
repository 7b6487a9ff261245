"""GRBL 1.1 serial protocol: real-time bytes, status reports, and the driver's line records.

Status report fields are those of GRBL 1.1's ``interface.md`` (``MPos``/``WPos``, ``WCO``,
``Bf``, ``FS``/``F``, ``Pn``); :func:`parse_status` accepts every ``$10`` mask.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from pinsert.base.errors import HalError

RX_BUFFER_SIZE = 128
JOG_CANCEL = b"\x85"
SOFT_RESET = b"\x18"
FEED_HOLD = b"!"
CYCLE_START = b"~"
TOGGLE_FLOOD = b"\xa0"
TOGGLE_MIST = b"\xa1"
LETTERS = "XYZABC"
_STATUS = re.compile(r"^<([A-Za-z]+)(?::(\d))?((?:\|[^|>]*)*)>$")


@dataclass(frozen=True)
class Status:
    """One parsed GRBL status report (``<Idle|MPos:...|FS:...>``).

    Attributes:
        state: ``Idle``, ``Run``, ``Hold``, ``Jog``, ``Alarm``, ``Door``, ``Check``, ``Home``, ``Sleep``.
        substate: The number after ``Hold:``/``Door:``, or None.
        mpos: Machine position (from MPos, or WPos + the last WCO), or None.
        wpos: Work position, or None.
        wco: Work coordinate offset when reported, or None.
        feed: Current feed (units/min).
        spindle: Spindle speed.
        pins: Active input pins (``Pn:`` letters).
        buffer: ``(planner blocks free, RX bytes free)`` when reported.
        accessories: The ``A:`` letters (``S``/``C`` spindle, ``F`` flood, ``M`` mist) when the
            report tells them: GRBL prints ``A:`` inside an ``Ov:`` report only (report.c), so
            an ``Ov:`` report without ``A:`` means every output off; None when not told.
    """

    state: str
    substate: int | None
    mpos: tuple[float, ...] | None
    wpos: tuple[float, ...] | None
    wco: tuple[float, ...] | None
    feed: float
    spindle: float
    pins: str
    buffer: tuple[int, int] | None
    accessories: str | None = None


def parse_status(line: str) -> Status:
    """Parse a status report line.

    Raises:
        ValueError: when the line is not a well-formed GRBL 1.1 status report.
    """
    m = _STATUS.match(line.strip())
    if not m:
        raise ValueError(f"not a status report: {line!r}")
    fields: dict[str, str] = {}
    for part in m.group(3).split("|")[1:]:
        key, _, value = part.partition(":")
        fields[key] = value

    def vec(key: str) -> tuple[float, ...] | None:
        if key not in fields:
            return None
        return tuple(float(v) for v in fields[key].split(","))

    fs = fields.get("FS") or fields.get("F") or "0"
    feed_parts = [float(v) for v in fs.split(",")]
    bf = fields.get("Bf")
    buffer = None
    if bf:
        a, b = bf.split(",")
        buffer = (int(a), int(b))
    return Status(
        state=m.group(1),
        substate=int(m.group(2)) if m.group(2) else None,
        mpos=vec("MPos"),
        wpos=vec("WPos"),
        wco=vec("WCO"),
        feed=feed_parts[0],
        spindle=feed_parts[1] if len(feed_parts) > 1 else 0.0,
        pins=fields.get("Pn", ""),
        buffer=buffer,
        accessories=fields.get("A", "" if "Ov" in fields else None),
    )


@dataclass
class _Line:
    text: str
    owner: _Owner | None
    motion: _Motion | None = None
    sent_at: float = 0.0
    sync: threading.Event | None = None
    reply: list[str] = field(default_factory=list)
    epoch: int = 0
    on_ok: Callable[[], None] | None = None
    stale: bool = False
    """A jog sent before a jog cancel and not answered then: it waited in GRBL's RX buffer, and
    runs after the cancel (protocol.c: the cancel flushes the planner, not the serial buffer)."""


@dataclass
class _Motion:
    """A jog sent on behalf of some axes; done once acknowledged and the controller is Idle."""

    owners: tuple[_Owner, ...]
    velocity: dict[int, float]
    text: str = ""
    acked_at_request: int | None = None
    done: bool = False
    cancelled: bool = False
    # A single-axis motion streamed as short jogs (GRBL's jogging.md): new targets further
    # along the way extend it without a stop.
    letter: str = ""
    index: int = -1
    final: float = 0.0  # machine target
    rate: float = 0.0  # units/s
    sent_to: float | None = None  # end of the last segment sent (None: start from the position)
    final_line: _Line | None = None

    @property
    def segmented(self) -> bool:
        return self.index >= 0


class _Owner:
    """Something a response or a fault is reported to (an axis or an output device)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.error: HalError | None = None


