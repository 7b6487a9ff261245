"""``pinsert schema``: the JSON Schema of tree files accepts every shipped tree and states every skill."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from pinsert.app.cli import main
from pinsert.base.registry import Registry
from pinsert.bt.jsonschema import tree_schema
from pinsert.bt.registry import SKILLS

jsonschema = pytest.importorskip("jsonschema", reason="the jsonschema package is not installed")

REPO = Path(__file__).resolve().parent.parent
SHIPPED = sorted([*(REPO / "trees").glob("*.yaml"), *(REPO / "trees" / "lib").glob("*.yaml")])
GOOD = sorted((REPO / "tests" / "fixtures" / "trees" / "good").glob("*.yaml"))
SCHEMA_FILE = REPO / "docs" / "tree.schema.json"
SCHEMA_LINE = "# yaml-language-server: $schema="


@pytest.fixture(scope="module")
def validator() -> Any:
    schema = tree_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def _errors(validator: Any, tree: Any) -> list[str]:
    return [f"{list(e.absolute_path)}: {e.message[:200]}" for e in validator.iter_errors(tree)]


@pytest.mark.parametrize("path", SHIPPED + GOOD, ids=lambda p: p.name)
def test_every_shipped_and_good_tree_is_valid(validator: Any, path: Path) -> None:
    assert _errors(validator, yaml.safe_load(path.read_text())) == []


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_trees_name_the_schema_on_their_first_line(path: Path) -> None:
    first = path.read_text().splitlines()[0]
    assert first.startswith(SCHEMA_LINE), first
    target = (path.parent / first.removeprefix(SCHEMA_LINE).strip()).resolve()
    assert target == SCHEMA_FILE.resolve()


def test_the_shipped_schema_file_is_up_to_date() -> None:
    shipped = Registry("skill", group="pinsert.skills")  # the installed skills only, not the tests' own
    assert json.loads(SCHEMA_FILE.read_text()) == json.loads(json.dumps(tree_schema(shipped))), (
        "regenerate it: pinsert schema --out docs/tree.schema.json"
    )


def _rule(schema: dict[str, Any], skill: str) -> dict[str, Any]:
    skill_kind = next(k for k in schema["definitions"]["node"]["anyOf"] if "skill" in k["properties"])
    return next(r["then"] for r in skill_kind["allOf"] if r["if"]["properties"]["skill"]["const"] == skill)


def test_schema_states_every_skill_with_its_parameters_and_ports() -> None:
    schema = tree_schema()
    skill_kind = next(k for k in schema["definitions"]["node"]["anyOf"] if "skill" in k["properties"])
    assert skill_kind["properties"]["skill"]["enum"] == sorted(SKILLS.names())
    for name in SKILLS.names():
        cls = SKILLS.get(name)
        then = _rule(schema, name)
        params = then["properties"]["params"]["properties"]
        assert set(params) == set(cls.PARAMETERS), name
        for pname, decl in cls.PARAMETERS.items():
            assert decl.doc in params[pname]["description"]
            if not decl.required and decl.default is not None:
                assert params[pname]["default"] == decl.default
        ports = then["properties"]["ports"]["properties"]
        assert set(ports) == {*cls.input_ports(), *cls.output_ports()}, name
        for pname, info in cls.output_ports().items():
            assert ports[pname]["pattern"], (name, pname)  # an output port takes a key only
            assert info.description in ports[pname]["description"]


@pytest.mark.parametrize(("node", "what"), [
    ({"skill": "wait", "params": {"secs": 1}}, "unknown parameter"),
    ({"skill": "wait", "params": {"seconds": "long"}}, "mistyped parameter"),
    ({"skill": "log_message"}, "missing required parameter"),
    ({"skill": "no_such_skill"}, "unknown skill"),
    ({"skill": "count", "ports": {"count": 3}}, "output port given a constant"),
    ({"sequence": [{"skill": "wait"}], "memroy": False}, "unknown key"),
    ({"retry": 2}, "decorator without a child"),
])
def test_schema_refuses_mistakes(validator: Any, node: dict[str, Any], what: str) -> None:
    """Each mistake (``what`` names it) makes the tree invalid."""
    assert _errors(validator, {"pinsert_tree": 1, "root": node}), what


def test_cli_writes_the_schema(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.json"
    assert main(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["$schema"].startswith("http://json-schema.org/draft-07")
