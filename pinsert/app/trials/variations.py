"""What a trial varies, and the trials of a run: each from its own seed, each rerunnable alone."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.base import resources
from pinsert.base.errors import ConfigError
from pinsert.perception.connector import find_connector


@dataclass(frozen=True)
class Variation:
    """One randomised quantity of a trial.

    Attributes:
        name: The name given to ``--vary`` and the CSV column.
        doc: What it is, with its unit and range.
        sample: Draws a value from a numpy Generator.
        apply: Writes a value into ``(sim_overrides, job)``; ``job`` holds ``pin_type``.
        numeric: Whether the value is a number (plots bin it) or a category.
        edges: The bin edges of the summary's split of a numeric value (a bin ``[a, a]`` holds
            the value ``a`` alone); empty: by category.
    """

    name: str
    doc: str
    sample: Callable[[np.random.Generator], Any]
    apply: Callable[[Any, dict[str, Any], dict[str, Any]], None]
    numeric: bool = True
    edges: tuple[float, ...] = ()


def _set(d: dict[str, Any], path: Sequence[str], value: Any) -> None:
    for key in path[:-1]:
        d = d.setdefault(key, {})
    d[path[-1]] = value


def _apply_finish(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    job["pin_type"] = f"{value}_064"


def _apply_length(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    # The job (what the skills are told) keeps the full range [10, 40]; only the world knows L.
    job["pin_length_mm"] = float(value)


def _apply_ratio(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    job["light_ratio"] = float(value)  # needs the front level: resolved in trial_overrides


def _apply_layout(key: str) -> Callable[[Any, dict[str, Any], dict[str, Any]], None]:
    def apply(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
        job.setdefault("layout", {})[key] = float(value)  # the connector's drawing: world and job alike
    return apply


BENT_PIN_RATE = 0.1
"""With ``bent_pin`` varied, the fraction of the other pins the feeder presents bent (a bent pin is a
defect of that pin: its replacement is usually straight)."""


def _apply_bend(value: Any, sim: dict[str, Any], job: dict[str, Any]) -> None:
    # the first pin's bend, along the grasp plane's normal (zw once vertical: the direction no image
    # of the pin shows across); the pins after it are bent at the feeder's rate, in any direction
    _set(sim, ("bent_pins", "first"), float(value))
    _set(sim, ("bent_pins", "rate"), BENT_PIN_RATE)


def _sample_chamfer(r: np.random.Generator) -> float:
    none, width = r.uniform(), r.uniform(0.0, 0.3)  # two draws always: the streams stay aligned
    return 0.0 if none < 0.2 else float(width)


def _log_uniform(lo: float, hi: float) -> Callable[[np.random.Generator], float]:
    return lambda r: float(math.exp(r.uniform(math.log(lo), math.log(hi))))


VARIATIONS: dict[str, Variation] = {
    v.name: v
    for v in (
        Variation("light_level", "front light level, fraction 0.25-1.0",
                  lambda r: float(r.uniform(0.25, 1.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "level"), float(v)),
                  edges=(0.25, 0.5, 0.75, 1.0)),
        Variation("light_direction", "front light azimuth about yw, deg -30..+30 (0 = camera side)",
                  lambda r: float(r.uniform(-30.0, 30.0)),
                  lambda v, s, j: _set(s, ("lights", "front", "azimuth"), float(v)),
                  edges=(-30.0, -10.0, 10.0, 30.0)),
        Variation("finish", "pin finish, silver or gold", lambda r: str(r.choice(["silver", "gold"])),
                  _apply_finish, numeric=False),
        Variation("pin_length", "pin protrusion from the fingertips, mm 10-40",
                  lambda r: float(r.uniform(10.0, 40.0)), _apply_length, edges=(10.0, 20.0, 30.0, 40.0)),
        Variation("frame_rate", "camera frame rate, frames/s 30-120",
                  lambda r: float(r.uniform(30.0, 120.0)),
                  lambda v, s, j: _set(s, ("camera", "frame_rate"), float(v)),
                  edges=(30.0, 60.0, 90.0, 120.0)),
        # issue 17, section 4: a wider world (appended: the draws of the variations above are unchanged)
        Variation("noise", "camera read noise, sigma in grey levels 0-4",
                  lambda r: float(r.uniform(0.0, 4.0)),
                  lambda v, s, j: _set(s, ("render", "read_noise"), float(v)),
                  edges=(0.0, 1.0, 2.0, 3.0, 4.0)),
        Variation("defocus", "defocus, Gaussian blur sigma px 0-1.5",
                  lambda r: float(r.uniform(0.0, 1.5)),
                  lambda v, s, j: _set(s, ("render", "blur"), float(v)),
                  edges=(0.0, 0.5, 1.0, 1.5)),
        Variation("light_ratio", "front/back light level ratio 0.25-4 (log-uniform)",
                  _log_uniform(0.25, 4.0), _apply_ratio, edges=(0.25, 0.5, 1.0, 2.0, 4.0)),
        Variation("panel", "back-light panel behind the connector, radiance 0.1 (dim) - 1.0 (bright)",
                  lambda r: float(r.uniform(0.1, 1.0)),
                  lambda v, s, j: _set(s, ("render", "panel"), float(v)),
                  edges=(0.1, 0.4, 0.7, 1.0)),
        Variation("opening_depth", "depth of the hole's lit opening below the face, mm 0-1 (at least the chamfer)",
                  lambda r: float(r.uniform(0.0, 1.0)), _apply_layout("opening_depth"),
                  edges=(0.0, 0.25, 0.5, 0.75, 1.0)),
        Variation("chamfer", "hole lead-in chamfer (45 deg), mm 0-0.3 (none in 1 of 5)",
                  _sample_chamfer, _apply_layout("chamfer"), edges=(0.0, 0.0, 0.1, 0.2, 0.3)),
        Variation("bent_pin", "bent pin: the first pin's tip off its body's axis, mm -0.5..+0.5 (along zw once "
                  "vertical; the pins after it bent at the feeder's rate)", lambda r: float(r.uniform(-0.5, 0.5)),
                  _apply_bend,
                  edges=(-0.5, -0.25, -0.1, 0.1, 0.25, 0.5)),
    )
}
"""Every quantity a trial can vary, by name (all of them by default)."""

HOLES = tuple(range(1, 14))
"""The holes of the brief's connector (``circular13``): each trial picks one at random."""

CSV_COLUMNS = [
    "index", "seed", "hole", *VARIATIONS, "outcome", "cause", "entered_hole", "lateral_error_mm", "peak_force_n",
    "cycle_time_s", "cell_time_s", "wall_time_s", "rerun_differs", "rejected_pins",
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


def _applied(spec: TrialSpec) -> tuple[dict[str, Any], dict[str, Any]]:
    """The simulator overrides and the job's values of a trial's varied values."""
    sim: dict[str, Any] = {}
    job: dict[str, Any] = {"pin_type": "silver_064"}
    for name, value in spec.values.items():
        VARIATIONS[name].apply(value, sim, job)
    if "pin_length_mm" in job:
        length = job["pin_length_mm"]
        _set(sim, ("pin_types", job["pin_type"], "protrusion"), [length, length])
    if "light_ratio" in job:
        _set_ratio(sim, job["light_ratio"])
    return sim, job


def _set_ratio(sim: dict[str, Any], ratio: float) -> None:
    """Back level = front level / ratio; a back level that would pass 1 is 1, and the front is dimmed to keep the ratio.

    The front level is the one ``light_level`` set, else the default cell's 1.0.
    """
    front = float(sim.get("lights", {}).get("front", {}).get("level", 1.0))
    back = front / ratio
    if back > 1.0:
        back, front = 1.0, ratio
    _set(sim, ("lights", "front", "level"), front)
    _set(sim, ("lights", "back", "level"), back)


def trial_overrides(spec: TrialSpec) -> tuple[dict[str, Any], str]:
    """The simulator overrides and the job's pin type for a trial's varied values."""
    sim, job = _applied(spec)
    return sim, str(job["pin_type"])


CONNECTOR = "circular13"
"""The connector of every trial (its holes are :data:`HOLES`)."""


def trial_connector(spec: TrialSpec) -> str:
    """The job's ``connector:`` of a trial: ``circular13``, or a layout file written into the trial's folder.

    When ``chamfer`` or ``opening_depth`` are varied, the trial's connector is ``circular13``
    with that chamfer and opening depth, written as ``connector.yaml`` beside the job: the
    layout is the connector's drawing, so the world and the skills both read it. The opening
    is at least the chamfer's depth (the light comes through the chamfer's bottom or below).
    """
    layout = _applied(spec)[1].get("layout")
    if not layout:
        return CONNECTOR
    text = resources.find("connector", CONNECTOR).read_text()
    chamfer = float(layout.get("chamfer", find_connector(CONNECTOR).chamfer))
    depth = max(float(layout.get("opening_depth", chamfer)), chamfer)
    text = re.sub(r"^chamfer:.*$", f"chamfer: {chamfer:.6g}\nopening_depth: {depth:.6g}", text, count=1, flags=re.M)
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "connector.yaml").write_text(text)
    return "connector.yaml"


def trial_post_tick(spec: TrialSpec) -> list[Callable[[Any], None]] | None:
    """The trial's post-tick handlers: none (a bent pin is a pin of the simulated world, ``bent_pins``)."""
    return None


def spec_dict(spec: TrialSpec) -> dict[str, Any]:
    """A trial spec as a plain dict (for logs and reports)."""
    return asdict(spec)
