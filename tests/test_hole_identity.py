"""The right hole (issue 17, section 1): checked before every insertion, and recorded from the truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pinsert.app.jobs import run_job
from pinsert.app.results import _wire_outcome
from pinsert.perception import geometry
from pinsert.perception.connector import find_connector
from pinsert.perception.vision import HoleAnalysis
from pinsert.skills.insert import hole_identity_problem

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = find_connector("circular13")
# layout (u, v) mm -> image px as the default camera sees a face: u to the right, v (away) up the image
SEEN = np.array([[10.0, 0.0, 160.0], [0.0, -9.0, 150.0], [0.0, 0.0, 1.0]])


def _analysis(h: np.ndarray, shift: dict[int, tuple[float, float]] | None = None,
              mark_shift: tuple[float, float] = (0.0, 0.0)) -> HoleAnalysis:
    pred = {hole.number: tuple(geometry.apply_homography(h, [(hole.u, hole.v)])[0]) for hole in LAYOUT.holes}
    found = {n: (p[0] + (shift or {}).get(n, (0, 0))[0], p[1] + (shift or {}).get(n, (0, 0))[1])
             for n, p in pred.items()}
    mark = geometry.apply_homography(h, [LAYOUT.mark])[0]
    return HoleAnalysis(ok=True, found=found, predicted=pred, homography=h, layout=LAYOUT,
                        mark=(mark[0] + mark_shift[0], mark[1] + mark_shift[1]))


def test_the_hole_the_numbering_proves_is_entered():
    assert hole_identity_problem(_analysis(SEEN), 9) is None


def test_a_mirrored_face_is_not_entered():
    mirrored = SEEN @ np.diag([-1.0, 1.0, 1.0])
    assert hole_identity_problem(_analysis(mirrored), 9) == (
        "the holes are seen mirrored against the layout: not the connector the job names")


def test_a_hole_seen_away_from_its_prediction_is_not_entered():
    problem = hole_identity_problem(_analysis(SEEN, shift={9: (3.0, 0.0)}), 9)
    assert problem == "hole 9 seen 3.0 px from where the numbering puts it"


def test_a_mark_seen_elsewhere_is_not_entered():
    problem = hole_identity_problem(_analysis(SEEN, mark_shift=(0.0, 40.0)), 9)
    assert problem is not None and problem.startswith("the registration mark is seen 40.0 px")


def test_a_hole_the_layout_lacks_is_not_entered():
    assert hole_identity_problem(_analysis(SEEN), 14) == "connector circular13 has no hole 14"


@pytest.mark.parametrize(("inserted", "entered", "reason", "outcome"), [
    (True, 9, None, "inserted"),
    (True, 7, None, "wrong_hole"),
    (False, 7, "insert_to_detent: no detent", "wrong_hole"),  # a pin left in another hole, whatever the cell says
    (False, None, "unexpected contact: 9.4 N during move_above_reference at tick 3", "unexpected_contact"),
    (False, None, "skip_hole: no detent", "skipped"),
])
def test_each_wire_has_one_outcome(inserted, entered, reason, outcome):
    assert _wire_outcome(inserted, 9, entered, reason) == outcome


@pytest.mark.slow
def test_a_pin_in_another_hole_is_recorded_as_wrong_hole(tmp_path):
    # circular13 is mirror-symmetric about its mark's axis: a mirrored part looks the same to the
    # camera, so the cell cannot know; the simulator's truth records the miswire
    job = tmp_path / "one.yaml"
    job.write_text((ROOT / "configs/jobs/demo.yaml").read_text().split("wires:")[0]
                   + "wires:\n  - {wire: W1, hole: 12}\n")
    res = run_job(job, None, 0, tmp_path / "out", progress=False,
                  overrides={"sim": {"faults": [{"kind": "connector_swap", "connector": "mirror"}]}})
    wire = res["wires"][0]
    assert (wire["hole"], wire["entered_hole"], wire["outcome"], wire["inserted"]) == (12, 7, "wrong_hole", False)
    assert wire["reason"] == "wrong_hole: the pin entered hole 7, not hole 12"
    assert res["summary"]["wrong_hole"] == 1 and res["summary"]["inserted"] == 0  # pinsert run: exit status 1
    from pinsert.bt.show import summary
    from pinsert.bt.ticklog import read as read_ticklog

    assert "  wire W1: hole 12, entered 7: wrong_hole" in summary(read_ticklog(tmp_path / "out" / "ticks.jsonl"))
