"""Hostile files (issue 12): every user mistake is exit 2 with a location and a message.

Never exit 3 ("a bug in pinsert"), never a traceback, never a hang, never a file's secrets
echoed: deep nesting, devices and FIFOs as includes, includes that leave the tree's folder,
alias bombs, several files to validate, corrupt tick logs, ``--out`` where nothing can be
written, cell skills with ``--no-cell``, and every value the tick log writer can write read
back by its reader.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import py_trees
import pytest

from pinsert.app.cli import main
from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.bt.ticklog import TickLog, read, summarise

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "trees" / "demo.yaml"
WAIT = "root: {skill: wait, params: {seconds: 0.01}}\n"


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """Run ``pinsert ARGS`` in-process; the exit status and stderr (no traceback in either)."""
    status = main(list(args))
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "internal error" not in captured.err, captured.err
    return status, captured.err


def tree(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


# -- YAML: nesting, size, aliases ------------------------------------------------------------


def test_a_tree_nested_490_deep_is_refused_at_its_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # before: RecursionError in PyYAML's composer, exit 3
    f = tree(tmp_path, "deep.yaml", "pinsert_tree: 1\nroot: " + "[" * 490 + "]" * 490 + "\n")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert err.strip() == f"{f}:2:106: nested more than 100 levels deep (mappings and lists inside each other)"


def test_block_style_nesting_is_refused_too(tmp_path: Path) -> None:
    text = "pinsert_tree: 1\nroot:\n" + "".join("  " * i + "- sequence:\n" for i in range(1, 200))
    with pytest.raises(ConfigError, match="nested more than 100 levels deep"):
        yamlio.loads(text, "x.yaml")


def test_an_alias_bomb_is_refused_at_the_alias(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # before: validate passed (exit 0) and run hung, the tick log repr()-ing 9**9 values
    levels = ["&a0 [1,1,1,1,1,1,1,1,1]"] + [f"&a{i} [{','.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    text = "pinsert_tree: 1\nroot:\n  skill: set_value\n  ports:\n"
    text += "    value: [" + ", ".join(levels) + ']\n    out: "{v}"\n'
    f = tree(tmp_path, "bomb.yaml", text)
    start = time.monotonic()
    status, err = cli(capsys, "validate", str(f))
    assert time.monotonic() - start < 5
    assert status == 2
    assert err.startswith(f"{f}:5:")
    assert "more than 100000 values once its aliases are expanded" in err


def test_an_alias_inside_its_own_anchor_is_refused() -> None:
    with pytest.raises(ConfigError, match="an alias inside its own anchor") as info:
        yamlio.loads("root: &r {sequence: [*r]}\n", "self.yaml")
    assert str(info.value.location) == "self.yaml:1:22"


def test_aliases_within_the_bound_still_work() -> None:
    data = yamlio.loads("a: &x {k: [1, 2]}\nb: *x\nc: {<<: *x, j: 3}\n")
    assert data["b"] == {"k": [1, 2]} and data["c"] == {"k": [1, 2], "j": 3}


def test_a_file_over_1_mib_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "big.yaml"
    f.write_text("pinsert_tree: 1\n#" + "x" * (1 << 20) + "\n")
    with pytest.raises(ConfigError, match="larger than 1048576 bytes"):
        yamlio.load(f)


def test_a_file_that_is_not_utf8_is_located(tmp_path: Path) -> None:
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"pinsert_tree: 1\n\xff\xfe\n")
    with pytest.raises(ConfigError) as info:
        yamlio.load(f)
    assert str(info.value) == f"{f}:2:1: not UTF-8 text (byte 17)"


# -- includes --------------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["/dev/zero", "/etc/shadow", "/etc/passwd"])
def test_an_absolute_include_is_refused_unread(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], target: str
) -> None:
    # before: /dev/zero: MemoryError after 16 s (exit 3); /etc/shadow: each line echoed as an unknown key
    f = tree(tmp_path, "t.yaml", f"pinsert_tree: 1\ninclude: [{target}]\n{WAIT}")
    start = time.monotonic()
    status, err = cli(capsys, "validate", str(f))
    assert time.monotonic() - start < 5
    assert status == 2
    assert err.strip() == (
        f"{f}:2:11: an include is a path relative to the including file (or a tree on the search path), "
        f"not an absolute path: '{target}'"
    )


def test_an_include_leading_out_of_the_folder_is_refused_and_never_echoed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "secret.yaml"
    secret.write_text("root:$6$hash:20228:0:99999:7::\npassword: hunter2\n")
    (tmp_path / "proj").mkdir()
    (tmp_path / "proj" / "link.yaml").symlink_to(secret)
    f = tree(tmp_path / "proj", "t.yaml", f"pinsert_tree: 1\ninclude: [../secret.yaml, link.yaml]\n{WAIT}")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert "hunter2" not in err and "$6$" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{f}:2:11: include '../secret.yaml' leads outside the tree's folder")
    assert lines[1].startswith(f"{f}:2:27: include 'link.yaml' leads outside the tree's folder")


def test_an_included_file_that_is_not_a_tree_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tree(tmp_path, "notes.yaml", "user: admin\npassword: hunter2\n")
    f = tree(tmp_path, "t.yaml", f"pinsert_tree: 1\ninclude: [notes.yaml]\n{WAIT}")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert err.strip() == (
        f"{f}:2:11: included file {tmp_path / 'notes.yaml'} is not a pinsert tree file "
        "(no 'pinsert_tree: 1' at its top)"
    )


def test_a_main_file_that_is_not_a_tree_is_not_echoed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tree(tmp_path, "shadow", "root:$6$hash:20228:0:99999:7::\ndaemon:*:20228:0:99999:7::\n")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert "$6$" not in err and "daemon" not in err
    assert err.strip() == f"{f}:1:1: missing 'pinsert_tree: 1' (the tree format version) at the top of the file"


def test_an_include_of_a_fifo_or_folder_in_the_tree_folder_is_refused_unread(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    os.mkfifo(tmp_path / "pipe.yaml")
    (tmp_path / "dir.yaml").mkdir()
    f = tree(tmp_path, "t.yaml", f"pinsert_tree: 1\ninclude: [pipe.yaml, dir.yaml]\n{WAIT}")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert err.strip().splitlines() == [
        f"{tmp_path / 'dir.yaml'}: not a regular file (a folder): only files are read",
        f"{tmp_path / 'pipe.yaml'}: not a regular file (a device, FIFO or socket): only files are read",
    ]


def test_an_include_is_found_in_the_library_on_the_search_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    f = tree(tmp_path / "elsewhere", "t.yaml", f"pinsert_tree: 1\ninclude: [lib/procedure.yaml]\n{WAIT}")
    status, _ = cli(capsys, "validate", str(f))
    assert status == 0


def test_includes_nest_at_most_16_deep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for i in range(1, 20):
        tree(tmp_path, f"f{i}.yaml", f"pinsert_tree: 1\ninclude: [f{i + 1}.yaml]\n")
    tree(tmp_path, "f20.yaml", "pinsert_tree: 1\n")
    f = tree(tmp_path, "t.yaml", f"pinsert_tree: 1\ninclude: [f1.yaml]\n{WAIT}")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert err.strip() == f"{tmp_path / 'f16.yaml'}:2:11: includes nest more than 16 files deep"


# -- validate F1 F2 F3 -----------------------------------------------------------------------


def test_validate_checks_every_file_after_one_that_cannot_be_parsed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # before: the first file's syntax error ended the command; the others were never checked
    bad1 = tree(tmp_path, "bad1.yaml", "pinsert_tree: 1\nroot: [unclosed\n")
    bad2 = tree(tmp_path, "bad2.yaml", "pinsert_tree: 1\nroot: {skill: nope}\n")
    status = main(["validate", str(bad1), str(DEMO), str(tmp_path), str(bad2)])
    captured = capsys.readouterr()
    assert status == 2
    assert f"{DEMO}: ok" in captured.out
    err = captured.err
    assert err.count(str(bad1)) == 1 and f"{tmp_path}: not a regular file (a folder)" in err
    assert f"{bad2}:2:15: unknown skill 'nope'" in err


# -- pinsert run: no cell, --out, --tick-hz --------------------------------------------------


def test_run_a_cell_tree_with_no_cell_names_each_cell_skill(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # before: AssertionError 'place_connector: setup(cell=...) was not called', exit 3
    status, err = cli(capsys, "run", str(REPO / "trees" / "teach_reference.yaml"), "--no-cell",
                      "--out", str(tmp_path / "run"))
    assert status == 2
    lib = REPO / "trees" / "lib" / "procedure.yaml"
    assert err.splitlines()[0] == (
        f"{lib}:30:12: skill 'place_connector' needs a cell: run it on one (--cell CELL, default sim), not --no-cell"
    )
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("out", ["file", "/proc/x", "/dev/full/x"])
def test_run_out_where_nothing_can_be_written(tmp_path: Path, capsys: pytest.CaptureFixture[str], out: str) -> None:
    # before: /proc/x FileNotFoundError, /dev/full/x NotADirectoryError, exit 3 (an existing file: already exit 2)
    if out == "file":
        out = str(tmp_path / "file")
        Path(out).write_text("x")
    status, err = cli(capsys, "run", str(DEMO), "--no-cell", "--out", out)
    assert status == 2
    assert err.startswith(f"pinsert: --out {out}")


@pytest.mark.parametrize("hz", ["-1", "0", "nan", "inf"])
def test_run_tick_hz_that_is_not_a_rate(tmp_path: Path, capsys: pytest.CaptureFixture[str], hz: str) -> None:
    # before the fix on the command line: the runner's check (also exit 2), without naming the option
    status, err = cli(capsys, "run", str(DEMO), "--no-cell", "--tick-hz", hz, "--out", str(tmp_path / "r"))
    assert status == 2
    assert "--tick-hz" in err or "tick_hz must be > 0 and finite" in err


# -- pinsert show on corrupt tick logs -------------------------------------------------------


@pytest.fixture(scope="module")
def good_log(tmp_path_factory: pytest.TempPathFactory) -> list[bytes]:
    """The lines of a real tick log (the demo tree, no cell)."""
    out = tmp_path_factory.mktemp("log") / "run"
    assert main(["run", str(DEMO), "--no-cell", "--out", str(out)]) == 0
    return (out / "ticks.jsonl").read_bytes().splitlines(keepends=True)


def _header(lines: list[bytes], **changes: object) -> bytes:
    h = json.loads(lines[0])
    h.update(changes)
    return json.dumps(h).encode() + b"\n"


def _corrupt(lines: list[bytes], how: str) -> bytes:
    if how == "truncated line":
        return b"".join(lines[:5]) + lines[5][:30] + b"\n" + b"".join(lines[6:])
    if how == "binary garbage":
        return b"".join(lines[:5]) + b"\xff\xfe\x00garbage\x80\n" + b"".join(lines[6:])
    if how == "wrong types":
        rec = json.loads(lines[3])
        rec["tick"] = "three"
        return b"".join(lines[:3]) + json.dumps(rec).encode() + b"\n" + b"".join(lines[4:])
    if how == "nodes not a list":
        return _header(lines, nodes="x") + b"".join(lines[1:])
    if how == "node without id":
        h = json.loads(lines[0])
        del h["nodes"][3]["id"]
        return json.dumps(h).encode() + b"\n" + b"".join(lines[1:])
    if how == "missing header":
        return b"".join(lines[1:])
    if how == "wrong version":
        return _header(lines, pinsert_ticklog=2) + b"".join(lines[1:])
    if how == "deep nesting":
        return b"".join(lines[:2]) + b"[" * 100_000 + b"\n"
    raise AssertionError(how)


@pytest.mark.parametrize(
    ("how", "line", "message"),
    [
        ("truncated line", 6, "not a tick log line: Invalid control character at"),  # before: exit 2 already
        ("binary garbage", 6, "not a tick log line: not UTF-8 text (byte 1)"),  # before: UnicodeDecodeError
        ("wrong types", 4, "not a tick log line: 'tick' must be an integer"),  # before: TypeError
        ("nodes not a list", 1, "not a tick log line: 'nodes' must be a list"),  # before: TypeError
        ("node without id", 1, "not a tick log line: node 3 must be a mapping with 'id': 3"),  # before: KeyError
        ("missing header", 1, "not a pinsert tick log (its first line has no 'pinsert_ticklog': 1)"),
        ("wrong version", 1, "tick log format version 2: this pinsert reads version 1"),
        ("deep nesting", 3, "not a tick log line: nested too deeply"),
    ],
)
def test_show_on_a_corrupt_tick_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], good_log: list[bytes], how: str, line: int, message: str
) -> None:
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(_corrupt(good_log, how))
    for extra in ([], ["--tick", "3"]):
        status, err = cli(capsys, "show", str(f), *extra)
        assert status == 2
        assert err.startswith(f"{f}:{line}:")
        assert message in err


def test_show_on_a_folder_or_a_device(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for target in (str(tmp_path), "/dev/zero"):
        status, err = cli(capsys, "show", target)
        assert status == 2
        assert err.strip() == f"{target}: not a regular file: a tick log is a file"


# -- the tick log writes only what it reads --------------------------------------------------


@dataclasses.dataclass
class _Point:
    x: float
    label: str


def _shared(levels: int) -> list[object]:
    value: list[object] = [1] * 9
    for _ in range(levels):
        value = [value] * 9
    return value


HOSTILE_VALUES: dict[str, object] = {
    "/nan": math.nan,
    "/inf": math.inf,
    "/minus_inf": -math.inf,
    "/big_int": 2**80,
    "/bigger_int": -(2**200),
    "/huge_int": 10**5000,
    "/unicode": "ünï\u2603\U0001f600 \u202e tail",
    "/surrogate": "\ud800 alone",
    "/bytes": b"\x00\xff" * 1000,
    "/bytearray": bytearray(b"abc"),
    "/memoryview": memoryview(b"xyz" * 100),
    "/nested": {"a": [1, {"b": (2, 3.5, {"c": [math.nan]})}], 7: {None: set()}},
    "/dataclass": _Point(math.inf, "p"),
    "/array": np.array([1.0, np.nan, np.inf]),
    "/big_array": np.full((100, 100), np.nan),
    "/bomb": _shared(30),
    "/object": object(),
}


def test_every_value_the_writer_writes_reads_back(tmp_path: Path) -> None:
    # before: a NaN in a record or the header was written as NaN/nan, which the reader refused
    path = tmp_path / "ticks.jsonl"
    py_trees.blackboard.Blackboard.set("/before", math.nan)
    root = py_trees.behaviours.Success(name="ok")
    log = TickLog(path, meta={"seed": math.nan, "inputs": {"x": math.inf}})
    start = time.monotonic()
    log.begin(root, t=math.nan, tick_hz=math.inf)
    root.tick_once()
    for key, value in HOSTILE_VALUES.items():
        py_trees.blackboard.Blackboard.set(key, value)
    log.record(1, math.nan)
    log.record(2, math.inf)
    log.end(None, t=math.nan)
    assert time.monotonic() - start < 2  # the bomb (9**30 values) is never expanded
    for line in path.read_text(encoding="utf-8").splitlines():  # strict JSON: no NaN, no Infinity
        json.loads(line, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    data = read(path)
    assert data.header["blackboard"]["/before"] == "nan" and data.header["seed"] == "nan"
    board = data.state_at(1).blackboard
    for key, value in HOSTILE_VALUES.items():
        assert board[key] == json.loads(json.dumps(summarise(value))), key
    assert board["/nan"] == "nan" and board["/big_int"] == 2**80 and board["/unicode"] == HOSTILE_VALUES["/unicode"]
    assert board["/huge_int"] == "<an integer of 16610 bits>" and board["/bigger_int"] == str(-(2**200))
    assert board["/bytes"].endswith("... 1952 more bytes")
    assert len(path.read_bytes()) < 20_000
    assert math.isnan(data.state_at(1).t) and data.state_at(2).t == math.inf
    assert [r["tick"] for r in data.records] == [1, 2]


def test_summarise_is_bounded_for_any_shared_structure() -> None:
    start = time.monotonic()
    out = json.dumps(summarise(_shared(40)))
    assert time.monotonic() - start < 0.5 and len(out) < 5_000


# -- found by the fuzzer (benchmarks/fuzz.py) -----------------------------------------------


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("a: 1\nb: x\x1ay\n", "f.yaml:2:5", "malformed YAML: character U+001A is not allowed in a YAML file"),
        ("a: " + "1" * 5000 + "\n", "f.yaml:1:4", "cannot read this value: Exceeds the limit (4300 digits)"),
        ("a: 2001-13-45\n", "f.yaml:1:4", "cannot read this value: month must be in 1..12"),
    ],
)
def test_yaml_values_python_cannot_hold_are_located(text: str, where: str, message: str) -> None:
    # before: ReaderError raised outside the loader's try, ValueError from int() and date(): exit 3
    with pytest.raises(ConfigError) as info:
        yamlio.loads(text, "f.yaml")
    assert str(info.value).startswith(f"{where}: {message}")


def test_a_load_time_key_with_a_carriage_return_inside(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # before: ValueError "Key 'cycles ' not found in remapping table" from py_trees: exit 3
    text = DEMO.read_text().replace('repeat: "{cycles}"', 'repeat: "{cycles\r}"')
    assert '"{cycles\r}"' in text
    f = tree(tmp_path, "demo.yaml", text)
    status, _ = cli(capsys, "validate", str(f))
    assert status == 0


@pytest.mark.parametrize("status_value", [{"a": 1}, ["RUNNING"], 3])
def test_show_a_tick_log_whose_status_is_not_a_string(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], good_log: list[bytes], status_value: object
) -> None:
    # before: TypeError: unhashable type: 'dict' (exit 3)
    rec = json.loads(good_log[3])
    rec["status"] = status_value
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(b"".join(good_log[:3]) + json.dumps(rec).encode() + b"\n" + b"".join(good_log[4:]))
    status, err = cli(capsys, "show", str(f))
    assert status == 2
    assert err.startswith(f"{f}:4:1: not a tick log line: 'status' must be one of")


def test_a_huge_name_is_not_echoed_whole(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tree(tmp_path, "t.yaml", "pinsert_tree: 1\nroot: {skill: " + "x" * 20000 + "}\n")
    status, err = cli(capsys, "validate", str(f))
    assert status == 2
    assert len(err) < 1200 and "more characters)" in err


def test_show_a_tick_log_whose_node_ids_are_not_digits(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], good_log: list[bytes]
) -> None:
    rec = json.loads(good_log[1])
    rec["nodes"] = {"\u00b2": "RUNNING"}  # str.isdigit() is true for a superscript two; int() refuses it
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(good_log[0] + json.dumps(rec).encode() + b"\n" + b"".join(good_log[2:]))
    status, err = cli(capsys, "show", str(f))
    assert status == 2
    assert err.startswith(f"{f}:2:1: not a tick log line: 'nodes' must map node ids to values")


@pytest.mark.parametrize("results", ['{"wires": [1, "x", {"wire": "W1"}]}', '{"wires": {"a": 1}}', '{"wires": 3}',
                                     "[" * 100_000])
def test_show_beside_a_corrupt_results_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], good_log: list[bytes], results: str
) -> None:
    # before: AttributeError: 'int' object has no attribute 'get' (exit 3)
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(b"".join(good_log))
    (tmp_path / "results.json").write_text(results)
    status, _ = cli(capsys, "show", str(f))
    assert status == 0


def test_show_beside_a_results_json_that_is_a_fifo(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], good_log: list[bytes]
) -> None:
    f = tmp_path / "ticks.jsonl"
    f.write_bytes(b"".join(good_log))
    os.mkfifo(tmp_path / "results.json")  # before: show waited for a writer for ever
    status, _ = cli(capsys, "show", str(f))
    assert status == 0
