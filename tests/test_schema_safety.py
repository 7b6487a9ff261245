"""Issue 12: safety parameters that cannot be switched off by a typo (through ``pinsert run``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sim_util import SIM_YAML

from pinsert.app.cli import main
from pinsert.base.errors import ConfigError, Location
from pinsert.hal.cellconfig import open_cell, parse_device_url
from pinsert.hal.safety import ForceWatchdog

MOCK_YAML = SIM_YAML.parent / "mock.yaml"
CONNECTORS = SIM_YAML.parent.parent / "connectors"


def _cell(tmp_path: Path, old: str, new: str, base: Path = SIM_YAML) -> Path:
    text = base.read_text().replace("connectors_dir: ../connectors", f"connectors_dir: {CONNECTORS}")
    assert old in text
    p = tmp_path / "cell.yaml"
    p.write_text(text.replace(old, new, 1))
    return p


def _where(path: Path, needle: str) -> str:
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return f"{path}:{i}:{line.index(needle) + 1}:"
    raise AssertionError(needle)


BAD = [".nan", ".inf", "1000000.0", "ten", "-10.0"]
WHY = {
    ".nan": "must be a finite number, got nan",
    ".inf": "must be a finite number, got inf",
    "1000000.0": "must be in (0, ",
    "ten": "must be a number, got a string 'ten'",
    "-10.0": "must be in (0, ",
}


@pytest.mark.parametrize("value", BAD)
def test_a_bad_force_limit_stops_pinsert_run_with_exit_2_and_its_location(tmp_path, capsys, value):
    p = _cell(tmp_path, "  force_limit_n: 10.0 ", f"  force_limit_n: {value} ")
    assert main(["run", "demo", "--cell", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{_where(p, value)} 'safety.force_limit_n' {WHY[value]}" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("value", BAD)
def test_a_bad_tick_rate_stops_pinsert_run_with_exit_2_and_its_location(tmp_path, capsys, value):
    p = _cell(tmp_path, "tick_hz: 1000 ", f"tick_hz: {value} ")
    assert main(["run", "demo", "--cell", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{_where(p, value)} 'tick_hz' {WHY[value]}" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("  force_limit_n: 10.0 ", "  force_limit_n: 22.0 ",
         r"'safety.force_limit_n' 22 N is above the force sensors' range \('safety.sensor_range_n': 20 N\)"),
        ("  sensor_range_n: 20.0 ", "  sensor_range_n: 50.0 ", None),
        ("  hardware_rating_n: 25.0 ", "  hardware_rating_n: 8.0 ",
         r"'safety.force_limit_n' 10 N is above the hardware's rating \('safety.hardware_rating_n': 8 N\)"),
        ("tick_hz: 1000 ", "tick_hz: 50 ", r"'tick_hz' must be at least 'safety.min_watchdog_hz' \(100 Hz\)"),
        ("  trip_fraction: 0.85 ", "  trip_fraction: .nan ", r"'safety.trip_fraction' must be a finite number"),
        ("      timeout: 0.1 ", "      timeout: 5.0 ",
         r"'backends.sim.camera.timeout' 5 s is longer than 'safety.max_device_timeout_s' \(1 s\)"),
        ("options:  ", "options:\n  force_limit_n: 10.0\n  other:  ",
         r"'options.force_limit_n' is now 'safety.force_limit_n'"),
    ],
)
def test_the_safety_section_bounds_each_other(tmp_path, old, new, message):
    p = _cell(tmp_path, old, new)
    if message is None:  # a wider sensor range alone is fine
        with open_cell(p, seed=0) as cell:
            assert cell.options["safety"].sensor_range_n == 50.0
        return
    with pytest.raises(ConfigError, match=message) as err:
        open_cell(p, seed=0)
    assert re.match(rf"{re.escape(str(p))}:\d+:\d+: ", str(err.value))


def test_the_watchdog_reads_the_safety_section(tmp_path):
    p = _cell(tmp_path, "safety: {force_limit_n: 10.0,", "safety: {force_limit_n: 6.0, trip_fraction: 0.5,", MOCK_YAML)
    with open_cell(p, seed=0) as cell:
        dog = ForceWatchdog(cell)
        assert (dog.limit, dog.trip) == (6.0, 3.0)
        assert cell.options["force_limit_n"] == 6.0  # what the skills read
        cell.options["safety"]["force_limit_n"] = float("nan")  # whatever made the cell
        with pytest.raises(ConfigError, match="finite force limit"):
            ForceWatchdog(cell)


@pytest.mark.parametrize("text", ["nan", "inf", "-inf"])
def test_url_options_must_be_finite(text):
    url = parse_device_url(f"grbl://emulator/robot?timeout={text}", Location("c.yaml", 3, 10))
    with pytest.raises(ConfigError, match=rf"c.yaml:3:10: option 'timeout' must be a finite number, got '{text}'"):
        url.option("timeout", float)


def test_a_backend_reads_a_timeout_bounded_by_the_safety_section(tmp_path):
    from pinsert.base import yamlio
    from pinsert.hal.cellconfig import OpenContext

    p = _cell(tmp_path, "  max_device_timeout_s: 1.0 ", "  max_device_timeout_s: 0.5 ")
    config = yamlio.load_mapping(p)
    ctx = OpenContext(p, config, None, 0, config["backends"]["sim"])
    where = Location(str(p), 20, 3)
    assert ctx.timeout_option(parse_device_url("grbl://x/y?timeout=0.25", where), 0.2) == 0.25
    assert ctx.timeout_option(parse_device_url("grbl://x/y", where), 0.2) == 0.2
    for text, why in (("nan", "finite"), ("2", r"in \(0, 0.5\]"), ("-1", r"in \(0, 0.5\]"), ("soon", "a number")):
        message = rf"{re.escape(str(where))}: option 'timeout' must be (a )?{why}.*\(in 'grbl"
        with pytest.raises(ConfigError, match=message):
            ctx.timeout_option(parse_device_url(f"grbl://x/y?timeout={text}", where), 0.2)


def test_a_nan_timeout_in_a_grbl_device_string_is_refused_at_its_line(tmp_path):
    drivers = SIM_YAML.parent / "sim-over-drivers.yaml"
    robot = "robot: grbl://emulator/robot?map=x:X,y:Y,z:Z"
    p = _cell(tmp_path, robot, robot + "&timeout=nan", drivers)
    with pytest.raises(ConfigError, match=r"option 'timeout' must be a finite number, got 'nan'") as err:
        open_cell(p, seed=0)
    assert str(err.value).startswith(_where(p, "grbl://emulator/robot"))


@pytest.mark.parametrize("key", ["contact_stiffness_n_per_mm", "stop_latency_s", "stop_decel_mm_s2"])
def test_a_contact_bound_left_in_options_is_refused_not_ignored(tmp_path, key):
    cell = _cell(tmp_path, "options:                  # free-form settings the skills read",
                 f"options:\n  {key}: 1.0")
    with pytest.raises(ConfigError, match=f"'options.{key}' is now 'safety.{key}'") as exc:
        open_cell(cell, seed=0)
    assert str(exc.value).startswith(_where(cell, f"  {key}: 1.0")[:-3])  # FILE:LINE of the options entry


@pytest.mark.parametrize(("key", "value"), [("stop_latency_s", ".nan"), ("contact_stiffness_n_per_mm", "0"),
                                            ("stop_decel_mm_s2", "-5")])
def test_the_contact_bounds_are_checked_in_the_safety_section(tmp_path, key, value):
    cell = _cell(tmp_path, "  surface_zone_mm: 5.0", f"  {key}: {value}\n  surface_zone_mm: 5.0")
    text = cell.read_text().splitlines()
    text = [line for line in text if not (line.strip().startswith(f"{key}:") and value not in line)]
    cell.write_text("\n".join(text) + "\n")
    with pytest.raises(ConfigError, match=f"'safety.{key}' must be"):
        open_cell(cell, seed=0)


def test_the_surface_speed_ceiling_caps_every_near_surface_approach(mock_cell):
    from pinsert.hal.mock import setup_skill
    from pinsert.hal.safety import approach_speed_limit
    from pinsert.skills import MoveAboveReference

    skill = setup_skill(MoveAboveReference(), mock_cell)
    physics = approach_speed_limit(10.0, 1.0, 25.0, 0.005, 0.001, 2000.0)
    safety = mock_cell.options.setdefault("safety", {})
    safety["surface_speed_mm_s"] = 100.0
    assert skill.contact_speed_limit() == pytest.approx(physics)  # the physics bound binds
    safety["surface_speed_mm_s"] = 3.0
    assert skill.contact_speed_limit() == pytest.approx(3.0)  # an operator's lower ceiling binds
    safety.update(surface_speed_mm_s=100.0, stop_latency_s=0.05)
    assert skill.contact_speed_limit() < physics / 3  # the declared stop latency is read from safety:
