"""What a run directory holds beside its tick log, read for the viewer: wires, events, frames, black box, trace.

Every reader is defensive: a file that is absent, partial or malformed gives what can be read
(or nothing), never an error, since the run may still be writing it.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import sqlite3
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def _connect(path: Path) -> sqlite3.Connection | None:
    if not path.is_file():
        return None
    try:
        return sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1.0)
    except sqlite3.Error as exc:
        log.warning("%s: cannot open: %s", path, exc)
        return None


def wires(run_dir: Path, db_name: str = "run.db") -> list[dict[str, Any]]:
    """The wires of a job's records (``run.db``): seq, hole, ticks, outcome; [] when there is none."""
    con = _connect(run_dir / db_name)
    if con is None:
        return []
    try:
        rows = con.execute(
            "SELECT seq, hole, state, inserted, reason, started_at, finished_at, start_tick, end_tick, failures "
            "FROM wires ORDER BY seq"
        ).fetchall()
    except sqlite3.Error as exc:
        log.warning("%s: %s", run_dir / db_name, exc)
        return []
    finally:
        con.close()
    out = []
    for seq, hole, state, inserted, reason, t0, t1, k0, k1, failures in rows:
        try:
            fails = json.loads(failures)
        except ValueError:
            fails = []
        out.append({"seq": seq, "hole": hole, "state": state, "inserted": bool(inserted), "reason": reason,
                    "t0": t0, "t1": t1, "start": k0, "end": k1, "failures": fails})
    return out


def events(run_dir: Path, db_name: str = "run.db") -> list[dict[str, Any]]:
    """The events of a job's records: tick, cell time, wire, kind, detail, the cell's state."""
    con = _connect(run_dir / db_name)
    if con is None:
        return []
    try:
        rows = con.execute("SELECT t, tick, wire, kind, detail, cell FROM events ORDER BY id").fetchall()
    except sqlite3.Error as exc:
        log.warning("%s: %s", run_dir / db_name, exc)
        return []
    finally:
        con.close()
    out = []
    for t, tick, wire, kind, detail, cell in rows:
        try:
            d, c = json.loads(detail), json.loads(cell)
        except ValueError:
            d, c = {}, {}
        out.append({"t": t, "tick": tick, "wire": wire, "kind": kind, "detail": d, "cell": c})
    return out


def frames(run_dir: Path, run_events: list[dict[str, Any]], run_wires: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The saved frames with the tick each was taken at: the debug frames and the black box's.

    A debug frame ``frames/{wireNN_holeH|setup}_{phase}.png`` is the ``phase`` event of that
    wire (``NN`` its sequence number) and phase; a black-box frame is an entry's file of
    ``blackbox/index.jsonl``.
    """
    holes = {w["seq"]: w["hole"] for w in run_wires}
    out: list[dict[str, Any]] = []
    seen: set[str] = set()
    for ev in run_events:
        phase = ev["detail"].get("phase") if isinstance(ev["detail"], dict) else None
        if ev["kind"] != "phase" or not isinstance(phase, str):
            continue
        wire = ev["wire"]
        prefix = f"wire{wire:02d}_hole{holes.get(wire, '?')}" if isinstance(wire, int) else "setup"
        name = f"frames/{prefix}_{phase}.png"
        if name not in seen and (run_dir / name).is_file():
            seen.add(name)
            out.append({"file": name, "tick": ev["tick"], "t": ev["t"], "wire": wire, "what": phase})
    box = run_dir / "blackbox" / "index.jsonl"
    if box.is_file():
        for line in box.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                entry = json.loads(line)
            except ValueError:
                continue
            if not isinstance(entry, dict) or not isinstance(entry.get("tick"), int):
                continue
            folder = _box_dir(entry)
            for f in entry.get("files", []) or []:
                name = str(folder / str(f))
                if name.endswith(".png") and (run_dir / name).is_file() and name not in seen:
                    seen.add(name)
                    out.append({"file": name, "tick": entry["tick"], "t": entry.get("t", 0.0),
                                "wire": entry.get("wire"), "what": f"black box: {entry.get('node', '')}"})
    out.sort(key=lambda f: (f["tick"], f["file"]))
    return out


def _box_dir(entry: dict[str, Any]) -> Path:
    """A black-box entry's folder, relative to the run directory."""
    d = Path(str(entry.get("dir", "")))
    return d if d.parts[:1] == ("blackbox",) else Path("blackbox") / d


def blackbox_entries(run_dir: Path) -> list[dict[str, Any]]:
    """The entries of ``blackbox/index.jsonl`` (one per failed skill), in order; [] when there is none."""
    box = run_dir / "blackbox" / "index.jsonl"
    if not box.is_file():
        return []
    out = []
    for line in box.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("tick"), int):
            out.append(entry)
    return out


def blackbox_signals(run_dir: Path) -> dict[str, list[tuple[float, float | None]]]:
    """The black box's recordings (``signals.csv``: the last seconds before each failure), numeric columns only.

    A column's empty cell means "unchanged"; a recording ends with a None point, so that a plot
    leaves a gap until the next failure's recording.
    """
    out: dict[str, list[tuple[float, float | None]]] = {}
    for entry in blackbox_entries(run_dir):
        path = run_dir / _box_dir(entry) / "signals.csv"
        if not path.is_file():
            continue
        with path.open(encoding="utf-8", errors="replace", newline="") as fh:
            rows = csv.reader(fh)
            names = next(rows, [])
            if not names or names[0] != "t":
                continue
            last_t = None
            touched: set[str] = set()
            for row in rows:
                try:
                    t = float(row[0])
                except (ValueError, IndexError):
                    continue
                last_t = t
                for name, cell in zip(names[1:], row[1:], strict=False):
                    if not cell:
                        continue
                    try:
                        value = float(cell)
                    except ValueError:
                        continue  # a state ('moving', 'idle'): not plotted
                    key = f"black box: {name}"
                    out.setdefault(key, []).append((t, value))
                    touched.add(key)
            if last_t is not None:
                for key in touched:
                    out[key].append((last_t + 1e-6, None))
    return out


_TRACE_CACHE: dict[Path, tuple[int, float, dict[str, list[tuple[float, float]]]]] = {}


def trace_signals(run_dir: Path) -> dict[str, list[tuple[float, float]]]:
    """The run's signal trace (``signals.jsonl`` of :mod:`pinsert.app.trace`), numbers and booleans only.

    Each signal as ``trace: NAME`` with its points ``(t, value)`` (a boolean as 0/1; a row names
    only the signals that changed, so a step is drawn from the point where each changed). Read
    again only when the file has grown; a malformed line is skipped, never an error.
    """
    path = run_dir / "signals.jsonl"
    try:
        st = path.stat()
    except OSError:
        return {}
    if not path.is_file():
        return {}
    cached = _TRACE_CACHE.get(path)
    if cached is not None and cached[0] == st.st_size and cached[1] == st.st_mtime:
        return cached[2]
    out: dict[str, list[tuple[float, float]]] = {}
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if not isinstance(row, dict) or not isinstance(row.get("v"), dict):
                continue
            t = row.get("t")
            if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                continue
            for name, value in row["v"].items():
                if isinstance(value, bool):
                    value = float(value)
                if isinstance(value, int | float) and math.isfinite(value):
                    out.setdefault(f"trace: {name}", []).append((float(t), float(value)))
                elif isinstance(value, list) and all(isinstance(v, bool) for v in value):  # beams: each on its own
                    for i, v in enumerate(value):
                        out.setdefault(f"trace: {name}[{i}]", []).append((float(t), float(v)))
    _TRACE_CACHE[path] = (st.st_size, st.st_mtime, out)
    return out
