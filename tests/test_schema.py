"""The declared config schema: checks, defaults, located errors and docs from one declaration."""

from __future__ import annotations

import math

import pytest

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import (
    OPTIONAL,
    REQUIRED,
    Boolean,
    Integer,
    ListOf,
    MapOf,
    Number,
    Raw,
    Schema,
    Section,
    String,
    Tagged,
    Vector,
)
from pinsert.base.schema_docs import format_markdown

TEST = Schema(
    "test",
    Section(
        {
            "force": Number(10.0, gt=0.0, max=100.0, unit="N", doc="a force"),
            "rate": Number(1000.0, gt=0.0, max=1e5, unit="Hz", doc="a rate"),
            "any": Number(0.0, finite=False, doc="may be infinite"),
            "count": Integer(3, min=1, doc="how many"),
            "sensor": Integer(1, choices=(1, 2), doc="which"),
            "on": Boolean(True, doc="whether"),
            "finish": String("silver", choices=("silver", "gold"), doc="finish"),
            "axis": String("x", choices=("x", "y", "z"), doc="axis"),
            "range": Vector(2, (1, 2), ordered=True, unit="mm", doc="a range"),
            "point": Vector(3, OPTIONAL, doc="a point"),
            "sub": Section({"level": Number(1.0, min=0.0, max=1.0, doc="level")}, doc="a section"),
            "named": MapOf(Section({"d": Number(0.5, gt=0.0, doc="size")}), {"a": {}}, doc="names"),
            "items": ListOf(Tagged({"one": Section({"v": Number(0.0, doc="value")}, doc="one kind")}), doc="items"),
            "raw": Raw(OPTIONAL, doc="checked elsewhere"),
        },
        title="a test file",
    ),
)


def read(text: str):
    return TEST.read(yamlio.loads(text, "t.yaml"))


def error(text: str) -> str:
    with pytest.raises(ConfigError) as err:
        read(text)
    return str(err.value)


def test_defaults_fill_every_absent_key_once_declared():
    v = read("{}")
    assert v.force == 10.0 and isinstance(v.force, float)
    assert v.count == 3 and v.sensor == 1 and v.on is True and v.finish == "silver"
    assert v.range == (1.0, 2.0) and all(isinstance(x, float) for x in v.range)
    assert v.point is None and v.raw is None
    assert v.sub.level == 1.0
    assert v.named == {"a": {"d": 0.5}}
    assert v["items"] == []  # a key named like a dict method is read by subscript


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("force: .nan", "t.yaml:1:8: 'force' must be a finite number, got nan"),
        ("force: .inf", "t.yaml:1:8: 'force' must be a finite number, got inf"),
        ("force: -.inf", "t.yaml:1:8: 'force' must be a finite number, got -inf"),
        ("force: 1000000.0", "t.yaml:1:8: 'force' must be in (0, 100], got 1e+06"),
        ("force: ten", "t.yaml:1:8: 'force' must be a number, got a string 'ten'"),
        ("force: nan", "t.yaml:1:8: 'force' must be a number, got a string 'nan'"),
        ("force: -1", "t.yaml:1:8: 'force' must be in (0, 100], got -1"),
        ("force: true", "t.yaml:1:8: 'force' must be a number, got a boolean"),
        ("count: 2.0", "t.yaml:1:8: 'count' must be an integer, got a number"),
        ("count: 0", "t.yaml:1:8: 'count' must be >= 1, got 0"),
        ("sensor: 3", "t.yaml:1:9: 'sensor' must be 1 or 2, got 3"),
        ("finish: chrome", "t.yaml:1:9: 'finish' must be 'silver' or 'gold', got 'chrome'"),
        ("axis: q", "t.yaml:1:7: 'axis' must be one of x, y, z, got 'q'"),
        ("range: [2, 1]", "t.yaml:1:8: 'range' must be [low, high] with low <= high, got [2, 1]"),
        ("range: [1, .nan]", "t.yaml:1:12: 'range[1]' must be a finite number, got nan"),
        ("range: [1]", "t.yaml:1:8: 'range' must be a list of 2 numbers, got [1]"),
        ("sub: {level: 1.5}", "t.yaml:1:14: 'sub.level' must be in [0, 1], got 1.5"),
        ("sub: {levle: 1}", "t.yaml:1:7: unknown key 'levle' in sub (did you mean 'level'?); expected one of: level"),
        ("forse: 1", "t.yaml:1:1: unknown key 'forse' in a test file (did you mean 'force'?)"),
        ("named: {b: {d: 0}}", "t.yaml:1:16: 'named.b.d' must be > 0, got 0"),
        ("items: [{kind: two}]", "t.yaml:1:16: unknown kind 'two'; expected one of: one"),
        ("items: [{kind: one, v: .inf}]", "t.yaml:1:24: 'items[0].v' must be a finite number, got inf"),
        ("raw: {deep: [1, .nan]}", "t.yaml:1:17: 'raw.deep[1]' must be a finite number, got nan"),
        ("sub: 3", "t.yaml:1:6: 'sub' must be a mapping, got an integer"),
    ],
)
def test_every_mistake_is_located_and_says_what_was_expected(text, message):
    assert error(text).startswith(message)


def test_a_number_declared_infinite_may_be():
    assert read("any: .inf").any == math.inf


def test_a_required_key_is_named_at_its_mapping():
    sec = Section({"a": Number(REQUIRED), "b": Section({"c": String()}, default=REQUIRED)})
    with pytest.raises(ConfigError, match=r"t.yaml:1:1: missing 'a'"):
        sec.read(yamlio.loads("b: {c: x}", "t.yaml"), Location("t.yaml"), "")
    with pytest.raises(ConfigError, match=r"t.yaml:1:1: missing 'b'"):
        sec.read(yamlio.loads("a: 1", "t.yaml"), Location("t.yaml"), "")


def test_numbers_written_as_text_meet_the_same_checks():
    f = Number(1.0, gt=0.0, max=60.0)
    where = Location("url")
    assert f.parse_text("2.5", where, "timeout") == 2.5
    for text, msg in (("nan", "finite"), ("inf", "finite"), ("-1", r"in \(0, 60\]"), ("soon", "a number")):
        with pytest.raises(ConfigError, match=msg):
            f.parse_text(text, where, "timeout")


def test_values_know_where_they_were_written():
    v = read("sub:\n  level: 0.5\n")
    assert str(v.sub.where("level")) == "t.yaml:2:10"
    with pytest.raises(AttributeError):
        _ = v.nothing


def test_the_docs_come_from_the_declarations():
    md = format_markdown(TEST)
    assert "| `force` | number | 10 | N | in (0, 100] | a force |" in md
    assert "| `sub.level` | number | 1 |  | in [0, 1] | level |" in md
    assert "| `named.NAME.d` | number | 0.5 |  | > 0 | size |" in md
    assert "| `items[] (kind: one)` | mapping |  |  |  | one kind |" in md
    assert "| `items[].v` | number | 0 |  | finite | value |" in md
