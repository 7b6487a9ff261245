"""PNG plots of a trial run: lateral error and success rate against each varied quantity.

Needs matplotlib (a dependency of pinsert); drawn off-screen with the Agg backend.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.app.trials.stats import wilson
from pinsert.app.trials.variations import VARIATIONS, Variation

log = logging.getLogger(__name__)


def _bins(values: np.ndarray, k: int) -> np.ndarray:
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi <= lo:
        hi = lo + 1e-9
    return np.linspace(lo, hi, k + 1)


def plot_trials(rows: Sequence[dict[str, Any]], vary: Sequence[str], out_dir: Path) -> list[Path]:
    """Write ``error_vs_NAME.png`` and ``success_vs_NAME.png`` for each varied quantity.

    Args:
        rows: Trial rows (:func:`pinsert.app.trials.run_trial`).
        vary: The varied quantities' names.
        out_dir: Where the PNGs go.

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")

    written: list[Path] = []
    for name in vary:
        var = VARIATIONS[name]
        raw: list[Any] = [r.get(name) for r in rows]
        written.append(_error_plot(rows, var, raw, out_dir / f"error_vs_{name}.png"))
        written.append(_success_plot(rows, var, raw, out_dir / f"success_vs_{name}.png"))
    log.info("wrote %d plots to %s", len(written), out_dir)
    return written


def _error_plot(rows: Sequence[dict[str, Any]], var: Variation, raw: list[Any], path: Path) -> Path:
    """Lateral error against the quantity (inserted trials): a scatter, or a box per category."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if var.numeric:
        xs = np.array([float(v) for v in raw])
        ys = np.array([float(r["lateral_error_mm"]) if r["outcome"] == "inserted" else np.nan for r in rows])
        good = np.isfinite(ys)
        ax.scatter(xs[good], ys[good], s=8, alpha=0.6, label="inserted")
    else:
        cats = sorted({str(v) for v in raw})
        data = [[float(r["lateral_error_mm"]) for r, v in zip(rows, raw, strict=True)
                 if str(v) == c and r["outcome"] == "inserted"] for c in cats]
        ax.boxplot([d or [np.nan] for d in data], tick_labels=cats)
    ax.set_xlabel(var.doc)
    ax.axhline(0.1, color="r", lw=0.8, ls="--", label="target p99 0.1 mm")
    ax.set_ylabel("lateral error at insertion, mm")
    ax.set_title(f"lateral error vs {var.name} ({len(rows)} trials)")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def _success_plot(rows: Sequence[dict[str, Any]], var: Variation, raw: list[Any], path: Path) -> Path:
    """Success rate against the quantity (binned, or per category), with Wilson intervals."""
    import matplotlib.pyplot as plt

    ok = [r["outcome"] == "inserted" for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if var.numeric:
        xs = np.array([float(v) for v in raw])
        edges = _bins(xs, min(10, max(1, len(rows) // 20)))
        idx = np.clip(np.digitize(xs, edges) - 1, 0, len(edges) - 2)
        labels = [(edges[i] + edges[i + 1]) / 2 for i in range(len(edges) - 1)]
        groups = [[o for o, j in zip(ok, idx, strict=True) if j == i] for i in range(len(edges) - 1)]
        width = float(edges[1] - edges[0]) * 0.8
    else:
        cats = sorted({str(v) for v in raw})
        labels = list(range(len(cats)))
        groups = [[o for o, v in zip(ok, raw, strict=True) if str(v) == c] for c in cats]
        width = 0.6
    rates = [sum(g) / len(g) if g else np.nan for g in groups]
    cis = [wilson(sum(g), len(g)) if g else (np.nan, np.nan) for g in groups]
    err = np.array([[r - c[0] for r, c in zip(rates, cis, strict=True)],
                    [c[1] - r for r, c in zip(rates, cis, strict=True)]])
    ax.bar(labels, rates, width=width, yerr=err, capsize=3, alpha=0.7)
    if not var.numeric:
        ax.set_xticks(labels, cats)
    ax.axhline(0.995, color="r", lw=0.8, ls="--", label="target 99.5 %")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel(var.doc)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_title(f"success vs {var.name} ({len(rows)} trials)")
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write and close a figure; its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
