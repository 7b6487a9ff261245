"""``pinsert validate --keys``: every blackboard key of a tree with its type, writers and readers."""

from __future__ import annotations

from pathlib import Path

import pytest

from pinsert.app.cli import main
from pinsert.base.errors import ConfigError
from pinsert.bt.keys import key_table, render_keys
from pinsert.bt.loader import load_tree

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "trees" / "demo.yaml"
SHIPPED = sorted((REPO / "trees").glob("*.yaml"))


def test_demo_keys_types_writers_and_readers() -> None:
    keys = {k.key: k for k in key_table(DEMO)}
    assert set(keys) == {"/armed", "/cycle_time", "/cycles", "/done"}
    done = keys["/done"]
    assert done.type == "int"
    assert [who for who, _ in done.writers] == [
        "port 'count' of subtree 'cycle' (declared)", "port 'count' of skill 'count' ('Count')"]
    assert [who for who, _ in done.readers] == ["port 'value' of skill 'check_value' ('All cycles done?')"]
    (_, where), = done.readers
    assert where.file == str(DEMO) and "value: \"{done}\"" in DEMO.read_text().splitlines()[where.line - 1]
    assert keys["/cycles"].writers[0][0] == "tree input 'cycles'"
    assert keys["/armed"].type == "bool"  # the most telling type: the subtree port's, not set_value's 'any'


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_key_the_loader_types_is_listed(path: Path) -> None:
    listed = {k.key for k in key_table(path)}
    wired = {k for k in load_tree(path).keys if "/_const/" not in k}
    assert listed == wired


def test_a_bad_tree_gives_its_errors() -> None:
    with pytest.raises(ConfigError):
        key_table(REPO / "tests" / "fixtures" / "trees" / "bad" / "bad_params.yaml")


def test_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "--keys", str(DEMO)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{DEMO}: ok\n")
    assert render_keys(key_table(DEMO)) in out
    assert main(["validate", "--keys", str(REPO / "configs" / "jobs" / "demo.yaml")]) == 0
    assert "/wires  (list)" in capsys.readouterr().out
