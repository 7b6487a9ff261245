"""Fakes of the lights and the camera."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from pinsert.base.clock import Clock, SimClock
from pinsert.base.errors import DeviceFault, DeviceTimeout
from pinsert.hal.interfaces import (
    Camera,
    Frame,
    Light,
)
from pinsert.hal.mock.recording import _EPS, MockDevice, _Script, _Timeline, recorded

__all__ = ["MockCamera", "MockLight"]


class MockLight(MockDevice, Light):
    """A fake light; a level outside 0..1 is refused with DeviceFault."""

    QUERIES = frozenset({"is_on", "level"})

    def __init__(
        self, name: str = "light", clock: Clock | None = None, *, on: bool = False, level: float = 1.0
    ) -> None:
        super().__init__(name, clock or SimClock())
        self._on = bool(on)
        self._level = float(level)

    @recorded
    def set(self, on: bool, level: float | None = None) -> None:
        """Switch on or off; ``level`` (0..1) when given."""
        if level is not None:
            if not (math.isfinite(level) and 0.0 <= level <= 1.0):
                raise DeviceFault(self.name, f"level must be within 0..1, got {level}")
            self._level = float(level)
        self._on = bool(on)

    @recorded
    def is_on(self) -> bool:
        """Whether it is on."""
        return self._on

    @recorded
    def level(self) -> float:
        """The level it is set to."""
        return self._level


class MockCamera(MockDevice, Camera):
    """A fake camera serving scripted images at its frame rate.

    Frame ``n`` is exposed at ``n / frame_rate`` and becomes available one frame period
    later (read-out); ``latest()`` returns the newest available frame and raises
    DeviceTimeout while there is none yet, or when the newest is older than ``max_age``
    (frames stopped or dropped, see :meth:`script_silence`, :meth:`script_drop`).

    Args:
        name: Device name.
        clock: The cell's clock.
        resolution: ``(width, height)``.
        frame_rate: Frames per second.
        max_age: Oldest acceptable age of a frame once available, s (default 3 frame periods).
    """

    QUERIES = frozenset({"latest", "exposure"})

    def __init__(
        self,
        name: str = "camera",
        clock: Clock | None = None,
        *,
        resolution: tuple[int, int] = (320, 244),
        frame_rate: float = 30.0,
        max_age: float | None = None,
    ) -> None:
        super().__init__(name, clock or SimClock())
        if frame_rate <= 0 or resolution[0] <= 0 or resolution[1] <= 0:
            raise ValueError(f"{name}: frame_rate and resolution must be > 0")
        self._resolution = (int(resolution[0]), int(resolution[1]))
        self._fps = float(frame_rate)
        self.max_age = 3.0 / self._fps if max_age is None else float(max_age)
        black = np.zeros((self._resolution[1], self._resolution[0]), dtype=np.uint8)
        self._timeline = _Timeline(_Script(black, 0, self._is_image))
        self._frames: dict[int, Frame] = {}
        self._dropped: set[int] = set()
        self._silent_from: int | None = None
        self._exposure = 1.0
        self._gain = 1.0

    @property
    def frame_rate(self) -> float:
        """Frames per second."""
        return self._fps

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self._resolution

    @staticmethod
    def _is_image(x: Any) -> bool:
        return isinstance(x, np.ndarray) and x.ndim == 2

    def blank(self, value: int = 0) -> npt.NDArray[np.uint8]:
        """A uniform image of this camera's resolution (a convenience for scripting)."""
        return np.full((self._resolution[1], self._resolution[0]), value, dtype=np.uint8)

    def _check_image(self, image: Any, what: str) -> npt.NDArray[np.uint8]:
        w, h = self._resolution
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (h, w):
            got = type(image).__name__
            if isinstance(image, np.ndarray):
                got = f"{image.dtype} array of shape {image.shape}"
            raise ValueError(f"{self.name}: {what} must be a uint8 array of shape ({h}, {w}) (rows, cols), got {got}")
        return image

    def script(
        self,
        source: npt.NDArray[np.uint8] | Sequence[npt.NDArray[np.uint8]] | Callable[[float], npt.NDArray[np.uint8]],
    ) -> None:
        """Script the images from the next frame exposed on.

        Args:
            source: One image (rows, cols, uint8); a sequence of images (a 3-D array or a
                list), one per frame, the last held; or a callable of the exposure time
                returning an image.
        """
        if not callable(source):
            if self._is_image(source):
                self._check_image(source, "a scripted image")
            else:
                for i, img in enumerate(source):
                    self._check_image(img, f"scripted image {i}")
        start = math.ceil(self.clock.now() * self._fps - 1e-6)
        self._timeline.add(_Script(source, start, self._is_image))
        self._frames = {n: f for n, f in self._frames.items() if n < start}

    def script_drop(self, numbers: Sequence[int]) -> None:
        """Drop these frame numbers (never delivered; latest() keeps the previous one)."""
        self._dropped.update(int(n) for n in numbers)

    def script_silence(self, *, at: float | None = None) -> None:
        """Deliver no frame exposed after cell time ``at`` (default now)."""
        t = self.clock.now() if at is None else at
        self._silent_from = math.floor(t * self._fps + 1e-6)

    def resume(self) -> None:
        """Deliver frames again after :meth:`script_silence`."""
        self._silent_from = None

    def _frame(self, n: int) -> Frame:
        frame = self._frames.get(n)
        if frame is None:
            t = n / self._fps
            image = self._check_image(self._timeline.at(n, t), f"the scripted image of frame {n} (t={t:.4f})")
            image = image.copy()
            image.flags.writeable = False
            frame = Frame(image, t, n)
            if len(self._frames) > 64:
                self._frames.pop(min(self._frames))
            self._frames[n] = frame
        return frame

    @recorded
    def latest(self) -> Frame:
        """The newest available frame; DeviceTimeout when none is, or it is too old."""
        now = self.clock.now()
        n = math.floor(now * self._fps + 1e-6) - 1
        if self._silent_from is not None:
            n = min(n, self._silent_from)
        while n >= 0 and n in self._dropped:
            n -= 1
        if n < 0:
            raise DeviceTimeout(self.name, f"no frame available yet at t={now:.4f}")
        available = (n + 1) / self._fps
        if now - available > self.max_age + _EPS:
            raise DeviceTimeout(
                self.name,
                f"newest frame ({n}) is {(now - available) * 1000:.0f} ms old (limit {self.max_age * 1000:.0f} ms)",
            )
        return self._frame(n)

    @recorded
    def set_exposure(self, exposure: float) -> None:
        """Relative exposure, clamped to 0.01..10."""
        if not math.isfinite(exposure) or exposure <= 0:
            raise DeviceFault(self.name, f"exposure must be > 0, got {exposure}")
        self._exposure = min(10.0, max(0.01, float(exposure)))

    @recorded
    def exposure(self) -> float:
        """The relative exposure in use."""
        return self._exposure

    @recorded
    def set_gain(self, gain: float) -> None:
        """Relative gain, clamped to 0.1..10."""
        if not math.isfinite(gain) or gain <= 0:
            raise DeviceFault(self.name, f"gain must be > 0, got {gain}")
        self._gain = min(10.0, max(0.1, float(gain)))

    @property
    def gain(self) -> float:
        """The relative gain in use (not part of the interface)."""
        return self._gain
