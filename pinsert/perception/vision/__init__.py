"""Vision of the procedure as pure functions over 8-bit grey frames.

Everything here works in pixels (``x`` = column, ``y`` = row, pixel centres at integers) and
adapts its thresholds to the frame: no fixed grey level, no camera parameter, no
millimetres-per-pixel. The connector layout (datasheet mm) is used only through the
homography of the face plane that :func:`analyse_backlit` fits.

Functions (one module each; every public name is re-exported here, so
``from pinsert.perception import vision; vision.analyse_backlit(...)`` is the way in):

- :func:`analyse_backlit` (:mod:`.backlit`, numbering in :mod:`._numbering`): connector
  window, hole centroids, registration mark, hole numbering, face homography and the
  predicted image of every hole.
- :func:`find_led` (:mod:`.led`): the LED pin's LED blob and its lowest point (the reference
  point).
- :func:`measure_strip`, :func:`pin_shoulder` (:mod:`.strips`): the servo test of one window
  strip (tip inside, tip row, x centroid), cheap enough to run on every frame; a point fixed
  on the pin near its tip.
- :func:`find_pin` (:mod:`.pin`): the pin anywhere in a region: tip, x centroid, lean.
- :func:`lighting_quality` (:mod:`.lighting`): is the frame usable, and what exposure change
  would make it so; :func:`backlit_signal`: the lit openings' contrast against the noise of
  a back-lit frame (what the back light or the number of frames averaged must raise), and
  :func:`stretched`, its 8-bit copy with weak openings brought up.

Shared pieces (the error, :class:`Window`, noise and level estimates) are in :mod:`._common`.
See ``docs/vision.md``.
"""

from __future__ import annotations

from pinsert.perception.vision._common import FloatArray, Image, Point, VisionError, Window
from pinsert.perception.vision.backlit import HoleAnalysis, analyse_backlit, opening_offset_px
from pinsert.perception.vision.led import LedBlob, find_led
from pinsert.perception.vision.lighting import BacklitSignal, Lighting, backlit_signal, lighting_quality, stretched
from pinsert.perception.vision.pin import PinObservation, find_pin
from pinsert.perception.vision.strips import (
    MARGIN_ABOVE,
    MARGIN_BELOW,
    Strip,
    StripReading,
    measure_strip,
    pin_shoulder,
)

__all__ = [
    "MARGIN_ABOVE",
    "MARGIN_BELOW",
    "BacklitSignal",
    "FloatArray",
    "HoleAnalysis",
    "Image",
    "LedBlob",
    "Lighting",
    "PinObservation",
    "Point",
    "Strip",
    "StripReading",
    "VisionError",
    "Window",
    "analyse_backlit",
    "backlit_signal",
    "find_led",
    "find_pin",
    "lighting_quality",
    "measure_strip",
    "opening_offset_px",
    "pin_shoulder",
    "stretched",
]
