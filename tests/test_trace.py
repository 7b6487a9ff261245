"""The run's signal trace (pinsert.app.trace, signals.jsonl): what the skills read, the whole run, not changing it."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from sim_util import SIM_YAML

from pinsert.app.cli import main

REPO = Path(__file__).resolve().parent.parent


def _cell(tmp_path: Path, hz: float) -> Path:
    text = SIM_YAML.read_text().replace("connectors_dir: ../connectors",
                                        f"connectors_dir: {SIM_YAML.parent.parent / 'connectors'}")
    old = "options:                  # free-form settings the skills read"
    assert old in text
    p = tmp_path / f"cell{hz:g}.yaml"
    p.write_text(text.replace(old, f"{old}\n  blackbox: {{trace_hz: {hz}}}", 1))
    return p


@pytest.mark.slow
def test_the_trace_records_forces_axes_and_beams_and_changes_nothing(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    runs = {}
    for hz in (100.0, 0.0):
        out = tmp_path / f"run{hz:g}"
        main(["run", "insert_pin", "--cell", str(_cell(tmp_path, hz)), "--time", "9", "--out", str(out), "-q"])
        capsys.readouterr()
        runs[hz] = out
    assert not (runs[0.0] / "signals.jsonl").exists()  # trace_hz: 0 writes none
    with_trace = (runs[100.0] / "ticks.jsonl").read_text().splitlines()[1:]
    without = (runs[0.0] / "ticks.jsonl").read_text().splitlines()[1:]
    assert with_trace == without  # tick for tick the same run: the trace reads nothing from the cell
    lines = [json.loads(x) for x in (runs[100.0] / "signals.jsonl").read_text().splitlines()]
    assert lines[0] == {"pinsert_signals": 1, "hz": 100.0}
    rows = lines[1:]
    times = [r["t"] for r in rows]
    assert times == sorted(times) and times[-1] > 8.0
    assert all(b - a >= 0.0099 for a, b in itertools.pairwise(times))  # at most 100 rows a second
    seen = set().union(*(r["v"] for r in rows))
    assert {"force1", "force2", "robot.y"} <= seen, seen
    assert any(k.startswith("platform") for k in seen), seen
    peak = max(abs(r["v"]["force1"]) for r in rows if "force1" in r["v"])
    assert 0.05 < peak < 10.0  # the LED touch's contact, within the limit
