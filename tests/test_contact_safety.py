"""The force limit on every move (issue 17, section 3): the contact guard, the speed bound, the job checks."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from pinsert.app.jobs import check_job_against_cell, load_job
from pinsert.base.errors import ConfigError
from pinsert.hal.safety import ContactGuard, UnexpectedContact, approach_speed_limit, stop_distance

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ the speed bound
def test_speed_bound_stops_exactly_at_the_limit():
    # without braking: the brief's bound (limit - trip) / (k (latency + tick))
    assert approach_speed_limit(10.0, 8.5, 20.0, 0.004, 0.001) == pytest.approx(15.0)
    assert approach_speed_limit(10.0, 1.0, 20.0, 0.004, 0.001) == pytest.approx(90.0)
    # with braking, the force at the bound is the limit exactly
    v = approach_speed_limit(10.0, 1.0, 20.0, 0.004, 0.001, 2000.0)
    assert 1.0 + 20.0 * stop_distance(v, 0.004, 0.001, 2000.0) == pytest.approx(10.0)
    assert v == pytest.approx(33.59, abs=0.01)
    with pytest.raises(ValueError):
        approach_speed_limit(10.0, 10.0, 20.0, 0.004, 0.001)


# ------------------------------------------------------------------ the contact guard
class _Gauge:
    def __init__(self, force: float) -> None:
        self.force = force

    def latest(self) -> SimpleNamespace:
        return SimpleNamespace(force=self.force)


class _Node:
    def __init__(self, name: str, running: bool, expects: bool = False) -> None:
        self.name = name
        self.children: list[_Node] = []
        self.status = SimpleNamespace(value="RUNNING" if running else "SUCCESS")
        self.EXPECTS_CONTACT = expects


def _runner(*leaves: _Node, ticks: int = 41) -> SimpleNamespace:
    root = _Node("root", True)
    root.children = list(leaves)
    return SimpleNamespace(root=SimpleNamespace(iterate=lambda: [root, *leaves]), ticks=ticks)


def _cell(force: float) -> SimpleNamespace:
    stops: list[int] = []
    return SimpleNamespace(forces=[_Gauge(force / 2), _Gauge(force / 2)], stop_all=lambda: stops.append(1),
                           stops=stops)


def test_contact_during_a_move_that_expects_none_stops_everything_and_says_so():
    cell = _cell(9.4)
    guard = ContactGuard(cell)
    with pytest.raises(UnexpectedContact) as exc:
        guard(_runner(_Node("move_above_reference", True), _Node("led_touch", False, expects=True)))
    assert str(exc.value) == "unexpected contact: 9.4 N during move_above_reference at tick 42"
    assert cell.stops == [1]
    # latched: every later tick stops again, with the same reason
    cell.forces[0].force = 0.0
    cell.forces[1].force = 0.0
    with pytest.raises(UnexpectedContact, match="at tick 42"):
        guard(_runner(_Node("retract", True, expects=True)))
    assert cell.stops == [1, 1]


def test_contact_is_allowed_while_a_skill_that_expects_it_runs():
    cell = _cell(5.0)
    guard = ContactGuard(cell)
    guard(_runner(_Node("insert_to_detent", True, expects=True)))
    assert cell.stops == [] and guard.tripped is None


def test_noise_is_not_contact():
    cell = _cell(0.3)
    ContactGuard(cell)(_runner(_Node("advance_to_strip", True)))
    assert cell.stops == []


def test_the_guard_refuses_a_threshold_that_cannot_trip():
    with pytest.raises(ConfigError):
        ContactGuard(_cell(0.0), threshold=math.inf)


# ------------------------------------------------------------------ jobs checked when they load
def _job(tmp_path: Path, text: str, layout: str | None = None) -> Path:
    if layout is not None:
        (tmp_path / "conn.yaml").write_text(layout)
    p = tmp_path / "job.yaml"
    p.write_text(text)
    return p


_JOB = """pinsert_job: 1
job: t
connector: {connector}
pin: {{type: {pin}, protrusion_mm: [{lo}, {hi}]}}
wires:
  - {{wire: W1, hole: {hole}}}
"""


def _feeder_cell(types: dict[str, tuple[float, float]]) -> SimpleNamespace:
    return SimpleNamespace(stations=SimpleNamespace(pin_types=lambda: types))


def test_a_job_whose_length_range_misses_the_feeders_is_refused_at_its_line(tmp_path):
    job = load_job(_job(tmp_path, _JOB.format(connector="circular13", pin="silver_064", lo=2, hi=5, hole=1)))
    with pytest.raises(ConfigError) as exc:
        check_job_against_cell(job, _feeder_cell({"silver_064": (10.0, 40.0)}))
    assert "job.yaml:4:" in str(exc.value)
    assert "does not contain the feeder's range for silver_064 [10, 40] mm" in str(exc.value)


def test_a_pin_type_the_feeder_lacks_is_refused(tmp_path):
    job = load_job(_job(tmp_path, _JOB.format(connector="circular13", pin="copper_1", lo=10, hi=40, hole=1)))
    with pytest.raises(ConfigError, match=r"pin type 'copper_1' is not at the cell's feeder \(it has: silver_064\)"):
        check_job_against_cell(job, _feeder_cell({"silver_064": (10.0, 40.0)}))


def test_the_default_job_fits_the_simulated_feeder():
    from pinsert.hal.cellconfig import open_cell

    job = load_job(ROOT / "configs/jobs/demo.yaml")
    with open_cell(ROOT / "configs/cells/sim.yaml", seed=0) as cell:
        check_job_against_cell(job, cell)


@pytest.mark.parametrize(("edit", "message"), [
    ((r"\[1, 0.0, 0.0\]", "[1, 14.0, 0.0]"), "hole 1 of connector .* does not lie on its face"),
    ((r"\[1, 0.0, 0.0\]", "[1, 0.0, 4.5]"), "hole 1 of connector .* overlaps hole"),
])
def test_a_hole_off_the_face_or_overlapping_is_refused_at_the_wire(tmp_path, edit, message):
    import re

    src = (ROOT / "configs/connectors/circular13.yaml").read_text()
    changed = re.sub(edit[0], edit[1], src, count=1)
    assert changed != src, "the test's layout edit did not apply"
    p = _job(tmp_path, _JOB.format(connector="conn.yaml", pin="silver_064", lo=10, hi=40, hole=1), changed)
    with pytest.raises(ConfigError, match=message) as exc:
        load_job(p)
    assert "job.yaml:6:" in str(exc.value)


def test_a_stiffer_face_measured_at_the_led_touch_slows_the_approach(mock_cell):
    from dataclasses import replace

    from pinsert.hal.mock import setup_skill
    from pinsert.skills import MoveAboveReference
    from pinsert.skills.types import ImageGains, Reference

    ref = Reference(image=(160.0, 150.0), axis_x=0.0, axis_z=0.0, contact_y=32.0, strip_offset_px=30.0,
                    gains=ImageGains(9.6, 4.0, 11.0), taught_at=0.0)
    skill = setup_skill(MoveAboveReference(), mock_cell, inputs={"reference": ref})
    declared = skill.contact_speed_limit(ref=ref)  # nothing measured: the declared bounds (25 N/mm, 5 ms)
    assert declared == pytest.approx(approach_speed_limit(10.0, 1.0, 25.0, 0.005, 0.001, 2000.0))
    softer = skill.contact_speed_limit(ref=replace(ref, stiffness_n_per_mm=20.3, stop_time_s=0.0046))
    assert softer == pytest.approx(declared)  # never faster than the declared bound
    stiffer = skill.contact_speed_limit(ref=replace(ref, stiffness_n_per_mm=100.0, stop_time_s=0.012))
    assert stiffer == pytest.approx(approach_speed_limit(10.0, 1.0, 100.0, 0.012, 0.001, 2000.0))
    assert stiffer < declared / 3
