"""The procedure end to end on the simulated cell, checked against the simulator's ground truth.

These are the slowest tests of the suite (a few seconds of wall time each): each runs a
whole job. They use the oracle only to check results; the skills never see it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from py_trees.common import Status

from pinsert.app.jobs import load_job, run_job
from pinsert.hal.sim.oracle import oracle_for

pytestmark = pytest.mark.slow  # whole jobs on the simulated cell (pytest -m "not slow" leaves them out)

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures" / "procedure"
FORCE_LIMIT = 10.0


def _running(root, name: str) -> bool:
    return any(n.name == name and n.status == Status.RUNNING for n in root.iterate())


def _inject_once(name: str, fault: dict, seen: dict):
    """A post-tick observer that injects ``fault`` the first time skill ``name`` runs."""

    def hook(runner) -> None:
        if "done" not in seen and _running(runner.root, name):
            seen["done"] = oracle_for(runner.cell).inject(fault)
            seen["oracle"] = oracle_for(runner.cell)

    return hook


def test_demo_job_inserts_every_wire_within_tolerance(tmp_path):
    results = run_job(ROOT / "configs/jobs/demo.yaml", None, 3, tmp_path, progress=False)
    wires = results["wires"]
    assert [w["inserted"] for w in wires] == [True, True, True], wires
    for w in wires:
        # the hole's capture radius is 0.28 mm; the procedure is meant to be far inside it
        assert w["lateral_error_mm"] is not None and w["lateral_error_mm"] < 0.12, w
        assert 0.0 < w["peak_force_n"] < FORCE_LIMIT
        assert w["cycle_time_s"] > 0 and w["ticks"] > 0
    assert results["summary"]["true_peak_force_n"] < FORCE_LIMIT
    assert results["summary"]["inserted"] == 3
    # what a user finds in the output directory
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["job"] == "demo" and on_disk["seed"] == 3
    assert set(on_disk["wires"][0]) == {"wire", "hole", "entered_hole", "outcome", "inserted", "reason",
                                        "lateral_error_mm", "peak_force_n", "cycle_time_s", "ticks"}
    assert [w["entered_hole"] for w in on_disk["wires"]] == [w["hole"] for w in on_disk["wires"]]
    assert set(on_disk["summary"]) >= {"inserted", "total", "wall_time_s", "cell_time_s"}
    assert (tmp_path / "ticks.jsonl").stat().st_size > 0
    frames = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert "setup_locate_holes.png" in frames and "setup_led_touch.png" in frames
    for n, w in enumerate(wires, start=1):
        prefix = f"wire{n:02d}_hole{w['hole']}"
        assert {f"{prefix}_strip1.png", f"{prefix}_strip2.png", f"{prefix}_aligned.png"} <= set(frames)


def test_wires_go_in_back_to_front():
    job = load_job(ROOT / "configs/jobs/demo.yaml")
    # hole 12 (v = 3.6) is farthest from the camera, hole 9 (v = -8.8) nearest
    assert [w.hole for w in job.wires] == [12, 1, 9]


def test_same_seed_same_run(tmp_path):
    a = run_job(ROOT / "configs/jobs/circular7.yaml", None, 5, tmp_path / "a", progress=False, ticklog=False)
    b = run_job(ROOT / "configs/jobs/circular7.yaml", None, 5, tmp_path / "b", progress=False, ticklog=False)
    strip = [{k: v for k, v in w.items()} for w in a["wires"]]
    assert strip == b["wires"]
    assert a["summary"]["cell_time_s"] == b["summary"]["cell_time_s"]


def test_a_layout_and_a_tree_that_exist_only_as_yaml(tmp_path):
    # tests/fixtures/procedure/: a 5-way connector and a harness variant, no code
    results = run_job(FIXTURES / "job_hex5.yaml", None, 2, tmp_path, progress=False, ticklog=False)
    assert [w["hole"] for w in results["wires"]] == [1, 4]
    assert all(w["inserted"] for w in results["wires"]), results["wires"]
    assert all(w["lateral_error_mm"] < 0.15 for w in results["wires"])


def test_a_dropped_pin_takes_the_regrasp_branch(tmp_path):
    seen: dict = {}
    hook = _inject_once("descend_to_strip", {"kind": "pin_drop"}, seen)
    results = run_job(ROOT / "configs/jobs/demo.yaml", None, 1, tmp_path, progress=False, post_tick=[hook])
    assert "done" in seen
    first = results["wires"][0]
    assert first["inserted"], first  # recovered: a new pin was fetched and inserted
    assert seen["oracle"].dropped() == 1
    log = (tmp_path / "ticks.jsonl").read_text()
    assert '"Regrasp"' in log  # the branch ran (it is in the tick log)
    assert seen["oracle"].max_force() < FORCE_LIMIT


def test_a_missed_hole_is_retried_once_then_skipped_and_recorded(tmp_path):
    # the pin slips 1 mm in the grasp once over the hole's zw: every servo puts it 1 mm off (a slip before
    # strip 1 is caught there by check_bend, as a bent pin, and the pin rejected)
    seen: dict = {}
    hook = _inject_once("sidestep_to_hole", {"kind": "pin_slip", "offset": 1.0}, seen)
    results = run_job(ROOT / "configs/jobs/demo.yaml", None, 1, tmp_path, progress=False, post_tick=[hook])
    first = results["wires"][0]
    assert not first["inserted"]
    assert "force" in first["reason"] and "detent" in first["reason"], first["reason"]
    # the cell went on with the next wires
    assert all(w["inserted"] for w in results["wires"][1:]), results["wires"]
    # two insertion attempts for the skipped wire: the first and the re-servo
    assert (tmp_path / "ticks.jsonl").read_text().count("reached without a detent") >= 2
    assert seen["oracle"].max_force() < FORCE_LIMIT


def test_a_too_dark_pin_adjusts_the_light_and_goes_on(tmp_path):
    results = run_job(
        ROOT / "configs/jobs/demo.yaml", None, 0, tmp_path, progress=False,
        overrides={"sim": {"lights": {"front": {"level": 0.02}}}},
    )
    assert all(w["inserted"] for w in results["wires"]), results["wires"]
    assert "adjusted (1)" in (tmp_path / "ticks.jsonl").read_text()


def test_a_missing_connector_fails_the_job_cleanly(tmp_path):
    results = run_job(
        ROOT / "configs/jobs/demo.yaml", None, 0, tmp_path, progress=False, ticklog=False,
        overrides={"sim": {"faults": [{"kind": "connector_missing"}]}},
    )
    assert results["summary"]["inserted"] == 0
    assert all(not w["inserted"] and w["reason"] for w in results["wires"])


@pytest.mark.parametrize("job", ["rect2x6.yaml", "circular7.yaml"])
def test_other_connector_layouts(job, tmp_path):
    results = run_job(ROOT / "configs/jobs" / job, None, 4, tmp_path, progress=False, ticklog=False)
    assert all(w["inserted"] for w in results["wires"]), results["wires"]
