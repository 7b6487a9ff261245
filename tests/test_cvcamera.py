"""The OpenCV camera driver on a video file written in the test (a replay camera)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pinsert.base import yamlio
from pinsert.base.clock import SimClock
from pinsert.base.errors import ConfigError, DeviceFault, DeviceNotFound, DeviceTimeout, Location
from pinsert.hal.cellconfig import OpenContext, parse_device_url
from pinsert.hal.drivers.cvcamera import CvCamera, CvCameraBackend, to_grey


def write_video(path: Path, frames: int = 10, fps: float = 30.0, black_from: int | None = None) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (320, 244))
    assert writer.isOpened()
    for k in range(frames):
        img = np.zeros((244, 320, 3), np.uint8)
        if black_from is None or k < black_from:
            cv2.rectangle(img, (10 + 20 * k, 100), (30 + 20 * k, 140), (255, 255, 255), -1)  # a bar that moves
        writer.write(img)
    writer.release()
    return path


def bar_x(image: np.ndarray) -> float:
    cols = np.nonzero(image.max(axis=0) > 128)[0]
    return float(cols.mean())


def test_to_grey_handles_colour_grey_and_16_bit() -> None:
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 2] = 255  # red
    assert to_grey(bgr).dtype == np.uint8 and to_grey(bgr).shape == (2, 2)
    assert to_grey(np.full((2, 2), 65535, np.uint16)).max() == 255
    assert to_grey(np.zeros((2, 2, 1), np.uint8)).shape == (2, 2)


def test_a_video_file_replays_on_the_cell_clock(tmp_path: Path) -> None:
    clock = SimClock()
    cam = CvCamera("camera", str(write_video(tmp_path / "run.avi")), clock)
    try:
        assert cam.resolution == (320, 244)
        assert cam.frame_rate == pytest.approx(30.0)
        first = cam.latest()
        assert first.image.dtype == np.uint8 and first.image.shape == (244, 320)
        clock.advance(3.5 / 30)  # frames 0..2 complete
        f = cam.latest()
        assert f.number == 2
        assert f.timestamp == pytest.approx(3 / 30)
        assert bar_x(f.image) == pytest.approx(20 + 40, abs=2)  # the bar of frame 2
        assert cam.latest().number == 2  # no new frame until the next period
        clock.advance(1 / 30)
        assert cam.latest().number == 3
        clock.advance(1.0)
        with pytest.raises(DeviceTimeout, match="ended after 10 frames"):
            cam.latest()
        assert cam.describe()["resolution"] == "320x244"
    finally:
        cam.close()
        cam.close()


def test_looping_replay_and_software_exposure(tmp_path: Path) -> None:
    clock = SimClock()
    cam = CvCamera("camera", str(write_video(tmp_path / "run.avi", frames=4)), clock, loop=True)
    try:
        clock.advance(5.5 / 30)  # frame 4 -> frame 0 of the second pass
        f = cam.latest()
        assert bar_x(f.image) == pytest.approx(20, abs=2)
        bright = float(f.image.max())
        cam.set_exposure(0.5)
        assert cam.exposure() == 0.5
        assert float(cam.latest().image.max()) == pytest.approx(bright * 0.5, abs=3)
    finally:
        cam.close()


def test_black_frames_are_refused(tmp_path: Path) -> None:
    clock = SimClock()
    cam = CvCamera("camera", str(write_video(tmp_path / "dark.avi", black_from=2)), clock)
    try:
        cam.latest()
        clock.advance(3.5 / 30)
        with pytest.raises(DeviceFault, match="black frame 2"):
            cam.latest()
    finally:
        cam.close()


def test_missing_and_unreadable_sources(tmp_path: Path) -> None:
    with pytest.raises(DeviceNotFound, match="no such file"):
        CvCamera("camera", str(tmp_path / "nothing.avi"), SimClock())
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video")
    with pytest.raises(DeviceNotFound, match=r"junk\.avi"):
        CvCamera("camera", str(junk), SimClock())


def test_backend_opens_relative_files_and_checks_options(tmp_path: Path) -> None:
    write_video(tmp_path / "run.avi")
    cfg = tmp_path / "cell.yaml"
    d = yamlio.loads("{}")
    ctx = OpenContext(cfg, d, SimClock(), 0, d)
    backend = CvCameraBackend(ctx)
    cam = backend.open("camera", parse_device_url("cv://run.avi", Location(str(cfg), 3, 11)))
    try:
        assert cam.describe()["kind"] == "replay file"
    finally:
        cam.close()
    with pytest.raises(ConfigError, match=r"cell.yaml:3:11: unknown OpenCV capture backend 'nope'"):
        backend.open("camera", parse_device_url("cv://run.avi?backend=nope", Location(str(cfg), 3, 11)))
    with pytest.raises(ConfigError, match="only opens the camera"):
        backend.open("robot", parse_device_url("cv://0", Location(str(cfg), 4, 1)))
    for option, message in (
        ("black_level=300", r"option 'black_level' must be in \[0, 255\], got 300"),
        ("timeout=5", r"option 'timeout' must be in \(0, 1\], got 5"),  # safety.max_device_timeout_s
        ("fps=inf", "option 'fps' must be a finite number, got 'inf'"),
        ("width=0", r"option 'width' must be in \[1, 16384\], got 0"),
    ):
        with pytest.raises(ConfigError, match=rf"cell.yaml:3:11: {message}"):
            backend.open("camera", parse_device_url(f"cv://run.avi?{option}", Location(str(cfg), 3, 11)))
