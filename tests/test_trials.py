"""pinsert trials: statistics, per-trial seeds, the files of a run, the CLI and the Dask path."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from pinsert.app import cli, trials
from pinsert.base.errors import ConfigError

# Cheap trials: the 30 frames/s camera (fewest frames), two varied quantities.
VARY = "light_level,finish"


# -- statistics ------------------------------------------------------------------------------


def test_wilson_matches_the_textbook_values() -> None:
    lo, hi = trials.wilson(95, 100)
    assert lo == pytest.approx(0.8883, abs=1e-4)
    assert hi == pytest.approx(0.9785, abs=1e-4)
    # all successes: the interval still admits failures, and reaches 1
    lo, hi = trials.wilson(2000, 2000)
    assert hi == 1.0
    assert lo == pytest.approx(0.99808, abs=1e-5)
    assert trials.wilson(0, 10)[0] == 0.0
    assert trials.wilson(0, 0) == (0.0, 1.0)


def test_wilson_refuses_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes"):
        trials.wilson(5, 3)


def test_percentile_interpolates_like_numpy_and_skips_missing() -> None:
    import numpy as np

    data = [0.3, 0.1, 0.7, 0.2, 0.05, 0.9, 0.4]
    for q in (0, 50, 95, 99, 100):
        assert trials.percentile(data, q) == pytest.approx(float(np.percentile(data, q)))
    assert trials.percentile([1.0, math.nan, 3.0], 50) == pytest.approx(2.0)
    assert trials.percentile([], 50) is None
    with pytest.raises(ValueError):
        trials.percentile(data, 101)


def test_summary_has_exactly_the_issue_keys_and_groups_causes() -> None:
    rows = [
        {"outcome": "inserted", "cause": "", "lateral_error_mm": 0.05, "peak_force_n": 4.0, "cycle_time_s": 9.0},
        {"outcome": "inserted", "cause": "", "lateral_error_mm": 0.07, "peak_force_n": 5.5, "cycle_time_s": 11.0},
        {"outcome": "failed", "cause": "advance_to_strip: target -31.0 outside [-30.0, 30.0]",
         "lateral_error_mm": None, "peak_force_n": 0.8, "cycle_time_s": 9.5},
        {"outcome": "failed", "cause": "advance_to_strip: target -35.3 outside [-30.0, 30.0]",
         "lateral_error_mm": None, "peak_force_n": 0.7, "cycle_time_s": 9.5},
    ]
    s = trials.summarise(rows)
    assert tuple(s) == trials.SUMMARY_KEYS
    assert s["n"] == 4 and s["success_rate"] == 0.5
    assert s["ci95"][0] < 0.5 < s["ci95"][1]
    assert set(s["lateral_error_mm"]) == {"p50", "p95", "p99", "max"}
    assert s["lateral_error_mm"]["max"] == 0.07
    assert set(s["cycle_time_s"]) == {"p50", "p95"}
    assert s["peak_force_n"] == {"max": 5.5}
    assert s["failures"] == {"advance_to_strip: target # outside [#, #]": 2}


# -- specs and seeds -------------------------------------------------------------------------


def test_a_trial_depends_only_on_the_seed_and_its_index(tmp_path: Path) -> None:
    all_ = trials.make_specs(50, 7, list(trials.VARIATIONS), tmp_path)
    alone = trials.make_specs(0, 7, list(trials.VARIATIONS), tmp_path, only=[37])[0]
    assert alone == all_[37]
    assert len({s.seed for s in all_}) == 50
    other = trials.make_specs(50, 8, list(trials.VARIATIONS), tmp_path)
    assert [s.seed for s in other] != [s.seed for s in all_]
    # fewer variations: the same hole and the same values for what is still varied
    fewer = trials.make_specs(0, 7, ["finish"], tmp_path, only=[37])[0]
    assert fewer.hole == alone.hole and fewer.seed == alone.seed
    assert fewer.values == {"finish": alone.values["finish"]}


def test_values_cover_the_issue_ranges(tmp_path: Path) -> None:
    specs = trials.make_specs(400, 1, list(trials.VARIATIONS), tmp_path)
    v = {name: [s.values[name] for s in specs] for name in trials.VARIATIONS}
    assert min(v["light_level"]) >= 0.25 and max(v["light_level"]) <= 1.0
    assert -30 <= min(v["light_direction"]) < -25 and 25 < max(v["light_direction"]) <= 30
    assert set(v["finish"]) == {"silver", "gold"}
    assert min(v["pin_length"]) >= 10 and max(v["pin_length"]) <= 40
    assert min(v["frame_rate"]) >= 30 and max(v["frame_rate"]) <= 120
    assert {s.hole for s in specs} == set(range(1, 14))


def test_overrides_put_each_value_where_the_simulator_reads_it(tmp_path: Path) -> None:
    spec = trials.make_specs(1, 3, list(trials.VARIATIONS), tmp_path)[0]
    sim, pin_type = trials.trial_overrides(spec)
    v = spec.values
    assert pin_type == f"{v['finish']}_064"
    # the front level is light_level's, unless light_ratio dims it (the back light then at full level)
    assert sim["lights"]["front"] == {"level": min(v["light_level"], v["light_ratio"]), "azimuth": v["light_direction"]}
    assert sim["camera"]["frame_rate"] == v["frame_rate"]
    assert sim["pin_types"][pin_type]["protrusion"] == [v["pin_length"], v["pin_length"]]


def test_unknown_variation_names_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"light_level.*frame_rate"):
        trials.parse_vary("light_level,colour")
    assert trials.parse_vary("none") == ()
    assert trials.parse_vary(None) == tuple(trials.VARIATIONS)


# -- a small run -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("trials")
    report = trials.run_trials(2, 11, vary=VARY, workers=1, out_dir=out, progress=False, keep="failures")
    return out, report


@pytest.mark.slow
def test_a_run_writes_the_csv_the_summary_and_the_plots(small_run: tuple[Path, dict]) -> None:
    out, report = small_run
    with (out / "trials.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["index"] for r in rows] == ["0", "1"]
    assert list(rows[0]) == trials.CSV_COLUMNS
    for r in rows:
        assert r["outcome"] in ("inserted", "failed")
        assert r["finish"] in ("silver", "gold") and 0.25 <= float(r["light_level"]) <= 1.0
        assert r["frame_rate"] == ""  # not varied
        assert float(r["wall_time_s"]) > 0 and float(r["cycle_time_s"]) > 0
        if r["outcome"] == "inserted":
            assert 0 <= float(r["lateral_error_mm"]) < 0.8
            assert 0 < float(r["peak_force_n"]) <= trials.FORCE_LIMIT_N
        else:
            assert r["cause"]
    summary = json.loads((out / "summary.json").read_text())
    assert tuple(summary) == trials.SUMMARY_KEYS
    assert summary["n"] == 2
    for name in ("light_level", "finish"):
        for kind in ("error", "success"):
            png = out / f"{kind}_vs_{name}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "error_vs_frame_rate.png").exists()
    assert not (out / "trials.partial.csv").exists()
    # a success keeps no tick log; every failure names how to rerun it
    for r in rows:
        kept = (out / "trials" / f"t{int(r['index']):05d}" / "ticks.jsonl").exists()
        assert kept == (r["outcome"] != "inserted")
    for f in report["failed_trials"]:
        assert f["rerun"] == f"pinsert trials --seed 11 --only {f['index']} --vary {VARY}"


@pytest.mark.slow
def test_cli_reruns_one_trial_alone_with_the_same_result(small_run: tuple[Path, dict], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out, _ = small_run
    with (out / "trials.csv").open() as fh:
        first = next(csv.DictReader(fh))
    code = cli.main(["trials", "--seed", "11", "--only", "0", "--vary", VARY, "--json", "--no-plots",
                     "--out", str(tmp_path)])
    summary = json.loads(capsys.readouterr().out)
    assert tuple(summary) == trials.SUMMARY_KEYS and summary["n"] == 1
    assert code == (0 if first["outcome"] == "inserted" else 1)
    with (tmp_path / "trials.csv").open() as fh:
        again = next(csv.DictReader(fh))
    for key in ("seed", "hole", "light_level", "finish", "outcome", "lateral_error_mm", "cycle_time_s"):
        assert again[key] == first[key], key


def test_cli_rejects_bad_arguments_without_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["trials", "--n", "0", "--out", str(tmp_path / "never")]) == cli.EXIT_BAD_INPUT
    assert "--n must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()  # bad arguments leave nothing behind
    (tmp_path / "earlier").mkdir()
    (tmp_path / "earlier" / "trials.csv").write_text("index\n")
    assert cli.main(["trials", "--n", "1", "--out", str(tmp_path / "earlier")]) == cli.EXIT_BAD_INPUT
    assert "already holds files" in capsys.readouterr().err
    assert cli.main(["trials", "--vary", "colour"]) == cli.EXIT_BAD_INPUT
    assert "unknown variation 'colour'" in capsys.readouterr().err
    assert cli.main(["trials", "--only", "x1"]) == cli.EXIT_BAD_INPUT
    assert "--only takes trial indices" in capsys.readouterr().err


# -- Dask ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_dask_scheduler_runs_the_same_trial(small_run: tuple[Path, dict], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="Dask is optional: pip install 'pinsert[cluster]'")
    out, _ = small_run
    with (out / "trials.csv").open() as fh:
        first = list(csv.DictReader(fh))[1]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        report = trials.run_trials(0, 11, vary=VARY, out_dir=tmp_path, scheduler=cluster.scheduler_address,
                                   only=[1], progress=False, plots=False)
    assert report["n"] == 1 and report["scheduler"].startswith("tcp://127.0.0.1:")
    with (tmp_path / "trials.csv").open() as fh:
        again = next(csv.DictReader(fh))
    for key in ("seed", "hole", "outcome", "lateral_error_mm"):
        assert again[key] == first[key], key


@pytest.mark.slow
def test_unreachable_scheduler_is_a_clear_error(tmp_path: Path) -> None:
    pytest.importorskip("distributed", reason="Dask is optional: pip install 'pinsert[cluster]'")
    from pinsert.base.errors import PinsertError

    with pytest.raises(PinsertError, match="cannot reach the Dask scheduler"):
        trials.run_trials(1, 0, vary="none", out_dir=tmp_path, scheduler="tcp://127.0.0.1:9", progress=False)


@pytest.mark.slow
def test_from_csv_summarises_a_stopped_run_again(small_run: tuple[Path, dict], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out, report = small_run
    assert cli.main(["trials", "--from-csv", str(out / "trials.csv"), "--out", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert tuple(summary) == trials.SUMMARY_KEYS
    assert summary["n"] == report["n"] and summary["failures"] == report["failures"]
    for key in ("lateral_error_mm", "cycle_time_s", "peak_force_n"):
        for stat, value in report[key].items():
            assert summary[key][stat] == (None if value is None else pytest.approx(value, rel=1e-6)), (key, stat)
    assert (tmp_path / "success_vs_finish.png").exists() and (tmp_path / "summary.json").exists()
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert cli.main(["trials", "--from-csv", str(bad)]) == cli.EXIT_BAD_INPUT
    assert "not a trials CSV" in capsys.readouterr().err
