"""Issue 12, ``--resume`` on what it is given: the recorded cell, and records that are not records."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

from pinsert.app.cli import main
from pinsert.app.runstore import DB_NAME

ROOT = Path(__file__).resolve().parent.parent


def _cell_with(tmp_path: Path, fault: str, name: str = "cell_fault.yaml") -> Path:
    text = (ROOT / "configs/cells/sim.yaml").read_text()
    assert "    faults: []" in text
    cell = tmp_path / name
    cell.write_text(text.replace("    faults: []", f"    faults: [{fault}]").replace(
        "connectors_dir: ../connectors", f"connectors_dir: {ROOT / 'configs/connectors'}"))
    return cell


def _resume(run: Path, *extra: str) -> int:
    return main(["run", "demo", "--resume", str(run), "-q", "--no-log", "--no-blackbox", *extra])


def test_a_resume_runs_on_the_cell_the_run_recorded(tmp_path, capsys):
    # before: the resume ran on configs/cells/sim.yaml (the default) and recorded it over the run's own cell
    cell = _cell_with(tmp_path, "{kind: connector_missing, start: 0}")
    run = tmp_path / "run"
    assert main(["run", "demo", "--cell", str(cell), "--out", str(run), "-q", "--no-log", "--no-blackbox"]) == 1
    assert _resume(run) == 1  # the connector is still missing: the resumed run met the same cell
    results = json.loads((run / "results.json").read_text())
    assert Path(results["cell"]).resolve() == cell.resolve()
    with sqlite3.connect(run / DB_NAME) as c:
        recorded = json.loads(c.execute("SELECT value FROM run WHERE key='cell'").fetchone()[0])
    assert Path(recorded).resolve() == cell.resolve()
    capsys.readouterr()
    copy = tmp_path / "copy.yaml"
    shutil.copy(cell, copy)
    # another cell is refused, with nothing run
    before = (run / DB_NAME).read_bytes()
    assert _resume(run, "--cell", "sim") == 2
    err = capsys.readouterr().err
    assert "is not the cell config the run ran on" in err and str(cell) in err, err
    assert (run / DB_NAME).read_bytes() == before
    # the recorded file edited since: refused too
    cell.write_text(cell.read_text().replace("connector_missing, start: 0", "connector_missing, start: 0.5"))
    assert _resume(run) == 2
    assert "has changed since it began" in capsys.readouterr().err
    # a copy of the file as it was is the same cell
    assert _resume(run, "--cell", str(copy)) == 1

def test_a_corrupt_run_db_is_named_not_a_bug(tmp_path, capsys):
    # before: exit 3, "internal error: DatabaseError: file is not a database"
    bad = tmp_path / "garbage"
    bad.mkdir()
    (bad / DB_NAME).write_bytes(b"garbage\n")
    assert _resume(bad) == 2
    err = capsys.readouterr().err
    assert str(bad / DB_NAME) in err and "not a readable run record" in err and "internal error" not in err, err


def test_a_run_db_cut_short_is_named_not_a_bug(tmp_path, capsys):
    # a real run's records cut to 3000 bytes (a disk that filled, a copy cut short)
    cell = _cell_with(tmp_path, "{kind: connector_missing, start: 0}")
    run = tmp_path / "run"
    main(["run", "demo", "--cell", str(cell), "--out", str(run), "-q", "--no-log", "--no-blackbox"])
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / DB_NAME).write_bytes((run / DB_NAME).read_bytes()[:3000])
    capsys.readouterr()
    assert _resume(cut) == 2
    err = capsys.readouterr().err
    assert str(cut / DB_NAME) in err and "internal error" not in err, err


def test_an_empty_run_db_recorded_nothing_to_resume(tmp_path, capsys):
    # before: "its records are of job 'None', not 'demo'"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / DB_NAME).write_bytes(b"")
    assert _resume(empty) == 2
    err = capsys.readouterr().err
    assert "recorded nothing to resume" in err and "'None'" not in err, err
    assert (empty / DB_NAME).stat().st_size == 0  # the refusal wrote nothing into it
