"""``trials.csv``: writing and reading the trial rows, and summarising a CSV again."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pinsert.app.trials.stats import summarise
from pinsert.app.trials.variations import CSV_COLUMNS, VARIATIONS
from pinsert.base.errors import ConfigError


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write the trial rows (sorted by index) as CSV with :data:`CSV_COLUMNS`."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in sorted(rows, key=lambda r: int(r["index"])):
            w.writerow({k: _fmt(r.get(k, "")) for k in CSV_COLUMNS})


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Trial rows from a ``trials.csv`` (or the ``trials.partial.csv`` of a run that was stopped).

    Raises:
        ConfigError: the file is missing or is not a trials CSV.
    """
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            missing = {"index", "outcome", "cause", "lateral_error_mm", "peak_force_n", "cycle_time_s"} - set(
                reader.fieldnames or [])
            if missing:
                raise ConfigError(f"{path} is not a trials CSV (no column {', '.join(sorted(missing))})")
            rows: list[dict[str, Any]] = []
            for raw in reader:
                row: dict[str, Any] = dict(raw)
                for k, v in raw.items():
                    if k in ("outcome", "cause", "finish", "rerun_differs") or v in ("", None):
                        continue
                    try:
                        row[k] = float(v) if k not in ("index", "seed", "hole") else int(v)
                    except ValueError:
                        raise ConfigError(f"{path}: column {k} of trial {raw.get('index')} is not a number: "
                                          f"'{v}'") from None
                if row.get("lateral_error_mm") == "":
                    row["lateral_error_mm"] = None
                rows.append(row)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    return rows


def summarise_csv(path: Path, out_dir: Path, *, plots: bool = True) -> dict[str, Any]:
    """Summary and plots again from a trials CSV: ``summary.json`` and PNGs in ``out_dir``."""
    rows = read_csv(path)
    if not rows:
        raise ConfigError(f"{path} holds no trials")
    vary = [name for name in VARIATIONS if any(r.get(name) not in ("", None) for r in rows)]
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if plots:
        from pinsert.app.trials.plot import plot_trials

        plot_trials(rows, vary, out_dir)
    return summary


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.9g}"
    return "" if v is None else v
