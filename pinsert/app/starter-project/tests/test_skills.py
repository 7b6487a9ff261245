"""This cell's tests: a skill against pinsert's mocked HAL, and the job with its tree.

The fixtures (``mock_cell``, ``mock_robot``, ...) come from the pytest plugin installed with
pinsert (``pinsert.hal.mock.fixtures``): a whole cell of fakes on a simulated clock.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from py_trees.common import Status

from pinsert.app.jobs import load_job
from pinsert.bt.loader import validate
from pinsert.bt.registry import SKILLS
from pinsert.hal.mock import MockCell, setup_skill, tick_until_done

PROJECT = Path(__file__).resolve().parents[1]


def test_retract_stops_the_wrist_and_lifts_to_the_safe_height(mock_cell: MockCell) -> None:
    """The skill ``retract`` (a built-in, found by the name trees use) on the mocked cell."""
    mock_cell.wrist.x.jog(5.0)
    mock_cell.advance(0.2)
    skill = setup_skill(SKILLS.get("retract")(), mock_cell)

    result = tick_until_done(skill, mock_cell, max_ticks=20000)

    assert result.status == Status.SUCCESS
    mock_cell.wrist.x.assert_called("stop")
    assert mock_cell.robot.y.position() == pytest.approx(mock_cell.stations.poses().safe_height)


def test_the_job_and_its_tree_are_valid(monkeypatch: pytest.MonkeyPatch) -> None:
    """The job reads, and its tree loads with the inputs the job gives it."""
    monkeypatch.chdir(PROJECT)  # names are looked up in the project folder first
    job = load_job(PROJECT / "configs" / "jobs" / "demo.yaml")
    assert [w.hole for w in job.wires] and job.connector == "my_connector"
    assert validate(job.tree, inputs=job.tree_inputs()) == []
