"""Issue 17, section 4: the trials' wider world (variations, their sim overrides) and the summary split by them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pinsert.app import trials
from pinsert.app.trials import stats, variations
from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Lights, Renderer, Scene
from pinsert.perception.connector import find_connector, load_connector

OLD = ("light_level", "light_direction", "finish", "pin_length", "frame_rate")
NEW = ("noise", "defocus", "light_ratio", "panel", "opening_depth", "chamfer", "bent_pin")
RANGES = {"noise": (0.0, 4.0), "defocus": (0.0, 1.5), "light_ratio": (0.25, 4.0), "panel": (0.1, 1.0),
          "opening_depth": (0.0, 1.0), "chamfer": (0.0, 0.3), "bent_pin": (-0.5, 0.5)}


def _specs(tmp_path: Path, n: int = 200, vary: tuple[str, ...] | None = None) -> list[trials.TrialSpec]:
    return trials.make_specs(n, 2026, vary if vary is not None else tuple(trials.VARIATIONS), tmp_path)


def test_the_new_variations_are_declared_after_the_old_ones_and_parse_vary_knows_them() -> None:
    assert tuple(trials.VARIATIONS) == OLD + NEW
    assert trials.parse_vary(",".join(NEW)) == NEW
    assert trials.parse_vary(None) == OLD + NEW


def test_samples_lie_in_their_ranges_and_the_chamfer_is_sometimes_none(tmp_path: Path) -> None:
    specs = _specs(tmp_path)
    for name, (lo, hi) in RANGES.items():
        vals = [s.values[name] for s in specs]
        assert all(lo <= v <= hi for v in vals), name
        assert max(vals) - min(vals) > 0.6 * (hi - lo), name  # spread over the range
    none = sum(s.values["chamfer"] == 0.0 for s in specs)
    assert 20 <= none <= 60  # 1 in 5 of 200
    ratios = [s.values["light_ratio"] for s in specs]
    assert 0.3 < sum(r < 1.0 for r in ratios) / len(ratios) < 0.7  # log-uniform: as many below 1 as above


def test_the_old_variations_draw_what_they_drew_before_the_new_ones(tmp_path: Path) -> None:
    """Appended variations leave a seed's earlier trials as they were (holes and old values)."""
    for spec in _specs(tmp_path, 20):
        rng = np.random.default_rng(np.random.SeedSequence([2026, spec.index, 1]))
        assert int(rng.choice(trials.HOLES)) == spec.hole
        for name in OLD:
            assert trials.VARIATIONS[name].sample(rng) == spec.values[name]


def _spec(tmp_path: Path, **values: object) -> trials.TrialSpec:
    return trials.TrialSpec(0, 1, 5, dict(values), str(tmp_path / "t0"), "cell", "tree")


def test_camera_variations_become_render_overrides(tmp_path: Path) -> None:
    sim, pin = trials.trial_overrides(_spec(tmp_path, noise=2.5, defocus=0.9, panel=0.2))
    assert sim == {"render": {"read_noise": 2.5, "blur": 0.9, "panel": 0.2}} and pin == "silver_064"


@pytest.mark.parametrize(("level", "ratio", "front", "back"), [
    (None, 4.0, 1.0, 0.25),   # default front 1.0: back 1/4
    (0.8, 2.0, 0.8, 0.4),
    (0.5, 0.25, 0.25, 1.0),   # back would be 2: it is 1, the front dimmed to keep the ratio
])
def test_the_light_ratio_sets_the_back_light_from_the_front(tmp_path: Path, level: float | None, ratio: float,
                                                             front: float, back: float) -> None:
    values: dict[str, object] = {"light_ratio": ratio}
    if level is not None:
        values["light_level"] = level
    sim, _ = trials.trial_overrides(_spec(tmp_path, **values))
    lights = sim["lights"]
    assert lights["front"]["level"] == pytest.approx(front) and lights["back"]["level"] == pytest.approx(back)
    assert lights["front"]["level"] / lights["back"]["level"] == pytest.approx(ratio)


def test_chamfer_and_opening_depth_write_a_layout_beside_the_job(tmp_path: Path) -> None:
    base = find_connector("circular13")
    assert variations.trial_connector(_spec(tmp_path)) == "circular13"
    spec = _spec(tmp_path, chamfer=0.0, opening_depth=0.7)
    assert variations.trial_connector(spec) == "connector.yaml"
    lay = load_connector(Path(spec.out_dir) / "connector.yaml")
    assert lay.chamfer == 0.0 and lay.opening_depth == pytest.approx(0.7)
    assert lay.holes == base.holes and lay.name == base.name and lay.mark == base.mark
    # an opening above the chamfer's bottom is at its bottom
    spec = _spec(tmp_path, chamfer=0.25, opening_depth=0.1)
    variations.trial_connector(spec)
    lay = load_connector(Path(spec.out_dir) / "connector.yaml")
    assert lay.chamfer == pytest.approx(0.25) and lay.opening_depth == pytest.approx(0.25)
    # the opening alone keeps the layout's chamfer
    spec = _spec(tmp_path, opening_depth=0.9)
    variations.trial_connector(spec)
    lay = load_connector(Path(spec.out_dir) / "connector.yaml")
    assert lay.chamfer == base.chamfer and lay.opening_depth == pytest.approx(0.9)


def test_the_job_of_a_trial_names_its_layout(tmp_path: Path) -> None:
    spec = trials.make_specs(1, 2026, ("chamfer", "opening_depth"), tmp_path)[0]
    job, _ = trials.prepare_trial(spec)
    assert "connector: connector.yaml\n" in job.read_text() and (job.parent / "connector.yaml").is_file()
    from pinsert.app.jobs import load_job

    assert load_job(job).connector == str((job.parent / "connector.yaml").resolve())


def test_a_bent_pin_is_a_pin_of_the_world_not_a_post_tick_handler(tmp_path: Path) -> None:
    assert variations.trial_post_tick(_spec(tmp_path, bent_pin=0.3)) is None
    sim, _ = variations.trial_overrides(_spec(tmp_path, bent_pin=0.3))
    assert sim["bent_pins"] == {"first": 0.3, "rate": variations.BENT_PIN_RATE}


def test_the_renderer_defocuses_before_the_noise() -> None:
    cam = CameraModel()
    con = ConnectorState(find_connector("circular13"))
    scene = Scene(connector=con, lights=Lights(back_on=True))
    sharp = Renderer(cam, {"noise": False}).render(scene).astype(float)
    assert np.array_equal(Renderer(cam, {"noise": False, "blur": 0.0}).render(scene), sharp.astype(np.uint8))
    blurred = Renderer(cam, {"noise": False, "blur": 1.5}).render(scene).astype(float)
    assert abs(blurred.mean() - sharp.mean()) < 1.0  # the light is spread, not lost
    edges = [float((np.diff(im, axis=1) ** 2).mean()) for im in (sharp, blurred)]  # edge energy
    assert edges[1] < 0.5 * edges[0]


def _row(i: int, outcome: str = "inserted", lat: float | None = 0.05, peak: float = 5.0, **values: object) -> dict:
    return {"index": i, "outcome": outcome, "cause": "" if outcome == "inserted" else f"missed by {i}.5 mm",
            "lateral_error_mm": lat if outcome == "inserted" else None, "peak_force_n": peak, "cycle_time_s": 9.0,
            **values}


def test_the_summary_splits_by_each_variation_with_ci_p99_peak_and_wrong_holes() -> None:
    rows = [_row(i, chamfer=0.0, noise=0.5) for i in range(10)]
    rows += [_row(10 + i, chamfer=0.15, noise=3.5, lat=0.08) for i in range(8)]
    rows += [_row(20, "failed", chamfer=0.15, noise=3.9, peak=11.0), _row(21, "wrong_hole", chamfer=0.3, noise=3.0)]
    s = stats.summarise(rows)
    assert tuple(s) == trials.SUMMARY_KEYS
    assert s["wrong_hole"] == 1 and s["force_over_limit"] == 1
    assert s["failures"] == {"missed by # mm": 2}
    by = s["by_variation"]
    assert list(by) == ["noise", "chamfer"]  # the variations the rows hold, in declaration order
    cham = {g["value"]: g for g in by["chamfer"]}
    assert list(cham) == ["0", "0.1-0.2", "0.2-0.3"]  # the 'none' bin alone; empty bins left out
    assert cham["0"]["n"] == 10 and cham["0"]["success_rate"] == 1.0 and cham["0"]["ci95"][1] == 1.0
    assert cham["0.1-0.2"]["n"] == 9 and cham["0.1-0.2"]["success_rate"] == pytest.approx(8 / 9)
    assert cham["0.1-0.2"]["lateral_p99_mm"] == pytest.approx(0.08) and cham["0.1-0.2"]["peak_max_n"] == 11.0
    assert cham["0.1-0.2"]["over_limit"] == 1 and cham["0.2-0.3"]["wrong_hole"] == 1
    lo, hi = cham["0.1-0.2"]["ci95"]
    assert (lo, hi) == pytest.approx(trials.wilson(8, 9))
    noise = {g["value"]: g["n"] for g in by["noise"]}
    assert noise == {"0-1": 10, "3-4": 10}
    text = stats.split_table(s)
    assert "by chamfer" in text and "wrong hole 1" in text and "success  88.89 %" in text
    json.dumps(s)  # summary.json


def test_a_value_on_an_edge_goes_up_and_the_last_edge_is_inside() -> None:
    edges = (0.0, 0.0, 0.1, 0.2, 0.3)
    assert [stats._bin_of(v, edges) for v in (0.0, 1e-9, 0.1, 0.2999, 0.3, 0.5, -1.0)] == [0, 1, 2, 3, 3, 3, 0]


def test_a_csv_with_the_new_columns_reads_back_and_summarises(tmp_path: Path) -> None:
    rows = [{**{c: "" for c in trials.CSV_COLUMNS}, **_row(i, bent_pin=0.1 * i - 0.4, panel=0.2)} for i in range(9)]
    trials.write_csv(tmp_path / "trials.csv", rows)
    back = trials.read_csv(tmp_path / "trials.csv")
    assert all(math.isclose(b["bent_pin"], r["bent_pin"]) for b, r in zip(back, rows, strict=True))
    s = trials.summarise_csv(tmp_path / "trials.csv", tmp_path, plots=False)
    assert set(s["by_variation"]) == {"panel", "bent_pin"} and sum(g["n"] for g in s["by_variation"]["bent_pin"]) == 9
