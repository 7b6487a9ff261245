"""``pinsert show`` on the demo job with a fault injected in the simulated cell: the first entry names the cause.

Three faults of ``hal/sim/faults.py``: a fingertip force sensor that goes silent and black
camera frames (both during the first wire, 14 s in), and a wrist axis that stalls (2 s in,
during the teach: its timeouts take 15 s of cell time). The cause is what the cell said
(the health guard, the witness), never the simulator's truth; what the tree did afterwards
comes after it, and the job's outcome never reads SUCCESS alone.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pinsert.app.cli import main
from pinsert.app.jobs import run_job
from pinsert.bt.show import summary
from pinsert.bt.ticklog import read

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "configs" / "jobs" / "demo.yaml"
SIM_YAML = ROOT / "configs" / "cells" / "sim.yaml"

pytestmark = pytest.mark.slow


def _entries(text: str) -> list[str]:
    """The failure entries of a summary (each entry's lines joined), in causal order."""
    body = text.split("what went wrong, in causal order", 1)[1].split("\nwires", 1)[0]
    out: list[str] = []
    for line in body.splitlines()[1:]:
        if line.startswith("  #"):
            out.append(line.strip())
        elif line.startswith("     ") and out:
            out[-1] += "\n" + line.strip()
        else:
            break
    return out


def _job(tmp_path: Path, fault: dict[str, Any], start: float) -> tuple[dict[str, Any], str]:
    out = tmp_path / "run"
    results = run_job(DEMO, None, 3, out, progress=False, overrides={"sim": {"faults": [{**fault, "start": start}]}})
    return results, summary(read(out / "ticks.jsonl"))


def test_a_silent_force_sensor(tmp_path: Path) -> None:
    results, text = _job(tmp_path, {"kind": "force_silent", "sensor": 1}, 14.0)
    assert results["summary"]["inserted"] == 0
    print(text)
    first = _entries(text)[0]
    assert first.startswith("#1 the run was stopped: device fault: force1 stale (force1: no fresh sample"), first
    assert "\ntick 14011, t = 14.01" in first and "wire 1 (W3, hole 12)" in first
    assert "\nwhile running: " in first and "procedure.yaml:" in first  # the node, with FILE:LINE
    assert "\nlogged: ERROR pinsert.hal.health: device-health guard: device fault: force1 stale" in first
    assert "outcome: tree FAILURE (device fault: force1 stale" in text and ", 0/3 wires inserted" in text
    wire = text.split("\n  wire W3: hole 12, entered -: stopped\n", 1)[1]  # the stop ended it mid-wire
    assert wire.startswith("    reason: device fault: force1 stale")
    assert "SUCCESS  acquire_pin" in wire  # the skills it went through, with their results
    assert "\n  wire W1: hole 1, entered -: not_attempted\n" in text
    # the skill the stop halted keeps its black box: what it saw up to the stop, and the stop as its cause
    assert "\nblack box: blackbox/" in first and "account.json" in first
    index = [json.loads(line) for line in (tmp_path / "run" / "blackbox" / "index.jsonl").read_text().splitlines()]
    assert index[-1]["stopped_by"].startswith("device fault: force1 stale") and index[-1]["tick"] == 14011
    account = json.loads((tmp_path / "run" / index[-1]["dir"] / "account.json").read_text())
    assert account["reason"].startswith("device fault: force1 stale")


def test_black_camera_frames(tmp_path: Path) -> None:
    results, text = _job(tmp_path, {"kind": "black_frames"}, 14.0)
    assert results["summary"]["inserted"] == 0
    print(text)
    first = _entries(text)[0]
    assert first.startswith("#1 the run was stopped: device fault: camera gone (only black frames for 0.50 s)"), first
    assert "wire 1 (W3, hole 12)" in first
    assert "SUCCESS (success)" not in text and ", 0/3 wires inserted" in text
    assert "\nblack box: blackbox/" in first and "frame-" in first  # the black frames the skill was given


def test_a_stalled_wrist_axis_and_pinsert_run_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = SIM_YAML.read_text().replace("connectors_dir: ../connectors",
                                        f"connectors_dir: {SIM_YAML.parent.parent / 'connectors'}")
    old = "    faults: []"
    assert old in text
    cell = tmp_path / "cell.yaml"
    cell.write_text(text.replace(old, "    faults: [{kind: axis_stall, axis: wrist.x, start: 2.0}]", 1))
    out = tmp_path / "out"
    assert main(["run", "demo", "--cell", str(cell), "--out", str(out), "--quiet"]) == 1  # no wire went in
    capsys.readouterr()
    assert main(["show", str(out / "ticks.jsonl")]) == 0
    shown = capsys.readouterr().out
    print(shown)
    entries = _entries(shown)
    # an axis in FAULT ends the job at once (pinsert.app.witness): no recovery branch drives around it
    assert entries[0].startswith("#1 the run was stopped: device fault: wrist.x faulted (axis in FAULT) at 2.001 s")
    assert "\ntick 2001, t = 2.00" in entries[0] and "\nwhile running: acquire_pin" in entries[0]
    assert "logged: ERROR pinsert.app.witness: device fault: wrist.x fault at 2.001 s" in entries[0]
    assert len(entries) == 1, entries  # nothing ran after it
    assert "outcome: tree FAILURE (device fault: wrist.x faulted" in shown and "0/3 wires inserted" in shown
    assert "branches chosen" in shown  # harness.yaml's 'Carried over' check: not a failure
    capsys.readouterr()
    assert main(["show", str(out / "ticks.jsonl"), "--errors", "--node", "acquire_pin"]) == 0
    only = capsys.readouterr().out
    print(only)
    assert "#1 the run was stopped: device fault: wrist.x faulted" in only
