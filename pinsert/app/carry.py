"""What a job carries over a crash: the taught reference, the hole analysis, and their check.

A job records, in the tick they appear on the blackboard, the reference point the cell taught
itself (``/reference``: the LED's image at contact, the image gains) and the analysis of the
back-lit holes (``/holes``: every hole's image position, the registration mark, the face's
homography, i.e. the connector's pose in the image) -- :class:`TaughtRecorder`, into ``run.db``
(table ``taught``). A resumed job puts them back on the blackboard instead of teaching again
(:func:`reference_from`, :func:`holes_from`), but only after :func:`check_connector` has looked:
the back-lit picture must show the registration mark and every hole still to do where the saved
analysis puts them, and hide every hole recorded inserted. Nothing of the simulator's truth is
used: pixels and the cell's own devices only.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.base.errors import PinsertError
from pinsert.perception.connector import ConnectorLayout
from pinsert.perception.vision import HoleAnalysis, Window
from pinsert.skills.types import ImageGains, Reference

log = logging.getLogger(__name__)

KEYS = {"reference": "/reference", "holes": "/holes"}
"""The blackboard keys of the harness tree that hold what the cell taught itself."""

HOLE_BOUND_PX = 2.0
"""How far an open hole may be seen from where the saved analysis puts it, px (as
:data:`pinsert.skills.insert.HOLE_TOLERANCE_PX`: the hole about to be entered is checked so)."""
MARK_BOUND_PX = 3.0
"""How far the registration mark may be seen from where the saved analysis saw it, px."""


class ResumeRefused(PinsertError):
    """The cell does not agree with the records: the resumed job must not move."""


# ------------------------------------------------------------------ to and from the records
def reference_record(ref: Reference) -> dict[str, Any]:
    """A reference as a JSON-ready mapping."""
    d = dataclasses.asdict(ref)
    d["image"] = [float(v) for v in ref.image]
    return d


def reference_from(d: dict[str, Any]) -> Reference:
    """The reference of :func:`reference_record` (NaN where the record holds null)."""
    def num(v: Any) -> float:
        return math.nan if v is None else float(v)

    gains = ImageGains(**{k: num(v) for k, v in d["gains"].items()})
    return Reference(image=(num(d["image"][0]), num(d["image"][1])), axis_x=num(d["axis_x"]),
                     axis_z=num(d["axis_z"]), contact_y=num(d["contact_y"]),
                     strip_offset_px=num(d["strip_offset_px"]), gains=gains, taught_at=num(d["taught_at"]),
                     stiffness_n_per_mm=num(d.get("stiffness_n_per_mm")), stop_time_s=num(d.get("stop_time_s")))


def holes_record(h: HoleAnalysis) -> dict[str, Any]:
    """A hole analysis as a JSON-ready mapping (the layout by name: the job names it)."""
    w = h.window
    return {
        "found": {str(k): [float(x), float(y)] for k, (x, y) in h.found.items()},
        "missing": [int(k) for k in h.missing],
        "mark": None if h.mark is None else [float(h.mark[0]), float(h.mark[1])],
        "homography": None if h.homography is None else np.asarray(h.homography, dtype=float).tolist(),
        "predicted": {str(k): [float(x), float(y)] for k, (x, y) in h.predicted.items()},
        "residual_px": float(h.residual_px),
        "rotation_deg": float(h.rotation_deg),
        "window": None if w is None else [w.x0, w.y0, w.x1, w.y1],
        "layout": None if h.layout is None else h.layout.name,
    }


def holes_from(d: dict[str, Any], layout: ConnectorLayout) -> HoleAnalysis:
    """The analysis of :func:`holes_record`, of ``layout`` (the job's connector).

    Raises:
        ResumeRefused: the record is of another connector.
    """
    if d.get("layout") not in (None, layout.name):
        raise ResumeRefused(f"resume refused: the saved hole analysis is of connector '{d.get('layout')}', "
                            f"the job's is '{layout.name}'")

    def pts(m: dict[str, Any]) -> dict[int, tuple[float, float]]:
        return {int(k): (float(v[0]), float(v[1])) for k, v in m.items()}

    w = d.get("window")
    return HoleAnalysis(
        ok=True, window=None if w is None else Window(*(float(v) for v in w)), found=pts(d["found"]),
        missing=tuple(int(k) for k in d.get("missing", [])),
        mark=None if d.get("mark") is None else (float(d["mark"][0]), float(d["mark"][1])),
        homography=None if d.get("homography") is None else np.asarray(d["homography"], dtype=float),
        predicted=pts(d["predicted"]),
        residual_px=math.nan if d.get("residual_px") is None else float(d["residual_px"]),
        rotation_deg=math.nan if d.get("rotation_deg") is None else float(d["rotation_deg"]), layout=layout)


class TaughtRecorder:
    """A post-tick handler: the reference and the hole analysis recorded in the tick they appear.

    Args:
        store: The run's :class:`~pinsert.app.runstore.RunStore`.
        clock: The cell's clock.
        tick: A callable returning the runner's tick number.
    """

    def __init__(self, store: Any, clock: Any, tick: Any) -> None:
        self.store = store
        self.clock = clock
        self.tick = tick
        self._last: dict[str, Any] = {}

    def seen(self, kind: str, value: Any) -> None:
        """Take ``value`` as already recorded (a resumed run's carried values)."""
        self._last[kind] = value

    def __call__(self, runner: Any = None) -> None:
        """Record each key whose value changed since the last tick."""
        import py_trees

        storage = py_trees.blackboard.Blackboard.storage
        for kind, key in KEYS.items():
            value = storage.get(key)
            if value is None or value is self._last.get(kind):
                continue
            self._last[kind] = value
            if isinstance(value, Reference):
                record = reference_record(value)
            elif isinstance(value, HoleAnalysis) and value.ok:
                record = holes_record(value)
            else:
                continue
            self.store.taught(kind, self.clock.now(), self.tick(), record)


# ------------------------------------------------------------------ the check before anything moves
def _frame_after(cell: Any, t: float, timeout_s: float = 2.0) -> npt.NDArray[np.uint8]:
    """The first camera frame exposed after cell time ``t`` (the clock waits for it)."""
    clock = cell.clock
    end = clock.now() + timeout_s
    period = 1.0 / float(cell.camera.frame_rate)
    while clock.now() < end:
        clock.wait_until(clock.now() + period / 4.0)
        try:
            frame = cell.camera.latest()
        except TimeoutError:
            continue
        if frame.timestamp > t:
            return np.asarray(frame.image)
    raise ResumeRefused("resume refused: the camera gave no frame to check the connector with")


def backlit_difference(cell: Any) -> npt.NDArray[np.int16]:
    """Back-lit minus front-lit frame (the light through the open holes and the mark), lights as they were.

    Only the back light is switched: nothing moves.
    """
    period = 1.0 / float(cell.camera.frame_rate)
    cell.back_light.set(False)
    dark = _frame_after(cell, cell.clock.now() + period)
    cell.back_light.set(True)
    try:
        lit = _frame_after(cell, cell.clock.now() + period)
    finally:
        cell.back_light.set(False)
    return np.clip(lit.astype(np.int16) - dark.astype(np.int16), 0, 255)


def _bright_spot(img: npt.NDArray[np.int16], at: tuple[float, float], radius: int) -> tuple[float, tuple[float, float]]:
    """The brightness above the surroundings near ``at`` and its centroid (px)."""
    h, w = img.shape
    x, y = round(at[0]), round(at[1])
    x0, x1, y0, y1 = max(x - radius, 0), min(x + radius + 1, w), max(y - radius, 0), min(y + radius + 1, h)
    a = img[y0:y1, x0:x1].astype(float)
    if a.size == 0:
        return 0.0, at
    border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
    bg = float(np.median(border))
    peak = float(a.max()) - bg
    if peak <= 0:
        return 0.0, at
    wts = np.clip(a - (bg + 0.5 * peak), 0.0, None)
    m = float(wts.sum())
    cx = float(wts.sum(axis=0) @ np.arange(x0, x1)) / m
    cy = float(wts.sum(axis=1) @ np.arange(y0, y1)) / m
    return peak, (cx, cy)


def check_connector(image: npt.NDArray[np.int16], holes: HoleAnalysis, occupied: set[int], open_: set[int],
                    hole_bound_px: float = HOLE_BOUND_PX, mark_bound_px: float = MARK_BOUND_PX) -> list[str]:
    """What in a back-lit difference image disagrees with a saved analysis (empty: nothing).

    The registration mark must be seen within ``mark_bound_px`` of where the analysis saw it,
    every hole of ``open_`` bright within ``hole_bound_px`` of its predicted image, and every
    hole of ``occupied`` hidden (no more than a third of the open holes' brightness).
    """
    problems: list[str] = []
    radius = 6
    if holes.mark is not None:
        peak, at = _bright_spot(image, holes.mark, 14)
        off = math.dist(at, holes.mark)
        if peak < 20.0 or off > mark_bound_px:
            problems.append(f"the registration mark is not where the saved analysis saw it ({holes.mark[0]:.1f}, "
                            f"{holes.mark[1]:.1f}) px" + (f": seen {off:.1f} px away" if peak >= 20.0 else ""))
    spots = {h: _bright_spot(image, holes.predicted[h], radius) for h in open_ | occupied if h in holes.predicted}
    open_peaks = sorted(spots[h][0] for h in open_ if h in spots)
    bright = max(open_peaks[len(open_peaks) // 2] if open_peaks else 0.0, 30.0)
    for h in sorted(open_):
        if h not in spots:
            problems.append(f"hole {h} has no predicted image")
            continue
        peak, at = spots[h]
        off = math.dist(at, holes.predicted[h])
        if peak < bright / 3.0 or peak < 20.0:
            problems.append(f"hole {h} (still to do) is not seen open where the saved analysis puts it")
        elif off > hole_bound_px:
            problems.append(f"hole {h} is seen {off:.1f} px from where the saved analysis puts it "
                            f"(bound {hole_bound_px:g} px)")
    for h in sorted(occupied):
        if h in spots and spots[h][0] >= bright / 3.0:
            problems.append(f"hole {h} is recorded holding a wire but is seen open")
    return problems


class FingerRecorder:
    """A post-tick handler: the fingers as the cell reports them, and which pin they took, in the tick they change.

    Each change of the gripper's reported state is an event ``fingers`` of the records:
    ``{"state": "open" | "moving" | "closed", "closed": bool, "pin": "led" | "production" | None}``.
    The pin is the ``which`` of the skill running when the fingers leave ``open``
    (:class:`pinsert.skills.pin.AcquirePin`): recorded as they start to close, before they hold
    anything, so that a ``kill -9`` cannot leave closed fingers with no record of their pin. A
    resumed run reads the last one (:func:`pinsert.app.resume.held_pin`): what the fingers hold
    comes from the records and the gripper, never from the simulator.

    Args:
        store: The run's :class:`~pinsert.app.runstore.RunStore`.
        cell: The cell (its gripper's own state).
        root: The tree's root (the running skill).
        tick: A callable returning the runner's tick number.
        held: The pin the fingers hold as the run begins (a resume's ``held``; ``""``: none).
    """

    def __init__(self, store: Any, cell: Any, root: Any, tick: Any, held: str = "") -> None:
        self.store = store
        self.cell = cell
        self.root = root
        self.tick = tick
        self.pin: str | None = held or None
        self._state: Any = None

    def __call__(self, runner: Any = None) -> None:
        """Record the fingers' state when it has changed."""
        from pinsert.hal.interfaces import GripperState

        try:
            state = self.cell.gripper.state()
        except Exception:  # the device-health guard speaks for a dead gripper; a record must not stop the run
            return
        if state is self._state:
            return
        if state is GripperState.OPEN:
            self.pin = None
        elif self._state is GripperState.OPEN:  # leaving open: the skill running now closes them on its pin
            which = getattr(running_leaf(self.root), "params", {}).get("which")
            if isinstance(which, str):
                self.pin = which
        self._state = state
        self.store.event("fingers", self.cell.clock.now(), self.tick(),
                         {"state": state.value, "closed": state is not GripperState.OPEN, "pin": self.pin})


def running_leaf(root: Any) -> Any:
    """The deepest running behaviour under ``root`` (``root`` itself when no child runs)."""
    node = root
    while True:
        running = [c for c in getattr(node, "children", None) or [] if c.status.value == "RUNNING"]
        if not running:
            return node
        node = running[0]
