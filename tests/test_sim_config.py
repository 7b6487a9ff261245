"""The simulated cell's config: opens and closes cleanly, and bad numbers are located errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sim_util import SIM_YAML, open_sim

from pinsert.base.errors import ConfigError, DeviceFault
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.sim.world import World

CONNECTORS = SIM_YAML.parent.parent / "connectors"


def _write(tmp_path: Path, sim_section: str, devices_extra: str = "") -> Path:
    text = SIM_YAML.read_text()
    head, _, _ = text.partition("backends:\n")
    if devices_extra:
        head = head.replace("  camera: sim://camera\n", devices_extra)
    body = head + "backends:\n  sim:\n" + f"    connectors_dir: {CONNECTORS}\n" + sim_section
    p = tmp_path / "cell.yaml"
    p.write_text(body)
    return p


def _line_of(path: Path, needle: str) -> int:
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(needle)


def test_the_shipped_cell_opens_and_closes_twice():
    for _ in range(2):
        cell = open_sim(seed=1)
        with cell:
            cell.clock.advance(0.1)
            assert cell.camera.resolution == (320, 244)
            assert cell.platform.radius == 8.0
            assert cell.stations.poses() == cell.options["stations"]
        cell.close()  # safe twice
        with pytest.raises(DeviceFault, match="closed"):
            cell.robot.position()


def test_a_failure_halfway_closes_what_was_opened(tmp_path, monkeypatch):
    closed = []
    monkeypatch.setattr(World, "close", lambda self: closed.append(self))
    p = _write(tmp_path, "    step: 0.001\n", devices_extra="  camera: sim://robot\n")
    with pytest.raises(ConfigError) as err:
        open_cell(p, seed=0)
    assert re.match(rf"{re.escape(str(p))}:{_line_of(p, 'camera: sim://robot')}:", str(err.value))
    assert "cannot serve the 'camera' role" in str(err.value)
    assert len(closed) == 1
    monkeypatch.undo()
    with open_sim(seed=0) as cell:  # and the shipped cell still opens after it
        cell.clock.advance(0.01)


@pytest.mark.parametrize(
    ("section", "needle", "message"),
    [
        ("    robto: {}\n", "robto", r"unknown key 'robto'.*did you mean 'robot'"),
        ("    wrist:\n      x: {max_speed: -3}\n", "max_speed", r"'backends.sim.wrist.x.max_speed' must be > 0"),
        ("    platform: {radius: fast}\n", "{radius: fast}", r"must be a number, got a string"),
        ("    lights: {back: {level: 1.5}}\n", "level", r"must be in \[0, 1\]"),
        ("    camera: {focal_lenght: 50}\n", "focal_lenght", r"did you mean 'focal_length'"),
        ("    fixture: {rotation_error: [1, 2]}\n", "rotation_error", r"must be a number, got a list"),
        ("    force: {detent_drop: [0.2, 1.2]}\n", "detent_drop", r"detent_drop' must lie in \[0, 1\)"),
        ("    pin_types: {silver: {finish: chrome}}\n", "chrome", r"'silver' or 'gold'"),
        ("    faults:\n      - {kind: axis_stall, axis: robot.q}\n", "robot.q", r"must be one of robot.x"),
        ("    robot:\n      x: {limits: [5, -5]}\n", "limits", r"low <= high"),
    ],
)
def test_bad_sim_sections_are_located_config_errors(tmp_path, section, needle, message):
    p = _write(tmp_path, section)
    with pytest.raises(ConfigError, match=message) as err:
        open_cell(p, seed=0)
    assert str(err.value).startswith(f"{p}:{_line_of(p, needle)}:")


def test_bad_device_strings(tmp_path):
    p = _write(tmp_path, "    step: 0.001\n", devices_extra="  camera: sim://camera?fps=60\n")
    with pytest.raises(ConfigError, match="take no options"):
        open_cell(p)
    p = _write(tmp_path, "    step: 0.001\n", devices_extra="  camera: sim://kamera\n")
    with pytest.raises(ConfigError, match="unknown simulated device 'kamera'; use sim://camera"):
        open_cell(p)


def test_overrides_replace_config_numbers():
    with open_sim(seed=0, wrist={"x": {"max_speed": 5.0}}) as cell:
        assert cell.wrist.x.max_speed == 5.0
        assert cell.wrist.z.max_speed == 20.0


def test_the_shipped_sim_cell_writes_out_every_declared_default():
    from pinsert.base import yamlio
    from pinsert.hal.sim.params import SIM

    config = yamlio.load_mapping(SIM_YAML)
    written = SIM.read(config["backends"]["sim"], "backends.sim")
    defaults = SIM.read(yamlio.to_locdict({}, config.where()), "backends.sim")
    for key in ("camera", "render", "faults"):  # optics default in CameraModel; render is the renderer's
        written.pop(key), defaults.pop(key)
    assert written == defaults


def test_the_world_from_a_cell_file_is_the_cells_world():
    w = World.from_cell_config(SIM_YAML, seed=3)
    with open_sim(seed=3) as cell:
        assert w.params == cell.camera._world.params  # type: ignore[attr-defined]
