"""`pinsert hal check` on cells of emulators: the simulated world behind the drivers, and
free-running emulators on the wall clock."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pinsert.app import halcheck

ROOT = Path(__file__).resolve().parents[1]
SIM_OVER_DRIVERS = ROOT / "configs" / "cells" / "sim-over-drivers.yaml"



@pytest.fixture(autouse=True)
def wide_console(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "250")


def test_a_cell_is_found_by_name_on_the_search_path(capsys: pytest.CaptureFixture[str]) -> None:
    assert halcheck.main(["mock"]) == 0
    assert "hal check: " + str(ROOT / "configs" / "cells" / "mock.yaml") in capsys.readouterr().out
    assert halcheck.main(["no_such_cell"]) == 2
    assert "unknown cell 'no_such_cell'" in capsys.readouterr().out


def test_sim_over_drivers_answers_and_every_axis_moves(capsys: pytest.CaptureFixture[str]) -> None:
    assert halcheck.main([str(SIM_OVER_DRIVERS), "--move"]) == 0
    out = capsys.readouterr().out
    assert "firmware=Grbl 1.1h" in out
    assert "bus=virtual/sim-over-drivers" in out and "FingertipForce1 (0x101).Force" in out
    assert "resolution=(320, 244)" in out
    for axis in ("robot.x", "robot.y", "robot.z", "wrist.x", "wrist.z"):
        assert f"{axis}" in out
    assert out.count("moved +1.000 and back") == 5
    assert "moved +5.000 and back" in out  # the platform, in degrees
    assert "every device answered" in out


def write_video(path: Path) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 244))
    for _ in range(5):
        img = np.full((244, 320, 3), 40, np.uint8)
        cv2.circle(img, (160, 122), 20, (255, 255, 255), -1)
        writer.write(img)
    writer.release()


def wall_cell(tmp_path: Path, *, force_emulator: bool = True, robot: str = "grbl://emulator/gantry") -> Path:
    write_video(tmp_path / "replay.avi")
    channel = f"check-{tmp_path.name[-12:]}"
    canforce = "  canforce:\n    emulator: {force: 0.5, noise: 0.0}\n" if force_emulator else ""
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(
        f"""spec: 1
name: bench
clock: wall
stations: {{fixture: [0, 0, 0], feeder: [60, 40, -40], led_rest: [-60, 40, -40], safe_height: 60}}
devices:
  robot: {robot}
  wrist: grbl://emulator/effector?map=x:X,z:-Z
  platform: grbl://emulator/effector?axis=Y&beams=P,Z&radius=8
  gripper: grbl://emulator/effector?output=flood&settle=0.01
  front_light: grbl://emulator/effector?output=spindle
  back_light: grbl://emulator/gantry?output=flood
  force1: canforce://virtual/{channel}?sensor=1&timeout=0.2
  force2: canforce://virtual/{channel}?sensor=2&timeout=0.2
  camera: cv://replay.avi?loop=true
  stations: mock://stations
backends:
  grbl:
    emulators:
      gantry: {{}}
      effector: {{settings: {{110: 1200, 111: 3000, 112: 1200}}}}
    axes:
      wrist.x: {{limits: [-30, 30]}}
      wrist.z: {{limits: [-30, 30]}}
{canforce}"""
    )
    return cfg


@pytest.mark.slow  # wall-clock emulators
def test_free_running_emulators_on_the_wall_clock(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert halcheck.main([str(wall_cell(tmp_path)), "--move"]) == 0
    out = capsys.readouterr().out
    assert "+0.500 N" in out
    assert "kind=replay file" in out and "resolution=320x244" in out
    assert out.count("and back") == 6


@pytest.mark.slow  # wall-clock emulators
def test_the_first_silent_device_is_named_and_the_exit_status_is_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert halcheck.main([str(wall_cell(tmp_path, force_emulator=False))]) == 1
    out = capsys.readouterr().out
    assert "FAIL force1: does not answer" in out
    assert "no FingertipForce1 frame" in out


def test_a_controller_that_cannot_be_opened_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = wall_cell(tmp_path, robot="grbl:///dev/ttyNOPE0")
    assert halcheck.main([str(cfg)]) == 1
    out = capsys.readouterr().out
    assert "FAIL robot: does not answer" in out and "/dev/ttyNOPE0" in out


def test_a_bad_config_is_exit_2_with_its_location(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = wall_cell(tmp_path, robot="grbl://emulator/gantry?map=x:X,y:Q,z:Z")
    assert halcheck.main([str(cfg)]) == 2
    out = capsys.readouterr().out
    assert "bench.yaml:6:" in out and "option 'map' must look like x:X,y:X,z:X" in out
