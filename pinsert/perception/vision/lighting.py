"""Is a frame's lighting usable, and what exposure change would make it so."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pinsert.perception.vision._common import Image, Window, _check_image, _roi
from pinsert.perception.vision.pin import find_pin


@dataclass(frozen=True)
class Lighting:
    """How usable a frame's lighting is.

    Attributes:
        contrast: Feature contrast, grey levels (pin above background; for a back-lit frame,
            holes above the face).
        ok: Contrast high enough, not dark, not saturated.
        suggested_gain: Multiplicative exposure/light change: 1.0 when fine, below 1 when
            bright features clip, otherwise what brings the contrast to the target without
            saturating the brightest features (at most 8).
        saturated_fraction: Fraction of pixels at 255.
        dark: The frame is black (nothing above the sensor floor).
        level: Mean grey level.
    """

    contrast: float
    ok: bool
    suggested_gain: float
    saturated_fraction: float
    dark: bool
    level: float


def lighting_quality(
    image: Image,
    *,
    roi: Window | None = None,
    backlit: bool = False,
    target_contrast: float = 80.0,
    min_contrast: float = 25.0,
) -> Lighting:
    """Judge a frame's lighting and suggest an exposure or light change.

    Args:
        image: Grey frame.
        roi: Region to judge (default: the whole frame).
        backlit: Judge holes against the face (a back-lit frame) instead of pin against
            background.
        target_contrast: Contrast the suggested gain aims for, grey levels.
        min_contrast: Below this the frame is not ``ok``.

    Returns:
        The judgement.
    """
    img = _check_image(image)
    sub, _, _ = _roi(img, roi)
    sample = sub[::2, ::2]
    p50, p99, p999 = (float(v) for v in np.percentile(sample, (50, 99, 99.9)))
    sat = float((sub >= 255).mean())
    level = float(sample.mean())
    dark = p999 < 16.0
    if dark:
        contrast = 0.0
        bright = max(p999, 1.0)
    elif backlit:
        thr, _ = cv2.threshold(sub, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        face = sub[sub < thr]
        light = sub[sub >= thr]
        contrast = float(np.median(light)) - float(np.median(face)) if face.size and light.size else 0.0
        bright = float(np.percentile(light, 99)) if light.size else p99
    else:
        pin = find_pin(sub)
        if pin is not None:
            contrast = pin.contrast
            bright = max(p999, p50 + contrast)
        else:
            contrast = p999 - p50
            bright = p999
    ok = (not dark) and contrast >= min_contrast and sat < 0.02
    headroom = 250.0 / max(bright, 1.0)
    if sat >= 0.001 or bright >= 254.0:
        gain = 0.7  # bright features clip: less light
    elif ok:
        gain = 1.0
    elif contrast <= 0:
        gain = min(8.0, max(headroom, 1.0))
    else:
        gain = min(target_contrast / contrast, max(headroom, 1.0), 8.0)
    gain = float(max(gain, 0.125))
    return Lighting(contrast=contrast, ok=ok, suggested_gain=gain, saturated_fraction=sat, dark=dark, level=level)
