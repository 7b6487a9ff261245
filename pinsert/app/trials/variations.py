"""What a trial varies, and the trials of a run: each from its own seed, each rerunnable alone."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.base import resources
from pinsert.base.errors import ConfigError


@dataclass(frozen=True)
class Variation:
    """One randomised quantity of a trial.

    Attributes:
        name: The name given to ``--vary`` and the CSV column.
        doc: What it is, with its unit and range.
        sample: Draws a value from a numpy Generator.
        apply: Writes a value into ``(sim_overrides, job)``; ``job`` holds ``pin_type``.
        numeric: Whether the value is a number (plots bin it) or a category.
    """

    name: str
    doc: str
    sample: Callable[[np.random.Generator], Any]
    apply: Callable[[Any, dict[str, Any], dict[str, Any]], None]
    numeric: bool = True


def _set(d: dict[str, Any], path: Sequence[str], value: Any) -> None:
    for key in path[:-1]:
        d = d.setdefault(key, {})
    d[path[-1]] = value


def _apply_finish(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    job["pin_type"] = f"{value}_064"


def _apply_length(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    # The job (what the skills are told) keeps the full range [10, 40]; only the world knows L.
    job["pin_length_mm"] = float(value)


VARIATIONS: dict[str, Variation] = {
    v.name: v
    for v in (
        Variation("light_level", "front light level, fraction 0.25-1.0",
                  lambda r: float(r.uniform(0.25, 1.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "level"), float(v))),
        Variation("light_direction", "front light azimuth about yw, deg -30..+30 (0 = camera side)",
                  lambda r: float(r.uniform(-30.0, 30.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "azimuth"), float(v))),
        Variation("finish", "pin finish, silver or gold", lambda r: str(r.choice(["silver", "gold"])),
                  _apply_finish, numeric=False),
        Variation("pin_length", "pin protrusion from the fingertips, mm 10-40",
                  lambda r: float(r.uniform(10.0, 40.0)), _apply_length),
        Variation("frame_rate", "camera frame rate, frames/s 30-120",
                  lambda r: float(r.uniform(30.0, 120.0)),
                  lambda v, s, j: _set(s, ("camera", "frame_rate"), float(v))),
    )
}
"""Every quantity a trial can vary, by name (all of them by default)."""

HOLES = tuple(range(1, 14))
"""The holes of the brief's connector (``circular13``): each trial picks one at random."""

CSV_COLUMNS = [
    "index", "seed", "hole", *VARIATIONS, "outcome", "cause", "entered_hole", "lateral_error_mm", "peak_force_n",
    "cycle_time_s", "cell_time_s", "wall_time_s", "rerun_differs",
]
"""The columns of ``trials.csv`` (a variation not varied is left empty)."""


def parse_vary(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """The variation names of ``--vary`` (comma-separated; ``all``, ``none`` or None).

    Raises:
        ConfigError: an unknown name (the message lists the known ones).
    """
    if text is None:
        return tuple(VARIATIONS)
    items = [t.strip() for t in (text.split(",") if isinstance(text, str) else text) if t.strip()]
    if items in (["all"], []):
        return tuple(VARIATIONS) if items == ["all"] else ()
    if items == ["none"]:
        return ()
    for name in items:
        if name not in VARIATIONS:
            raise ConfigError(f"unknown variation '{name}'; known: {', '.join(VARIATIONS)} (or all, none)")
    return tuple(dict.fromkeys(items))


def trial_seed(seed: int, index: int) -> int:
    """The world seed of trial ``index`` of a run with ``seed`` (independent streams, 31 bits)."""
    state = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(index)]).generate_state(1)
    return int(state[0]) & 0x7FFFFFFF


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs (picklable: it travels to worker processes).

    Attributes:
        index: The trial's index in its run.
        seed: The world seed (:func:`trial_seed`).
        hole: The hole the wire goes into.
        values: The varied quantities, by variation name.
        out_dir: The trial's own directory (job file, results, tick log, frames).
        cell: The cell config file.
        tree: The harness tree file.
        keep: ``"failures"``: a failed trial runs again with a tick log (kept with its frames);
            ``"all"``: every trial keeps its tick log and frames; ``"none"``: no tick log.
    """

    index: int
    seed: int
    hole: int
    values: dict[str, Any]
    out_dir: str
    cell: str
    tree: str
    keep: str = "failures"


def trial_indices(n: int, only: Sequence[int] | None, keep: str) -> Sequence[int]:
    """The indices of a run's trials: ``0..n-1``, or ``only``.

    Raises:
        ConfigError: ``n`` < 1 without ``only``, a negative index, a bad ``keep``.
    """
    if keep not in ("failures", "all", "none"):
        raise ConfigError(f"keep must be failures, all or none, got '{keep}'")
    if only is None:
        if n < 1:
            raise ConfigError(f"--n must be at least 1, got {n}")
        return range(n)
    indices = list(only)
    bad = [i for i in indices if i < 0]
    if bad:
        raise ConfigError(f"trial indices must be >= 0, got {bad}")
    return indices


def make_specs(
    n: int,
    seed: int,
    vary: Sequence[str],
    out_dir: Path,
    *,
    only: Sequence[int] | None = None,
    cell: Path | None = None,
    tree: Path | None = None,
    keep: str = "failures",
) -> list[TrialSpec]:
    """The trials of a run: indices ``0..n-1`` (or ``only``), each from its own random stream.

    A trial's hole and varied values depend only on ``(seed, index)``, never on ``n`` or on
    which variations are varied, so ``--only 137`` reproduces trial 137 exactly.

    Raises:
        ConfigError: ``n`` < 1, an index outside ``[0, n)`` when ``n`` is given, a bad ``keep``.
    """
    indices = trial_indices(n, only, keep)
    cell_file = (cell or resources.find("cell", "sim")).resolve()
    tree_file = (tree or resources.find("tree", "harness")).resolve()
    if not cell_file.exists():
        raise ConfigError(f"cell config '{cell_file}' not found")
    if not tree_file.exists():
        raise ConfigError(f"tree file '{tree_file}' not found")
    specs = []
    for i in indices:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(i), 1]))
        hole = int(rng.choice(HOLES))
        drawn = {name: v.sample(rng) for name, v in VARIATIONS.items()}  # always all: streams stay aligned
        values = {name: drawn[name] for name in vary}
        specs.append(TrialSpec(i, trial_seed(seed, i), hole, values, str(out_dir / "trials" / f"t{i:05d}"),
                               str(cell_file), str(tree_file), keep))
    return specs


def rerun_command(seed: int, index: int, vary: Sequence[str]) -> str:
    """The command that reruns one trial alone."""
    extra = "" if tuple(vary) == tuple(VARIATIONS) else f" --vary {','.join(vary) or 'none'}"
    return f"pinsert trials --seed {seed} --only {index}{extra}"


def trial_overrides(spec: TrialSpec) -> tuple[dict[str, Any], str]:
    """The simulator overrides and the job's pin type for a trial's varied values."""
    sim: dict[str, Any] = {}
    job: dict[str, Any] = {"pin_type": "silver_064"}
    for name, value in spec.values.items():
        VARIATIONS[name].apply(value, sim, job)
    if "pin_length_mm" in job:
        length = job["pin_length_mm"]
        _set(sim, ("pin_types", job["pin_type"], "protrusion"), [length, length])
    return sim, str(job["pin_type"])


def spec_dict(spec: TrialSpec) -> dict[str, Any]:
    """A trial spec as a plain dict (for logs and reports)."""
    return asdict(spec)
