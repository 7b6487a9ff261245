"""Every recovery branch of trees/lib/procedure.yaml, tested with substitution rules, no cell.

Each test scripts the skills whose failure a branch answers (the rest succeed: ``default``)
and checks which branch ran, in what order, how often a retry fired, and how the harness
ended. Each run takes milliseconds: the tree's logic, not the cell, is under test.
"""

from __future__ import annotations

import fnmatch
from typing import Any

import pytest
from py_trees.common import Status

from pinsert.bt.substitute import SubstitutedRun, run_substituted

HARNESS = "trees/harness.yaml"
FAIL_ONCE = [{"status": "FAILURE", "message": "scripted failure", "ticks": 2}, {"status": "SUCCESS"}]
ALWAYS_FAIL = {"status": "FAILURE", "message": "scripted failure"}

# paths (globs; * spans /) of the procedure's nodes inside trees/harness.yaml
TEACH = "*/Place and teach/Teach"
LOCATE = f"{TEACH}/Locate holes/locate_holes"
LED_FIRST = f"{TEACH}/LED touch/Touch with the LED pin/led_touch"
LED_AGAIN = f"{TEACH}/LED touch/Touch again/*"
INSERT = "Harness/Every wire/Wire/Insert or skip/Insert/Insert pin"
ACQUIRE = f"{INSERT}/Acquire/Acquire or put back/acquire/acquire_pin"
PUT_BACK = f"{INSERT}/Acquire/Acquire or put back/Put it back/*"
STRIP1 = f"{INSERT}/Reach strip 1"
DESCEND_FIRST = f"{STRIP1}/to_strip1/descend_to_strip"
TOO_DARK = f"{STRIP1}/Pin too dark/*"
REGRASP = f"{STRIP1}/Regrasp/*"
OVER = f"{INSERT}/Over the hole and in"
DETENT_FIRST = f"{OVER}/over_hole_and_in/insert_to_detent"
RESERVO = f"{OVER}/Re-servo once/*"
STRAIGHT = f"{INSERT}/Straight enough/Aim the tip or reject the pin"
REJECT = f"{STRAIGHT}/Reject it, acquire another/*"
SKIP = "Harness/Every wire/Wire/Insert or skip/Skip/*"
RECORDED = "Harness/Every wire/Wire/Insert or skip/Insert/record_inserted"
RETEACH = "Harness/Every wire/Wire/Reference still good/Teach/*"


def run(rules: list[dict[str, Any]], doubles: dict[str, Any] | None = None, **inputs: Any) -> SubstitutedRun:
    """The harness tree with ``rules``, every other cell skill succeeding after one tick."""
    spec = {"doubles": {"ok": {"status": "SUCCESS"}, "once": FAIL_ONCE, "never": ALWAYS_FAIL, **(doubles or {})},
            "rules": rules, "default": "ok"}
    return run_substituted(HARNESS, spec, inputs=inputs or None, max_ticks=10_000)


def test_nothing_fails_no_recovery_branch_runs() -> None:
    r = run([])
    assert r.status == Status.SUCCESS
    for branch in (LED_AGAIN, PUT_BACK, TOO_DARK, REGRASP, REJECT, RESERVO, SKIP, RETEACH):
        assert not r.ran(branch), branch
    assert r.count(RECORDED) == 1
    assert r.count("*/locate_holes") == 1


def test_locate_holes_is_retried_once() -> None:
    r = run([{"match": LOCATE, "double": "once"}])
    assert r.status == Status.SUCCESS
    assert r.count(LOCATE) == 2
    assert r.count(RECORDED) == 1


def test_locate_holes_failing_twice_ends_the_run_before_any_pin() -> None:
    r = run([{"match": LOCATE, "double": "never"}])
    assert r.status == Status.FAILURE
    assert r.count(LOCATE) == 2  # retry: 1
    assert not r.ran("*/acquire_pin")


def test_a_failed_led_touch_puts_the_led_pin_back_and_touches_again() -> None:
    r = run([{"match": LED_FIRST, "double": "never"}])
    assert r.status == Status.SUCCESS
    again = [p.rsplit("/", 1)[1] for p in r.order() if fnmatch.fnmatchcase(p, LED_AGAIN)]
    assert again == ["retract", "return_pin", "acquire_pin", "measure_orientation", "led_touch", "return_pin"]
    assert r.count(RECORDED) == 1


def test_two_failed_led_touches_end_the_run() -> None:
    r = run([{"match": "led_touch", "double": "never"}])  # every LED touch, by skill id
    assert r.status == Status.FAILURE
    assert r.count("*/led_touch") == 2
    assert not r.ran(ACQUIRE)


def test_a_failed_grasp_is_put_back_and_regrasped_once() -> None:
    r = run([{"match": ACQUIRE, "double": "once"}])
    assert r.status == Status.SUCCESS
    assert r.count(ACQUIRE) == 2
    # the branch's own `fail` (a logic skill: real) makes the retry fire, hence the second grasp
    assert [p.rsplit("/", 1)[1] for p in r.order() if p.startswith(PUT_BACK[:-1])] == ["retract", "return_pin"]
    assert r.count(RECORDED) == 1


def test_two_failed_grasps_skip_the_wire_and_the_job_goes_on() -> None:
    r = run([{"match": ACQUIRE, "double": "never"}], wires=[1, 2])
    assert r.status == Status.SUCCESS  # the tree goes on; the job records the skipped wire
    assert r.count(ACQUIRE) == 4  # two wires, each: the grasp and its one retry
    assert r.count("*/Skip/skip_hole") == 2
    assert not r.ran(RECORDED)


def test_a_pin_that_never_reaches_strip_1_gets_more_light_then_a_regrasp() -> None:
    r = run([{"match": "descend_to_strip", "double": "never"}])
    assert r.status == Status.SUCCESS
    assert r.count("*/descend_to_strip") == 3  # first try, after more light, after the regrasp
    assert r.count(f"{STRIP1}/Pin too dark/adjust_lighting") == 1
    regrasp = [p.rsplit("/", 1)[1] for p in r.order() if p.startswith(f"{STRIP1}/Regrasp/")]
    assert regrasp == ["retract", "return_pin", "acquire_pin", "measure_orientation", "move_above_reference",
                       "descend_to_strip"]
    assert r.ran(SKIP) and not r.ran(RECORDED)


def test_more_light_is_enough_when_the_pin_was_too_dark() -> None:
    r = run([{"match": DESCEND_FIRST, "double": "never"}])
    assert r.status == Status.SUCCESS
    assert r.ran(TOO_DARK) and not r.ran(REGRASP)
    assert r.count(RECORDED) == 1


def test_no_detent_retracts_and_reservos_once() -> None:
    r = run([{"match": DETENT_FIRST, "double": "never"}])
    assert r.status == Status.SUCCESS
    reservo = [p.rsplit("/", 1)[1] for p in r.order() if p.startswith(f"{OVER}/Re-servo once/")]
    assert reservo == ["retract", "move_above_reference", "descend_to_strip", "advance_to_strip",
                       "sidestep_to_hole", "insert_to_detent"]
    assert r.count(RECORDED) == 1


def test_no_detent_twice_skips_the_wire() -> None:
    r = run([{"match": "insert_to_detent", "double": "never"}])
    assert r.count("*/insert_to_detent") == 2
    assert r.ran(SKIP) and not r.ran(RECORDED)
    assert [p.rsplit("/", 1)[1] for p in r.order() if p.startswith(SKIP[:-1])] == ["skip_hole", "retract",
                                                                                  "return_pin"]


def test_a_detent_at_the_wrong_depth_reteaches_the_reference() -> None:
    r = run([{"match": "check_detent_depth", "double": "once"}], wires=[1, 2])
    assert r.status == Status.SUCCESS
    assert r.count("*/Reference still good/Teach/Locate holes/locate_holes") == 1  # after the first wire only
    assert r.count("*/check_detent_depth") == 2
    assert r.count(RECORDED) == 2


def test_a_retry_with_a_running_double_keeps_the_tree_running() -> None:
    slow = {"status": "SUCCESS", "ticks": 50}
    r = run([{"match": ACQUIRE, "double": "slow"}], doubles={"slow": slow})
    assert r.status == Status.SUCCESS
    assert r.ticks >= 50


def test_a_bent_pin_is_rejected_and_another_acquired() -> None:
    r = run([{"match": "check_bend", "double": "once"}])
    assert r.status == Status.SUCCESS
    reject = [p.rsplit("/", 1)[1] for p in r.order() if fnmatch.fnmatchcase(p, REJECT)]
    assert reject == ["retract", "reject_pin", "acquire_pin", "measure_orientation", "move_above_reference",
                      "descend_to_strip"]
    assert r.count("*/check_bend") == 2  # the new pin is checked too (the branch's `fail` makes the retry fire)
    assert r.count(RECORDED) == 1


def test_three_bent_pins_skip_the_wire() -> None:
    r = run([{"match": "check_bend", "double": "never"}])
    assert r.count("*/check_bend") == 3  # retry: 2
    assert r.count("*/reject_pin") == 3
    assert r.ran(SKIP) and not r.ran(RECORDED)


@pytest.mark.parametrize("branch", [LED_AGAIN, PUT_BACK, TOO_DARK, REGRASP, REJECT, RESERVO, SKIP, RETEACH])
def test_every_recovery_branch_named_here_exists_in_the_tree(branch: str) -> None:
    """The globs above match nodes of the tree: a renamed branch fails here, not silently."""
    r = run_substituted(HARNESS, {"rules": [{"match": branch, "double": "ok"}], "doubles": {"ok": {}}, "default": "ok"},
                        max_ticks=1)
    assert r.rules.substituted
