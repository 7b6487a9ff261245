"""``pinsert run TREE`` on a cell installs the safety handlers a job installs (issue 12)."""

from __future__ import annotations

from pathlib import Path

from pinsert.app.cli import main

ROOT = Path(__file__).resolve().parent.parent


def _cell_with(tmp_path: Path, fault: str) -> Path:
    text = (ROOT / "configs/cells/sim.yaml").read_text()
    assert "    faults: []" in text
    cell = tmp_path / "sim_fault.yaml"
    cell.write_text(text.replace("    faults: []", f"    faults: [{fault}]"))
    return cell


def test_a_tree_run_stops_when_a_force_sensor_goes_silent(tmp_path, capsys):
    # before: a tree run had no device-health guard; the silent gauge met only the skill that read it
    cell = _cell_with(tmp_path, "{kind: force_silent, sensor: 1, start: 0.5}")
    code = main(["run", str(ROOT / "trees/teach_reference.yaml"), "--cell", str(cell), "--out", str(tmp_path / "r"),
                 "--no-blackbox"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "FAILURE (device fault: force1 stale" in out and "all motion stopped" in out, out
    ticks = int(out.split(" after ")[1].split(" ticks")[0])
    assert ticks <= 520, out  # within a tick of the gauge's last sample (tick_hz 1000, silent at 0.5 s)


def test_the_tree_run_uses_the_jobs_own_handlers(monkeypatch, tmp_path, capsys):
    from pinsert.app import jobs

    seen: list[str] = []
    real = jobs._handlers

    def spy(cell):  # type: ignore[no-untyped-def]
        handlers = real(cell)
        seen.extend(type(h).__name__ for h in handlers)
        return handlers

    monkeypatch.setattr(jobs, "_handlers", spy)
    main(["run", str(ROOT / "trees/teach_reference.yaml"), "--no-log", "--ticks", "50"])
    assert seen == ["DeviceHealthGuard", "ForceWatchdog", "ContactGuard"]
