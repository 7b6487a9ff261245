"""Cameras through OpenCV's ``VideoCapture``: a device index, a video file, or a stream URL.

Device strings::

    camera: cv://0?width=320&height=244&fps=30&exposure=-6&gain=0
    camera: cv:///data/run1.avi?loop=true          # a replay camera
    camera: cv://rtsp://cam.local/stream1

The options (``width``, ``height``, ``fps``, ``exposure``, ``gain``, ``timeout``,
``black_level``, ``loop``, ``backend``) are declared once in :data:`DEVICE_OPTIONS`: their
defaults, bounds and meanings are there and in ``docs/formats.md``.

Frames are converted to 8-bit grey and stamped with the cell clock. A live device is read by
a thread that keeps the newest frame; a video file is a replay camera whose frame ``k`` is
available from time ``(k + 1) / fps`` of the cell clock (so it replays deterministically on a
simulated clock, and in real time on the wall clock). Exposure and gain on a file are applied
in software (relative scaling), so a replay still answers to the vision's exposure control.
"""

from __future__ import annotations

import logging
import math
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from pinsert.base.errors import DeviceFault, DeviceNotFound, DeviceTimeout
from pinsert.base.schema import OPTIONAL, Boolean, Integer, Number, Schema, Section, String
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext, cell_safety
from pinsert.hal.drivers.links import url_option
from pinsert.hal.interfaces import Camera, Device, Frame

log = logging.getLogger(__name__)

DEVICE_OPTIONS = Section(
    {
        "width": Integer(OPTIONAL, min=1, max=16384, unit="px",
                         doc="asked of the device (what it delivers is read back)"),
        "height": Integer(OPTIONAL, min=1, max=16384, unit="px", doc="asked of the device"),
        "fps": Number(OPTIONAL, gt=0, max=10000, unit="Hz", doc="asked of the device; a file's own rate otherwise"),
        "exposure": Number(OPTIONAL, min=-1e6, max=1e6, doc="raw CAP_PROP_EXPOSURE, where the device offers it"),
        "gain": Number(OPTIONAL, min=-1e6, max=1e6, doc="raw CAP_PROP_GAIN, where the device offers it"),
        "timeout": Number(OPTIONAL, gt=0, max=60, unit="s",
                          doc="an older newest frame is a DeviceTimeout (default 3 frame periods; at most the "
                              "cell's safety.max_device_timeout_s)"),
        "black_level": Integer(8, min=0, max=255, doc="a frame whose brightest pixel is at or below it is black"),
        "loop": Boolean(False, doc="files: start over at the end"),
        "backend": String("", doc="an OpenCV capture API (V4L2, FFMPEG, GSTREAMER, ...); any when empty"),
    },
    doc="the options of a cv:// device string",
)
"""Every option of a ``cv://SOURCE?OPTION=VALUE&...`` device string."""

CV_DEVICE = Schema(
    "cv:// device options", DEVICE_OPTIONS,
    doc="The options after ``?`` of a ``cv://INDEX``, ``cv://FILE`` or ``cv://URL`` camera "
        "(``cv://0?width=320&height=244&fps=30``).",
)
"""The device string's options, for the docs."""


def to_grey(image: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
    """Convert an OpenCV frame (BGR, BGRA, grey; 8 or 16 bit) to 8-bit grey."""
    img = image
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


class CvCamera(Camera):
    """A camera read through ``cv2.VideoCapture``.

    Args:
        name: Device name.
        source: Device index, file path or URL.
        clock: The cell clock.
        width: Requested width (None: the device's).
        height: Requested height.
        fps: Requested frame rate (files: their own rate unless given).
        exposure: Raw ``CAP_PROP_EXPOSURE`` to set, or None.
        gain: Raw ``CAP_PROP_GAIN`` to set, or None.
        timeout: Oldest acceptable newest-frame age (s); default 3 frame periods.
        black_level: Frames whose brightest pixel is at or below this are refused.
        loop: Replay a file from the start when it ends.
        api: OpenCV capture API preference (``cv2.CAP_ANY`` by default).
    """

    def __init__(
        self,
        name: str,
        source: int | str,
        clock: Any,
        *,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        exposure: float | None = None,
        gain: float | None = None,
        timeout: float | None = None,
        black_level: int = 8,
        loop: bool = False,
        api: int = cv2.CAP_ANY,
    ) -> None:
        self.name = name
        self._source = source
        self._clock = clock
        self._file = isinstance(source, str) and Path(source).is_file()
        self._cap = cv2.VideoCapture(source, api)
        if not self._cap.isOpened():
            self._cap.release()
            hint = "no such file" if isinstance(source, str) and "://" not in source and not self._file else \
                "OpenCV could not open it (device busy or absent, codec or backend missing?)"
            raise DeviceNotFound(name, f"cannot open video source {source!r}: {hint}")
        if width:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps and not self._file:
            self._cap.set(cv2.CAP_PROP_FPS, fps)
        self._raw_exposure = exposure
        self._raw_gain = gain
        if exposure is not None and not self._file and not self._cap.set(cv2.CAP_PROP_EXPOSURE, exposure):
            log.warning("%s: the device does not take CAP_PROP_EXPOSURE", name)
        if gain is not None and not self._file and not self._cap.set(cv2.CAP_PROP_GAIN, gain):
            log.warning("%s: the device does not take CAP_PROP_GAIN", name)
        device_fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self._fps = float(fps or device_fps or 30.0)
        self._frame_count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if self._file else 0
        self._timeout = timeout if timeout is not None else 3.0 / self._fps
        self._black = black_level
        self._loop = loop
        self._exposure = 1.0
        self._gain = 1.0
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._error: str | None = None
        self._read_index = -1  # files: index of the last frame decoded
        self._number = -1
        self._running = False
        self._thread: threading.Thread | None = None
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise DeviceNotFound(name, f"video source {source!r} opened but delivers no frames")
        grey = to_grey(first)
        self._size = (int(grey.shape[1]), int(grey.shape[0]))
        if width and height and self._size != (width, height):
            log.warning("%s: asked for %dx%d, the device delivers %dx%d", name, width, height, *self._size)
        if self._file:
            self._read_index = 0
            self._file_frame = grey
            self._t0 = float(clock.now())
        else:
            self._store(grey)
            self._running = True
            self._thread = threading.Thread(target=self._run, name=f"cv-camera {source}", daemon=True)
            self._thread.start()

    # -- live devices ------------------------------------------------------------------------

    def _store(self, grey: npt.NDArray[np.uint8]) -> None:
        with self._lock:
            self._number += 1
            self._latest = Frame(grey, float(self._clock.now()), self._number)

    def _run(self) -> None:
        failures = 0
        while self._running:
            ok, image = self._cap.read()
            if not ok or image is None:
                failures += 1
                if failures >= 10:
                    self._error = f"video source {self._source!r} stopped delivering frames"
                    threading.Event().wait(0.05)
                continue
            failures = 0
            self._error = None
            self._store(to_grey(image))

    # -- files -------------------------------------------------------------------------------

    def _replay(self) -> Frame:
        now = float(self._clock.now()) - self._t0
        k = math.floor(now * self._fps + 1e-9) - 1  # frame k is complete at (k + 1) / fps
        if k < 0:
            k = 0
        if self._frame_count and k >= self._frame_count and not self._loop:
            raise DeviceTimeout(self.name, f"replay of {self._source!r} ended after {self._frame_count} frames")
        target = k % self._frame_count if self._frame_count else k
        if target < self._read_index:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._read_index = -1
        while self._read_index < target:
            ok, image = self._cap.read()
            if not ok or image is None:
                if self._loop and self._read_index >= 0:
                    self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    self._read_index = -1
                    target = 0
                    continue
                raise DeviceTimeout(self.name, f"replay of {self._source!r} has no frame {target}")
            self._read_index += 1
            self._file_frame = to_grey(image)
        if self._number != k:
            self._number = k
            image = self._file_frame
            scale = self._exposure * self._gain
            if scale != 1.0:
                image = np.clip(image.astype(np.float32) * scale, 0, 255).astype(np.uint8)
            self._latest = Frame(image, self._t0 + (k + 1) / self._fps, k)
        assert self._latest is not None
        return self._latest

    # -- Camera ------------------------------------------------------------------------------

    @property
    def frame_rate(self) -> float:
        """Frames per second."""
        return self._fps

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` delivered."""
        return self._size

    def latest(self) -> Frame:
        """The newest frame; DeviceTimeout if none is fresh, DeviceFault if it is black."""
        if self._file:
            frame = self._replay()
        else:
            if self._error is not None:
                raise DeviceTimeout(self.name, self._error)
            with self._lock:
                frame_or_none = self._latest
            if frame_or_none is None:
                raise DeviceTimeout(self.name, "no frame yet")
            frame = frame_or_none
            age = float(self._clock.now()) - frame.timestamp
            if age > self._timeout:
                raise DeviceTimeout(self.name, f"newest frame is {age * 1e3:.0f} ms old (limit "
                                               f"{self._timeout * 1e3:.0f} ms)")
        if int(frame.image.max()) <= self._black:
            raise DeviceFault(self.name, f"black frame {frame.number} (brightest pixel <= {self._black}): "
                                         "lens cap, lights off, or exposure far too short?")
        return frame

    def set_exposure(self, exposure: float) -> None:
        """Relative exposure: scales the raw device exposure (files: the pixel values)."""
        self._exposure = max(0.01, float(exposure))
        if not self._file and self._raw_exposure is not None:
            self._cap.set(cv2.CAP_PROP_EXPOSURE, self._raw_exposure * self._exposure)
        self._number = -2 if self._file else self._number

    def exposure(self) -> float:
        """The relative exposure in use."""
        return self._exposure

    def set_gain(self, gain: float) -> None:
        """Relative gain (as exposure)."""
        self._gain = max(0.01, float(gain))
        if not self._file and self._raw_gain is not None:
            self._cap.set(cv2.CAP_PROP_GAIN, self._raw_gain * self._gain)
        self._number = -2 if self._file else self._number

    def describe(self) -> dict[str, Any]:
        """Source, resolution, frame rate."""
        return {
            "name": self.name,
            "backend": "cv",
            "source": str(self._source),
            "kind": "replay file" if self._file else "device",
            "resolution": f"{self._size[0]}x{self._size[1]}",
            "fps": self._fps,
            "api": self._cap.getBackendName() if hasattr(self._cap, "getBackendName") else "?",
        }

    def close(self) -> None:
        """Stop the reader and release the capture. Safe twice."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._cap.release()


class CvCameraBackend(Backend):
    """Opens ``cv://INDEX``, ``cv:///path/to/file`` or ``cv://URL`` cameras."""

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open the camera."""
        if role != "camera":
            raise url.error(f"the cv backend only opens the camera, not '{role}'")
        target = url.target
        if not target:
            raise url.error("expected cv://INDEX, cv:///path/to/video.avi or cv://rtsp://host/stream")
        source: int | str = int(target) if target.isdigit() else target
        if isinstance(source, str) and "://" not in source and not Path(source).is_absolute():
            source = str(((url.location and Path(url.location.file).parent) or Path()) / source)
        api: int = cv2.CAP_ANY
        def opt(name: str) -> Any:
            return url_option(url, DEVICE_OPTIONS, name)

        api_name = opt("backend")
        if api_name:
            found = getattr(cv2, f"CAP_{api_name.upper()}", None)
            if not isinstance(found, int):
                raise url.error(f"unknown OpenCV capture backend '{api_name}' (e.g. V4L2, FFMPEG, GSTREAMER)")
            api = found
        limit = cell_safety(self.ctx.config).max_device_timeout_s
        timeout = url_option(url, DEVICE_OPTIONS, "timeout", Number(OPTIONAL, gt=0, max=limit, unit="s"))
        return CvCamera(
            role, source, self.ctx.clock,
            width=opt("width"), height=opt("height"), fps=opt("fps"), exposure=opt("exposure"),
            gain=opt("gain"), timeout=timeout, black_level=opt("black_level"), loop=opt("loop"), api=api,
        )
