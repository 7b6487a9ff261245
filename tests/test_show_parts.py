"""``pinsert show`` of a resumed job's logs: results.json covers the whole job, so only the last part shows it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from pinsert.app.cli import main

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def resumed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    """A run directory of two parts (ticks.jsonl, ticks.resume1.jsonl) and the whole job's results.json."""
    assert main(["run", str(REPO / "trees" / "demo.yaml"), "--no-cell", "--out", str(tmp_path / "tree")]) == 0
    capsys.readouterr()
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(tmp_path / "tree" / "ticks.jsonl", run / "ticks.jsonl")
    shutil.copy(tmp_path / "tree" / "ticks.jsonl", run / "ticks.resume1.jsonl")
    wires = [{"wire": "W1", "hole": 3, "inserted": True, "outcome": "inserted"},
             {"wire": "W2", "hole": 5, "inserted": True, "outcome": "inserted"}]
    (run / "results.json").write_text(json.dumps({"summary": {"inserted": 2, "total": 2}, "wires": wires}))
    return run


def test_an_earlier_part_does_not_claim_the_whole_jobs_results(resumed: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", str(resumed / "ticks.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "this log is part 1 of a resumed job" in out and "ticks.resume1.jsonl" in out
    assert "2/2 wires inserted" not in out and "W1" not in out


def test_the_last_part_gives_the_jobs_outcome_over_its_parts(resumed: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", str(resumed / "ticks.resume1.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "2/2 wires inserted (the whole job, over 2 parts)" in out
    assert "in an earlier part of the run" in out  # wires this part's log never began
