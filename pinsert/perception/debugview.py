"""Debug pictures: draw on a frame what the vision saw, and save it as PNG.

Colours (BGR): strips yellow, tip red cross, pin centroid magenta line, found holes green
circles with their numbers, predicted holes cyan crosses, reference point orange, window
blue, mark white square.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.base.errors import PinsertError
from pinsert.perception.vision import Strip, Window

log = logging.getLogger(__name__)

Point = tuple[float, float]
BGR = npt.NDArray[np.uint8]

_SHIFT = 4  # sub-pixel drawing: coordinates in 1/16 px
_ONE = 1 << _SHIFT


def _p(x: float, y: float) -> tuple[int, int]:
    return (round(x * _ONE), round(y * _ONE))


def draw(
    image: npt.NDArray[np.uint8],
    *,
    strips: Iterable[Strip] = (),
    tip: Point | None = None,
    centroid: float | Point | None = None,
    holes: Mapping[int, Point] | None = None,
    predicted: Mapping[int, Point] | None = None,
    reference: Point | None = None,
    window: Window | None = None,
    mark: Point | None = None,
    text: str | None = None,
    scale: int = 2,
) -> BGR:
    """Draw the vision's findings on a copy of a frame.

    Args:
        image: Grey (H x W) or BGR (H x W x 3) frame.
        strips: Strips to outline.
        tip: Pin tip ``(x, y)``.
        centroid: Pin's x centroid (a column, drawn as a vertical line), or a point.
        holes: Found holes by number (green circles, numbered).
        predicted: Predicted holes by number (cyan crosses).
        reference: Reference point (orange).
        window: Connector window (blue).
        mark: Registration mark (white square).
        text: A caption (top-left).
        scale: Integer enlargement of the picture (nearest neighbour) so marks stay legible.

    Returns:
        A BGR picture ``scale`` times the frame's size.
    """
    img = np.asarray(image)
    bgr, q = _canvas(img, scale)
    h, w = img.shape[:2]
    s = max(int(scale), 1)
    _draw_regions(bgr, q, w, strips, window, predicted)
    _draw_points(bgr, q, h, s, holes, mark, reference, centroid, tip)
    if text:
        for i, line in enumerate(text.splitlines()):
            cv2.putText(bgr, line, (4, 14 + 14 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255), 1, cv2.LINE_AA)
    return np.asarray(bgr, dtype=np.uint8)


_Map = Callable[[float, float], tuple[int, int]]


def _canvas(img: npt.NDArray[np.uint8], scale: int) -> tuple[BGR, _Map]:
    """A BGR copy of the frame, enlarged ``scale`` times, and the map from pixel centres onto it."""
    if img.ndim == 2:
        bgr = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_GRAY2BGR)
    elif img.ndim == 3 and img.shape[2] == 3:
        bgr = img.astype(np.uint8).copy()
    else:
        raise PinsertError(f"debugview.draw needs a grey or BGR image, got shape {img.shape}")
    s = max(int(scale), 1)
    if s > 1:
        bgr = cv2.resize(bgr, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)

    def q(x: float, y: float) -> tuple[int, int]:
        # pixel centre (x, y) -> centre of the enlarged pixel
        return _p((x + 0.5) * s - 0.5, (y + 0.5) * s - 0.5)

    return np.asarray(bgr, dtype=np.uint8), q


def _draw_regions(
    bgr: BGR, q: _Map, w: int, strips: Iterable[Strip], window: Window | None, predicted: Mapping[int, Point] | None
) -> None:
    """Outline the strips and the connector window; cross the predicted holes."""
    for st in strips:
        x1 = min(st.x1, w - 1)
        cv2.rectangle(bgr, q(st.x0, st.y - 0.5), q(x1, st.bottom - 0.5), (0, 220, 255), 1, cv2.LINE_AA, _SHIFT)
    if window is not None:
        cv2.rectangle(bgr, q(window.x0, window.y0), q(window.x1, window.y1), (255, 120, 0), 1, cv2.LINE_AA, _SHIFT)
    if predicted:
        for x, y in predicted.values():
            c = q(x, y)
            d = 3 * _ONE
            cv2.line(bgr, (c[0] - d, c[1]), (c[0] + d, c[1]), (255, 255, 0), 1, cv2.LINE_AA, _SHIFT)
            cv2.line(bgr, (c[0], c[1] - d), (c[0], c[1] + d), (255, 255, 0), 1, cv2.LINE_AA, _SHIFT)


def _draw_points(
    bgr: BGR,
    q: _Map,
    h: int,
    s: int,
    holes: Mapping[int, Point] | None,
    mark: Point | None,
    reference: Point | None,
    centroid: float | Point | None,
    tip: Point | None,
) -> None:
    """Mark the found holes, the registration mark, the reference, the centroid and the tip."""
    if holes:
        for n, (x, y) in holes.items():
            cv2.circle(bgr, q(x, y), 4 * s * _ONE // 2, (0, 200, 0), 1, cv2.LINE_AA, _SHIFT)
            px, py = q(x, y)
            cv2.putText(bgr, str(n), (px // _ONE + 3 * s, py // _ONE - 2 * s), cv2.FONT_HERSHEY_SIMPLEX,
                        0.3 * s, (0, 255, 0), 1, cv2.LINE_AA)
    if mark is not None:
        c = q(*mark)
        d = 4 * _ONE
        cv2.rectangle(bgr, (c[0] - d, c[1] - d), (c[0] + d, c[1] + d), (255, 255, 255), 1, cv2.LINE_AA, _SHIFT)
    if reference is not None:
        cv2.circle(bgr, q(*reference), 3 * _ONE, (0, 140, 255), 1, cv2.LINE_AA, _SHIFT)
    if centroid is not None:
        if isinstance(centroid, tuple):
            cv2.circle(bgr, q(*centroid), 2 * _ONE, (255, 0, 255), -1, cv2.LINE_AA, _SHIFT)
        else:
            x = float(centroid)
            cv2.line(bgr, q(x, 0), q(x, h - 1), (255, 0, 255), 1, cv2.LINE_AA, _SHIFT)
    if tip is not None:
        c = q(*tip)
        d = 4 * _ONE
        cv2.line(bgr, (c[0] - d, c[1] - d), (c[0] + d, c[1] + d), (0, 0, 255), 1, cv2.LINE_AA, _SHIFT)
        cv2.line(bgr, (c[0] - d, c[1] + d), (c[0] + d, c[1] - d), (0, 0, 255), 1, cv2.LINE_AA, _SHIFT)


def save_png(path: str | Path, bgr: npt.NDArray[np.uint8]) -> Path:
    """Save a picture as PNG (folders are created); returns the path.

    Raises:
        PinsertError: the file cannot be written.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ok = cv2.imwrite(str(p), bgr)
    if not ok:
        raise PinsertError(f"cannot write the debug picture {p}")
    log.debug("debug picture saved: %s", p)
    return p
