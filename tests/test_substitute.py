"""Substitution rules (pinsert.bt.substitute, pinsert run --substitute): matching, doubles, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from py_trees.common import Status

from pinsert.app.cli import main
from pinsert.base.errors import ConfigError
from pinsert.bt.substitute import load_rules, rules_from, run_substituted

REPO = Path(__file__).resolve().parent.parent
HARNESS = REPO / "trees" / "harness.yaml"

COUNTER = """pinsert_tree: 1
root:
  name: Top
  sequence:
    - name: Try twice
      retry: 1
      child: {skill: wait, name: Pause, params: {seconds: 0.005}}
    - {skill: count, name: Counter, ports: {count: "{n}"}}
    - {skill: check_value, name: Check, ports: {value: "{n}", expected: 41}}
"""


@pytest.fixture
def counter_tree(tmp_path: Path) -> Path:
    f = tmp_path / "counter.yaml"
    f.write_text(COUNTER)
    return f


def test_a_double_writes_its_outputs_to_the_real_wiring(counter_tree: Path) -> None:
    rules = {"doubles": {"n41": {"outputs": {"count": 41}}}, "rules": [{"match": "count", "double": "n41"}]}
    r = run_substituted(counter_tree, rules)
    assert r.status == Status.SUCCESS  # check_value (real) read 41 from the key the real count writes
    r = run_substituted(counter_tree, {"doubles": {"n": {"outputs": {"count": 40}}},
                                       "rules": [{"match": "Counter", "double": "n"}]})
    assert r.status == Status.FAILURE  # and a different value fails it: the check is real


def test_steps_per_start_ticks_and_times(counter_tree: Path) -> None:
    rules = {"doubles": {"fail": {"status": "FAILURE", "ticks": 3, "message": "scripted"},
                         "n41": {"outputs": {"count": 41}}},
             "rules": [{"match": "Top/Try twice/Pause", "double": "fail", "times": 1},
                       {"match": "count", "double": "n41"}]}
    r = run_substituted(counter_tree, rules)
    assert r.status == Status.SUCCESS
    starts = r.rules.starts("*/Pause")
    assert [a.status for a in starts] == ["FAILURE", "REAL"]  # the retry's start ran the real wait
    assert starts[0].message == "scripted"
    assert r.ticks >= 3 + 5  # three ticks of the double, then the real 5 ms wait at 1 kHz


def test_the_substituted_node_keeps_its_name_and_id(counter_tree: Path) -> None:
    from pinsert.bt.loader import load_tree
    from pinsert.bt.substitute import apply

    tree = load_tree(counter_tree)
    before = {n.id: n.name for n in tree.root.iterate()}
    apply(tree, rules_from({"doubles": {"ok": {}}, "rules": [{"match": "wait", "double": "ok"}]}))
    after = {n.id: n.name for n in tree.root.iterate()}
    assert before == after
    pause = next(n for n in tree.root.iterate() if n.name == "Pause")
    assert type(pause).__name__ == "Double[Wait]"


def test_a_tree_of_cell_skills_runs_without_a_cell_once_substituted() -> None:
    with pytest.raises(ConfigError, match="needs a cell"):
        run_substituted(HARNESS, {"doubles": {"ok": {}}, "rules": [{"match": "place_connector", "double": "ok"}]})
    r = run_substituted(HARNESS, {"doubles": {"ok": {}}, "default": "ok"})
    assert r.status == Status.SUCCESS


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("rules:\n  - {match: '*/Acquir/*', double: ok}\n", "matches no skill", 7),
        ("rules:\n  - {match: wait, double: okk}\n", r"no double named 'okk' \(did you mean 'ok'", 7),
        ("rules:\n  - {match: count, double: bad}\n", "has no output port 'cnt'", 4),
        ("rules:\n  - {match: count, double: worse}\n", "output 'count' of skill 'count' takes int", 5),
        ("rules:\n  - {match: wait, double: ok, real: true}\n", "either 'double' or 'real", 7),
        ("rules:\n  - {match: wait, dubble: ok}\n", "unknown key 'dubble'", 7),
        ("rules:\n  - {match: wait, double: ok, times: 0}\n", "times", 7),
        ("rules: []\n", "need 'rules' or a 'default'", 1),
    ],
)
def test_mistakes_in_a_rules_file_are_located(counter_tree: Path, tmp_path: Path, text: str, message: str,
                                              line: int) -> None:
    f = tmp_path / "rules.yaml"
    f.write_text("pinsert_substitutions: 1\ndoubles:\n  ok: {}\n  bad: {outputs: {cnt: 1}}\n"
                 "  worse: {outputs: {count: many}}\n" + text)
    with pytest.raises(ConfigError, match=message) as err:
        rules = load_rules(f)
        from pinsert.bt.loader import load_tree
        from pinsert.bt.substitute import apply

        apply(load_tree(counter_tree), rules)
    assert err.value.location is not None and err.value.location.file == str(f)
    assert err.value.location.line == line  # the offending rule or double


def test_pinsert_run_substitute(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rules = tmp_path / "rules.yaml"
    rules.write_text("pinsert_substitutions: 1\ndoubles:\n  ok: {}\n  no_pin: {status: FAILURE, message: no pin}\n"
                     "rules:\n  - {match: '*/Insert pin/Acquire/*/acquire_pin', double: no_pin}\ndefault: ok\n")
    out = tmp_path / "out"
    assert main(["run", str(HARNESS), "--no-cell", "--substitute", str(rules), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rule '*/Insert pin/Acquire/*/acquire_pin'" in text and "default" in text
    header = json.loads((out / "ticks.jsonl").read_text().splitlines()[0])
    assert any(n["type"] == "Double[AcquirePin]" for n in header["nodes"])
    rules.write_text("pinsert_substitutions: 1\nrules:\n  - {match: nothing_here, double: nope}\n")
    assert main(["run", str(HARNESS), "--no-cell", "--substitute", str(rules), "--out", str(tmp_path / "o2")]) == 2
    assert f"{rules}:3:" in capsys.readouterr().err


def test_the_rules_example_in_the_docs_runs_as_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/testing-skills.md: its rules file and its command line, as a reader would copy them."""
    doc = (REPO / "docs" / "testing-skills.md").read_text()
    section = doc[doc.index("# Testing a tree's recovery logic"):]
    rules_text = section.split("```yaml\n", 1)[1].split("```", 1)[0]
    rules = tmp_path / "rules.yaml"
    rules.write_text(rules_text)
    command = next(line for line in section.splitlines() if line.startswith("pinsert run "))
    argv = command.split()[1:]
    assert argv[argv.index("--substitute") + 1] == "rules.yaml"
    argv[argv.index("--substitute") + 1] = str(rules)
    argv[1] = str(REPO / argv[1])
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
