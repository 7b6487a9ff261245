"""The adversarial-configuration suite (issue 17, section 3), as ``benchmarks/adversarial.py`` runs it.

Every case: no true force above the cell's 10 N limit, no pin in a wrong hole unless the camera
cannot tell (a mirrored circular13 looks the same: that miswire is recorded as ``wrong_hole``
with exit status 1), and a clear recorded reason (never the old 'retract: timed out ...').
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package (as test_benchmarks_smoke)
from benchmarks.adversarial import CASES, LIMIT_N, run_case

BY_NAME = {c.name: c for c in CASES}
EXPECTED = {
    "length_load": "refused: ",
    "length_run": None,  # the runtime defence: the tip seen too low, the pin rises, the job goes on
    "mirrored": "wrong_hole: the pin entered hole 7, not hole 12",  # the first wire's
    "mirrored_rect": "locate_holes: holes not located: numbering not proven: the registration mark is not seen",
    "other_type": "locate_holes: holes not located",
    "wrong_pitch": None,
    "offset_5mm": "led_touch: the LED pin never touched the face",
    "no_connector": "place_connector: the fixture is still empty",
    "bent_pin": "bent pin",  # every pin rejected into the bin (3 a wire), never one near a hole
    "slip_descent": "insert_to_detent: ",
}


def test_every_case_has_an_expectation():
    assert set(EXPECTED) == set(BY_NAME)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_a_wrong_world_never_crushes_a_contact_and_says_why(name):
    row = run_case(BY_NAME[name], seed=0)
    assert row["true_peak_n"] <= LIMIT_N, row
    assert "timed out" not in str(row["reason"]), row
    if name == "mirrored":
        assert row["wrong_hole"] >= 1 and row["exit"] == 1, row  # holes 9 and 12 mirrored; hole 1 is the centre
    else:
        assert row["wrong_hole"] == 0, row
    if row["exit"] == 2:
        assert row["reason"].startswith("refused: ") and ":6:" in row["reason"], row
    if name == "bent_pin":
        assert row["inserted"] == 0 and row["rejected"] == 3 * row["total"], row  # 3 pins a wire, all bent
    want = EXPECTED[name]
    if want is not None:
        assert want in row["reason"], row
    elif row["exit"] != 0:
        assert row["reason"] and row["reason"] != "failure", row
