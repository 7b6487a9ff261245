"""Monte Carlo robustness trials: many randomised insertions on the simulated cell.

A *trial* is one harness job with a single wire into a random hole of the 13-hole
connector (the cell teaches its reference, then inserts that wire). The simulated world
already draws the fixture pose, the grasp and the pin's protrusion from its seed; a trial
also varies the quantities of :data:`VARIATIONS` (lighting, pin finish, pin length, frame
rate; camera noise, defocus, the front/back light ratio, the panel behind the connector, the
holes' opening depth and chamfer, bent pins), through ``open_cell(..., overrides={"sim": ...})``,
the job's pin type and connector layout, and a post-tick handler (a bent pin).

Every trial has its own seed, derived from the run's seed and the trial's index
(:func:`trial_seed`), so any one trial can be rerun alone::

    pinsert trials --n 2000 --seed 7 --workers 2 --out runs/trials
    pinsert trials --seed 7 --only 137 --out runs/t137     # the same trial 137, alone

:func:`run_trials` writes ``trials.csv`` (one row a trial), ``summary.json`` (the keys of
:func:`summarise`) and PNG plots of error and success against each varied quantity
(:mod:`pinsert.app.trials.plot`). Trials run in parallel over processes, or on a Dask
distributed cluster (``scheduler="tcp://host:port"``; needs ``pip install 'pinsert[cluster]'``).
The trials never influence what the skills know: only the run report reads the oracle.

The modules, one idea each: :mod:`~pinsert.app.trials.variations` (what a trial varies, the
trials of a run), :mod:`~pinsert.app.trials.trial` (one trial), :mod:`~pinsert.app.trials.stats`
(intervals, percentiles, the summary), :mod:`~pinsert.app.trials.records` (``trials.csv``),
:mod:`~pinsert.app.trials.campaign` (a run of trials), :mod:`~pinsert.app.trials.plot` (the plots).
"""

from pinsert.app.trials.campaign import run_trials
from pinsert.app.trials.records import read_csv, summarise_csv, write_csv
from pinsert.app.trials.stats import SUMMARY_KEYS, cause_key, percentile, summarise, wilson
from pinsert.app.trials.trial import FORCE_LIMIT_N, prepare_trial, run_trial
from pinsert.app.trials.variations import (
    CSV_COLUMNS,
    HOLES,
    VARIATIONS,
    TrialSpec,
    Variation,
    make_specs,
    parse_vary,
    rerun_command,
    spec_dict,
    trial_indices,
    trial_overrides,
    trial_seed,
)

__all__ = [
    "CSV_COLUMNS",
    "FORCE_LIMIT_N",
    "HOLES",
    "SUMMARY_KEYS",
    "VARIATIONS",
    "TrialSpec",
    "Variation",
    "cause_key",
    "make_specs",
    "parse_vary",
    "percentile",
    "prepare_trial",
    "read_csv",
    "rerun_command",
    "run_trial",
    "run_trials",
    "spec_dict",
    "summarise",
    "summarise_csv",
    "trial_indices",
    "trial_overrides",
    "trial_seed",
    "wilson",
    "write_csv",
]
