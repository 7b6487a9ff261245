"""Issue 14: a black box for every failure (pinsert.app.blackbox).

The tap on the mocked and simulated HAL (it answers as the device did, records what it
answered, re-raises a device's error), the bounds (frames per entry, the first K entries and
the latest, the byte budget), the index line's format against the tick log, a bad
``options.blackbox`` as a located error, and whole runs (slow): a fault injected into the
simulated cell (black frames while the pin advances to strip 2) leaves an entry with frames,
signals and the skill's account, and the same seed with the black box on and off gives the
same results and the same ticks.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from sim_util import open_sim

from pinsert.app.blackbox import INDEX, BlackBox, Settings, open_blackbox, read_index
from pinsert.app.cli import main
from pinsert.app.jobs import run_job
from pinsert.app.tape import Tape, tap_cell
from pinsert.base.errors import ConfigError, DeviceTimeout
from pinsert.bt.ticklog import read
from pinsert.hal.interfaces import Frame
from pinsert.hal.sim.oracle import oracle_for
from pinsert.skills.base import CellSkill

ROOT = Path(__file__).resolve().parent.parent
LINE_KEYS = {"tick", "t", "node", "node_id", "wire", "dir", "files"}


# -- the tap ---------------------------------------------------------------------------------------


def test_the_tap_answers_what_the_device_answered_and_records_it():
    with open_sim(seed=4) as raw, open_sim(seed=4) as same:
        tape = Tape(raw.clock, seconds=1.0, frames=2)
        cell = tap_cell(raw, tape)
        for c in (raw, same):
            c.clock.advance(0.3)
        # the same calls on a tapped cell and on an untapped twin give the same answers
        for c, other in ((cell, same),):
            assert c.forces[0].latest() == other.forces[0].latest()
            assert np.array_equal(c.forces[1].history(0.05), other.forces[1].history(0.05))
            assert c.robot.position() == other.robot.position()
            assert c.platform.beams_blocked() == other.platform.beams_blocked()
            f1, f2 = c.camera.latest(), other.camera.latest()
            assert f1.number == f2.number and np.array_equal(f1.image, f2.image)
        cell.back_light.set(True, 0.4)
        cell.wrist.x.move_to(1.0, 5.0)
        assert raw.back_light.is_on() and raw.back_light.level() == pytest.approx(0.4)
        assert set(tape.signals) >= {"force1", "force2", "robot.x", "robot.y", "robot.z", "platform.beam1",
                                     "platform.beam2", "back_light", "camera.frame"}
        assert len(tape.signals["force2"]) >= 40  # the history's samples, once each
        assert [f.number for f in tape.frames] == [f1.number]
        assert ("back_light", "set") in {(d, c) for _, d, c, _ in tape.commands}
        assert ("wrist.x", "move_to") in {(d, c) for _, d, c, _ in tape.commands}
        assert cell.robot.y is cell.robot.y  # one tap per axis: a skill may keep it and compare
        cell.close()  # a view: closing it leaves the real cell open
        assert raw.robot.x.position() == raw.robot.x.position()


def test_a_device_error_goes_through_the_tap_unchanged_and_is_noted():
    with open_sim(seed=1) as raw:
        tape = Tape(raw.clock)
        cell = tap_cell(raw, tape)
        with pytest.raises(DeviceTimeout) as err:  # no frame yet at t = 0
            cell.camera.latest()
        assert "camera" in str(err.value)
        assert tape.commands[-1][1:3] == ("camera", "latest") and "DeviceTimeout" in tape.commands[-1][3]


# -- bounds and the index --------------------------------------------------------------------------


class _Failing(CellSkill):
    """Fails at once (a skill for the black box's tests)."""

    INPUT_PORTS: dict[str, Any] = {}
    OUTPUT_PORTS: dict[str, Any] = {}

    def step(self) -> Status:
        return self.fail("on purpose")

    def measurements(self) -> dict[str, Any]:
        return {"answer": 42}

    def annotations(self) -> dict[str, Any]:
        return {"tip": (10.0, 20.0), "reference": (30.0, 40.0)}


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _frame(n: int, value: int = 128) -> Frame:
    return Frame(image=np.full((60, 80), value, np.uint8), timestamp=n / 30.0, number=n)


def _box(tmp_path: Path, **settings: Any) -> tuple[BlackBox, _Clock, _Failing]:
    clock = _Clock()
    box = BlackBox(tmp_path, clock, Settings(**settings), wire=lambda: "W7")
    root = py_trees.composites.Sequence("Root", memory=True)
    skill = _Failing("the skill")
    root.add_children([py_trees.behaviours.Success("ok"), skill])
    skill.clock = clock  # type: ignore[assignment]
    skill.blackbox = box
    return box, clock, skill


def _tick(skill: _Failing) -> None:
    """Tick the skill's tree once: the skill fails, its own update() tells the black box."""
    skill.parent.tick_once()
    assert skill.status is Status.FAILURE


def test_an_entry_has_its_frames_signals_and_account_and_its_index_line(tmp_path):
    box, clock, skill = _box(tmp_path, frames=2)
    for n in range(5):
        box.tape.note_frame(_frame(n, 40 * n))
        box.tape.note("force1", 0.1 * n, n / 30.0)
    clock.t = 0.2
    box.tick = lambda: 17
    _tick(skill)
    [line] = list(read_index(tmp_path))
    assert set(line) == LINE_KEYS
    assert line["tick"] == 17 and line["t"] == 0.2 and line["wire"] == "W7"
    assert line["node"] == "Root > the skill" and line["node_id"] == 2  # depth first, as the tick log numbers
    assert line["dir"] == "blackbox/17-the_skill"
    folder = tmp_path / line["dir"]
    assert sorted(line["files"]) == sorted(p.name for p in folder.iterdir())
    assert [f for f in line["files"] if f.endswith(".png")] == ["frame-000003.png", "frame-000004.png"]
    png = cv2.imread(str(folder / "frame-000004.png"))
    assert png.shape == (120, 160, 3)  # scale 2
    # the annotations are drawn: the tip's red cross near (10, 20) px, scaled
    patch = png[36:46, 16:26]
    assert (patch[..., 2] > 200).any() and (patch[..., 0] < 100).any()
    account = json.loads((folder / "account.json").read_text())
    assert account["skill"] == "_Failing" and account["reason"] == "on purpose"
    assert account["measurements"] == {"answer": 42} and account["phase"] == "start"
    rows = list(csv.reader((folder / "signals.csv").open()))
    assert rows[0] == ["t", "force1"] and len(rows) == 1 + 5


def test_the_first_entries_and_the_latest_are_kept(tmp_path):
    box, clock, skill = _box(tmp_path, first=2, frames=1)
    box.tape.note_frame(_frame(1))
    for tick in range(1, 8):
        clock.t = tick / 10
        box.tick = lambda tick=tick: tick
        _tick(skill)
    lines = list(read_index(tmp_path))
    assert [ln["tick"] for ln in lines] == [1, 2, 7]
    assert sorted(p.name for p in (tmp_path / "blackbox").iterdir() if p.is_dir()) == \
        ["1-the_skill", "2-the_skill", "7-the_skill"]
    assert box.failures == 7 and box.dropped == 4


def test_the_byte_budget_holds(tmp_path):
    budget = 20_000
    box, _, skill = _box(tmp_path, first=100, frames=1, max_bytes=budget)
    rng = np.random.default_rng(0)
    box.tape.note_frame(Frame(image=rng.integers(0, 255, (30, 30), dtype=np.uint8), timestamp=0.0, number=0))
    for tick in range(1, 60):
        box.tick = lambda tick=tick: tick
        _tick(skill)
    used = sum(p.stat().st_size for p in (tmp_path / "blackbox").rglob("*") if p.is_file() and p.name != INDEX)
    assert used <= budget
    lines = list(read_index(tmp_path))
    has_png = [any(f.endswith(".png") for f in ln["files"]) for ln in lines]
    assert has_png[0] and not has_png[-1]  # frames are left out first, then whole entries
    assert box.dropped == 59 - len(lines) > 0
    assert len(lines) == len([p for p in (tmp_path / "blackbox").iterdir() if p.is_dir()])


def test_a_skill_whose_account_raises_still_gets_its_entry(tmp_path):
    _, _, skill = _box(tmp_path)

    def broken() -> dict[str, Any]:
        raise RuntimeError("oops")

    skill.account = broken  # type: ignore[method-assign]
    _tick(skill)
    [line] = list(read_index(tmp_path))
    account = json.loads((tmp_path / line["dir"] / "account.json").read_text())
    assert account["account_error"] == "RuntimeError: oops"


def test_a_bad_blackbox_section_is_a_located_error(tmp_path):
    cell_file = _cell_copy(tmp_path, "  blackbox: {frames: -1}\n")
    with pytest.raises(ConfigError) as err, open_sim() as cell:
        from pinsert.hal.cellconfig import open_cell

        with open_cell(cell_file) as bad:
            open_blackbox(bad, tmp_path)
    assert "options.blackbox.frames" in str(err.value) and f"{cell_file}:" in str(err.value)
    assert cell is not None
    assert main(["run", "insert_pin", "--cell", str(cell_file), "--out", str(tmp_path / "run"), "--ticks", "5"]) == 2


def _cell_copy(tmp_path: Path, options: str = "", faults: str = "") -> Path:
    text = (ROOT / "configs/cells/sim.yaml").read_text()
    text = text.replace("../connectors", str(ROOT / "configs/connectors"))
    at = text.index("\noptions:") + 1
    end = text.index("\n", at)
    text = text[: end + 1] + options + text[end + 1:]
    if faults:
        text = text.replace("    faults: []", f"    faults: {faults}", 1)
    out = tmp_path / "cell.yaml"
    out.write_text(text)
    return out


def test_a_tree_run_keeps_the_black_box_its_index_names_nodes_as_the_tick_log(tmp_path, capsys):
    cell_file = _cell_copy(tmp_path, faults="[{kind: connector_missing}]")
    out = tmp_path / "run"
    assert main(["run", "insert_pin", "--cell", str(cell_file), "--out", str(out), "--time", "8"]) == 1
    lines = list(read_index(out))
    assert lines, capsys.readouterr().out
    log = read(out / "ticks.jsonl")
    by_id = {n["id"]: n for n in log.nodes}
    for line in lines:
        assert set(line) == LINE_KEYS and line["wire"] is None
        names, i = [], line["node_id"]
        while i is not None:
            names.append(by_id[i]["name"])
            i = by_id[i]["parent"]
        assert line["node"] == " > ".join(reversed(names))
        # the tick is the one in which the tick log saw that node turn FAILURE
        assert log.state_at(line["tick"]).status[line["node_id"]] == "FAILURE"
        assert all((out / line["dir"] / f).is_file() for f in line["files"])
    first = json.loads((out / lines[0]["dir"] / "account.json").read_text())
    assert first["skill"] == "PlaceConnector" and "empty" in first["reason"]
    assert main(["run", "insert_pin", "--cell", str(cell_file), "--out", str(tmp_path / "off"), "--time", "8",
                 "--no-blackbox"]) == 1
    assert not (tmp_path / "off" / "blackbox").exists()


# -- whole jobs (slow) ---------------------------------------------------------------------------


def _one_wire(tmp_path: Path) -> Path:
    job = tmp_path / "one.yaml"
    job.write_text("pinsert_job: 1\njob: one\nconnector: circular13\n"
                   f"tree: {json.dumps(str(ROOT / 'trees/harness.yaml'))}\norder: as_given\n"
                   "pin: {type: silver_064, protrusion_mm: [10, 40]}\nwires:\n  - {wire: W1, hole: 1}\n")
    return job


def _black_frames_at(skill: str, seen: dict[str, Any]) -> Any:
    """A post-tick probe: black frames for 0.45 s from the first tick ``skill`` runs (the worst moment: a servo)."""

    def probe(runner: Any) -> None:
        if "onset" in seen:
            return
        if any(n.name == skill and n.status == Status.RUNNING for n in runner.root.iterate()):
            seen["onset"] = runner.cell.clock.now()
            oracle_for(runner.cell).inject({"kind": "black_frames", "duration": 0.45})

    return probe


@pytest.mark.slow
def test_black_frames_leave_an_entry_and_the_black_box_does_not_change_the_run(tmp_path):
    job = _one_wire(tmp_path)
    runs, onsets = {}, []
    for on in (True, False):
        out, seen = tmp_path / ("on" if on else "off"), {}
        runs[on] = run_job(job, None, 0, out, progress=False, blackbox=on,
                           post_tick=[_black_frames_at("advance_to_strip", seen)])
        assert "onset" in seen
        onsets.append(seen["onset"])
    assert onsets[0] == onsets[1]
    assert not (tmp_path / "off" / "blackbox").exists()
    for r in runs.values():
        r["summary"].pop("wall_time_s")
    assert runs[True] == runs[False]
    ticks = [read(tmp_path / d / "ticks.jsonl").end["ticks"] for d in ("on", "off")]
    assert ticks[0] == ticks[1]

    lines = list(read_index(tmp_path / "on"))
    # the entry of the skill that failed while the frames were black
    entry = next(ln for ln in lines if onsets[0] <= ln["t"] <= onsets[0] + 0.45 + 0.2)
    assert entry["node"].endswith("advance_to_strip")
    assert entry["wire"] == "W1"
    folder = tmp_path / "on" / entry["dir"]
    account = json.loads((folder / "account.json").read_text())
    assert account["skill"] == "AdvanceToStrip" and "strip 2" in account["reason"]
    assert account["phase_name"] == "SERVOING" and account["measurements"]["servo_state"] == "failed"
    assert set(account["params"]) >= {"fast_speed", "creep_px"} and "reference" in account["inputs"]
    # the frames the skill used, the newest black (the fault), annotated
    pngs = sorted(f for f in entry["files"] if f.endswith(".png"))
    assert len(pngs) == 3
    newest = cv2.imread(str(folder / pngs[-1]), cv2.IMREAD_GRAYSCALE)
    assert np.median(newest) < 5
    assert np.median(cv2.imread(str(folder / pngs[0]), cv2.IMREAD_GRAYSCALE)) > 5 or len(pngs) == 1
    header, *rows = list(csv.reader((folder / "signals.csv").open()))
    assert {"force1", "force2", "wrist.z", "robot.y", "camera.frame"} <= set(header)
    times = [float(r[0]) for r in rows]
    assert times == sorted(times) and times[-1] <= entry["t"] + 1e-9 and times[0] >= entry["t"] - 2.0 - 1e-9
    z = [r[header.index("wrist.z")] for r in rows if r[header.index("wrist.z")]]
    assert z, "the wrist's z, read by the servo, is in the signals"


@pytest.mark.parametrize(("keep", "outcomes", "calls"), [
    ("all", ["failed"], [(True, None)]),
    ("none", ["failed"], [(False, False)]),
    ("failures", ["inserted"], [(False, False)]),
    ("failures", ["failed", "failed"], [(False, False), (True, None)]),  # the rerun keeps it, as the cell says
])
def test_trials_keep_the_black_box_of_the_trials_they_keep(tmp_path, monkeypatch, keep, outcomes, calls):
    from pinsert.app import jobs
    from pinsert.app.trials import make_specs, run_trial

    seen: list[tuple[bool, Any]] = []
    answers = iter(outcomes)

    def fake_run_job(*args: Any, ticklog: bool, blackbox: Any = "missing", **kw: Any) -> dict[str, Any]:
        seen.append((ticklog, blackbox))
        inserted = next(answers) == "inserted"
        return {"wires": [{"inserted": inserted, "lateral_error_mm": 0.01 if inserted else None, "peak_force_n": 4.0,
                           "reason": None if inserted else "on purpose", "cycle_time_s": 1.0, "outcome": "x"}],
                "summary": {"reason": "success", "true_peak_force_n": 4.0, "cell_time_s": 2.0}}

    monkeypatch.setattr(jobs, "run_job", fake_run_job)
    [spec] = make_specs(1, 0, [], tmp_path, keep=keep)
    run_trial(spec)
    assert seen == calls
