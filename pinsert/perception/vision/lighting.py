"""Is a frame's lighting usable, and what exposure change would make it so; a back-lit frame's signal."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.perception.vision._common import Image, VisionError, Window, _check_image, _roi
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


@dataclass(frozen=True)
class BacklitSignal:
    """How well the lit openings of a back-lit (difference) frame stand out of its noise.

    Attributes:
        contrast: Level of the brightest lit openings above their local surroundings, grey
            levels (a horizontal top-hat, smoothed over 3 x 3 px, at its 99.9th percentile).
        noise: The frame's noise, grey levels (sigma, from adjacent rows).
        snr: ``contrast / noise`` (``inf`` in a noiseless frame with a signal).
    """

    contrast: float
    noise: float
    snr: float


def backlit_signal(image: npt.ArrayLike, *, kernel_px: int = 31) -> BacklitSignal:
    """Measure the lit openings' contrast against the noise in a back-lit frame.

    Works on any frame (the back-lit minus front-lit difference, an average of several, in
    floating point): what it measures is only what the image shows, the openings against
    the face beside them and the frame's own noise. The top-hat (``kernel_px`` wide, wider
    than a hole, narrower than the face) takes away the face's and the panel's level; the
    3 x 3 smoothing keeps a hole's core and divides the noise by three, so that a frame of
    noise alone measures a contrast of about its noise (``snr`` near 1).

    Args:
        image: Grey frame, 2-D (any numeric type).
        kernel_px: Width of the top-hat, px.

    Returns:
        The measurement.
    """
    a = np.asarray(image, dtype=np.float32)
    if a.ndim != 2 or a.shape[0] < 4 or a.shape[1] < 4:
        raise VisionError(f"expected a 2-D grey frame of at least 4 x 4 px, got shape {a.shape}")
    tophat = cv2.morphologyEx(a, cv2.MORPH_TOPHAT, np.ones((1, kernel_px | 1), np.uint8))
    smooth = cv2.blur(tophat, (3, 3))
    contrast = float(np.percentile(smooth, 99.9))
    d = np.abs(a[1:, ::3] - a[:-1, ::3])
    noise = float(d.mean()) / 1.128
    snr = contrast / noise if noise > 0 else (math.inf if contrast > 0 else 0.0)
    return BacklitSignal(contrast=contrast, noise=noise, snr=snr)


def stretched(image: npt.ArrayLike, contrast: float, *, level: float = 160.0) -> Image:
    """An 8-bit copy of a back-lit frame, its openings brought to about ``level`` when weaker.

    A weak back light leaves openings a few tens of grey levels above the face, and an
    average of frames carries levels between the integers: rounding it to 8 bits would lose
    them. The gain is ``level / contrast`` when that is more than 1 (at most 16), else 1;
    the frame is clipped to 0..255.
    """
    a = np.asarray(image, dtype=np.float64)
    gain = min(level / contrast, 16.0) if contrast > 0 and contrast < level else 1.0
    return np.clip(np.rint(a * gain), 0.0, 255.0).astype(np.uint8)
