"""Loader errors a user of the shipped library meets: each mistake once, at the user's own line.

The fixtures in ``tests/fixtures/trees/user/`` are trees of a user that include
``trees/lib/procedure.yaml`` and make one mistake each.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pinsert.base.errors import ConfigError
from pinsert.bt.loader import load_tree, validate

USER = Path(__file__).parent / "fixtures" / "trees" / "user"
LIBRARY = Path(__file__).resolve().parent.parent / "trees" / "lib" / "procedure.yaml"


def line_of(path: Path, text: str) -> int:
    """The 1-based line of the only line of ``path`` holding ``text``."""
    lines = [i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("name", ["insert_pin_typo", "harness_typo"])
def test_a_typo_in_a_remap_is_reported_once_at_the_users_line(name: str) -> None:
    path = USER / f"{name}.yaml"
    errors = validate(path)
    assert len(errors) == 1, "\n".join(map(str, errors))
    (e,) = errors
    assert e.location is not None
    assert Path(e.location.file) == path
    assert e.location.line == line_of(path, '"{referenc}"')
    assert "'/referenc'" in e.message and "(did you mean 'reference'?)" in e.message
    assert str(LIBRARY.relative_to(LIBRARY.parents[2])) in e.message  # names the library's reader, too


def test_the_typo_read_before_any_write_says_which_node_writes_it_first() -> None:
    (e,) = validate(USER / "harness_typo.yaml")
    assert e.message.startswith(
        "port 'reference' of subtree 'wire' is wired to '/referenc', which port 'reference' of skill "
        "'move_above_reference' (autoremap) at "
    )
    assert (
        "reads before anything writes it (first written by port 'reference' of skill 'led_touch' (autoremap) at"
        in e.message
    )


def test_the_typo_nothing_writes_names_the_key_and_the_library_reader() -> None:
    (e,) = validate(USER / "insert_pin_typo.yaml")
    assert e.message.startswith(
        "port 'reference' of subtree 'insert_pin' is wired to '/referenc', which nothing in the tree writes and "
        "no tree input supplies (did you mean 'reference'?); port 'reference' of skill 'move_above_reference' "
        "(autoremap) at "
    )


def test_a_type_mismatch_across_a_subtree_boundary_is_an_error_at_the_users_line() -> None:
    path = USER / "type_across_subtrees.yaml"
    errors = validate(path)
    assert [str(e) for e in errors] == [
        f"{path}:{line_of(path, 'remap: {reference')}:26: blackboard key '/holes' is read as Reference by port "
        "'reference' of subtree 'insert_pin', but written as HoleAnalysis by port 'holes' of subtree "
        f"'teach_reference' (autoremap) at {path}:{line_of(path, 'subtree: teach_reference')}:45"
    ]


def test_an_input_the_tree_lacks_names_what_is_given_and_what_is_declared() -> None:
    path = USER / "job_tree_without_an_input.yaml"
    assert validate(path) == []
    job = {"connector": "circular13", "wires": [1, 2], "pin_type": "silver_064"}
    with pytest.raises(ConfigError) as info:
        load_tree(path, inputs={**job, "pin_length_min": 10.0, "pin_length_max": 40.0})
    assert [str(e) for e in info.value.errors] == [
        f"{path}:{line_of(path, 'inputs:')}:1: unknown tree input 'pin_length_max' given; the caller gives: "
        "connector, wires, pin_type, pin_length_min, pin_length_max; this tree declares: connector (str), "
        "wires (list), pin_type (str), pin_length_min (float) (declare 'pin_length_max' under 'inputs', "
        "or do not give it)"
    ]


def test_a_misspelt_input_suggests_only_a_declared_input_not_given() -> None:
    path = USER / "job_tree_without_an_input.yaml"
    with pytest.raises(ConfigError) as info:
        load_tree(path, inputs={"connector": "circular13", "pin_typ": "silver_064"})
    (e,) = info.value.errors
    assert e.message.startswith("unknown tree input 'pin_typ' given (did you mean 'pin_type'?); the caller gives: ")


def test_an_error_in_a_subtree_used_several_times_is_reported_once(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        "pinsert_tree: 1\nmain: top\nsubtrees:\n"
        "  top:\n    root:\n      sequence:\n        - {subtree: inner, name: A}\n        - {subtree: inner, name: B}\n"
        "  inner:\n    root: {skill: wait, params: {secs: 1}}\n"
    )
    assert [str(e) for e in validate(f)] == [
        f"{f}:10:34: unknown parameter 'secs' of skill 'wait' (did you mean 'seconds'?); it takes: seconds"
    ]


def test_a_required_input_not_given_names_what_is_given(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("pinsert_tree: 1\ninputs:\n  secs: {type: float}\nroot: {skill: wait, params: {seconds: '{secs}'}}\n")
    with pytest.raises(ConfigError) as info:
        load_tree(f, inputs={"sec": 1.0})
    assert [str(e) for e in info.value.errors] == [
        f"{f}:2:1: unknown tree input 'sec' given (did you mean 'secs'?); the caller gives: sec; this tree declares: "
        "secs (float) (declare 'sec' under 'inputs', or do not give it)",
        f"{f}:3:3: tree input 'secs' (float) is required and was not given; the caller gives: sec (give it, or "
        "declare a default)",
    ]
