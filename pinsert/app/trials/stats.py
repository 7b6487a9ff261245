"""The statistics of a run of trials: Wilson intervals, percentiles, the JSON summary."""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

from pinsert.app.trials.trial import FORCE_LIMIT_N
from pinsert.app.trials.variations import VARIATIONS

SUMMARY_KEYS = ("n", "success_rate", "ci95", "lateral_error_mm", "failures", "cycle_time_s", "peak_force_n",
                "force_over_limit", "wrong_hole", "by_variation")
"""The keys of the JSON summary (issue 7; ``force_over_limit``, ``wrong_hole`` and ``by_variation``: issue 17),
in order."""


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %).

    Args:
        successes: Number of successes, ``0 <= successes <= n``.
        n: Number of trials.
        z: Normal quantile (1.96 for 95 %).

    Returns:
        ``(lo, hi)`` within ``[0, 1]``; ``(0.0, 1.0)`` when ``n`` is 0.

    Raises:
        ValueError: ``successes`` outside ``[0, n]``.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n], got {successes} of {n}")
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        lo = 0.0
    if successes == n:
        hi = 1.0
    return (lo, hi)


def percentile(values: Iterable[float], q: float) -> float | None:
    """The ``q``-th percentile (0-100, linear interpolation as numpy's default), None if empty.

    Raises:
        ValueError: ``q`` outside ``[0, 100]``.
    """
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile q must lie in [0, 100], got {q}")
    data = sorted(float(v) for v in values if v is not None and math.isfinite(v))
    if not data:
        return None
    pos = (len(data) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(data) - 1)
    return data[lo] + (data[hi] - data[lo]) * (pos - lo)


def cause_key(cause: str) -> str:
    """A failure cause without its per-trial numbers, so that alike failures count together."""
    return re.sub(r"-?\d+(\.\d+)?", "#", cause).strip() or "unknown"


def summarise(rows: Sequence[dict[str, Any]], by: Sequence[str] | None = None) -> dict[str, Any]:
    """The JSON summary of issue 7 over trial rows, split by each varied quantity (issue 17).

    Args:
        rows: Trial rows.
        by: The variations to split by (default: each of :data:`VARIATIONS` the rows hold a value of).

    Returns:
        ``{"n", "success_rate", "ci95": [lo, hi], "lateral_error_mm": {"p50", "p95", "p99", "max"},
        "failures": {cause: count}, "cycle_time_s": {"p50", "p95"}, "peak_force_n": {"max"},
        "force_over_limit": count, "wrong_hole": count, "by_variation": {name: [group, ...]}}``
        (``force_over_limit``: trials whose true peak passed the limit; a group: :func:`split`);
        a statistic of no value (no insertion) is None.
    """
    out = _figures(rows)
    names = [n for n in VARIATIONS if any(r.get(n) not in ("", None) for r in rows)] if by is None else list(by)
    out["by_variation"] = {name: split(rows, name) for name in names}
    return out


def _figures(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The summary's figures over ``rows`` (all but ``by_variation``)."""
    n = len(rows)
    ok = [r for r in rows if r["outcome"] == "inserted"]
    lo, hi = wilson(len(ok), n)
    lat = [float(r["lateral_error_mm"]) for r in ok]
    cyc = [float(r["cycle_time_s"]) for r in ok]
    peaks = [float(r["peak_force_n"]) for r in rows if r["peak_force_n"] not in ("", None)]
    fails = Counter(cause_key(str(r["cause"])) for r in rows if r["outcome"] != "inserted")
    return {
        "n": n,
        "success_rate": len(ok) / n if n else 0.0,
        "ci95": [lo, hi],
        "lateral_error_mm": {
            "p50": percentile(lat, 50), "p95": percentile(lat, 95), "p99": percentile(lat, 99),
            "max": max(lat) if lat else None,
        },
        "failures": dict(fails.most_common()),
        "cycle_time_s": {"p50": percentile(cyc, 50), "p95": percentile(cyc, 95)},
        "peak_force_n": {"max": max(peaks) if peaks else None},
        "force_over_limit": sum(p > FORCE_LIMIT_N for p in peaks),
        "wrong_hole": sum(r["outcome"] == "wrong_hole" for r in rows),
    }


def _bin_of(value: float, edges: Sequence[float]) -> int:
    """The bin of ``value``: ``[a, a]`` holds ``a`` alone, ``[a, b)`` else (the last one closed); clamped."""
    last = len(edges) - 2
    for i in range(last + 1):
        a, b = edges[i], edges[i + 1]
        if a == b:
            if value == a:
                return i
        elif a <= value < b:
            return i
    return 0 if value < edges[0] else last


def _label(edges: Sequence[float], i: int) -> str:
    a, b = edges[i], edges[i + 1]
    return f"{a:g}" if a == b else f"{a:g}-{b:g}"


def split(rows: Sequence[dict[str, Any]], name: str) -> list[dict[str, Any]]:
    """The figures of ``rows`` by the value of variation ``name`` (trials without a value are left out).

    Returns:
        One group a bin of :attr:`Variation.edges` (a category for a category), in order:
        ``{"value": label, "n", "success_rate", "ci95", "lateral_p99_mm", "peak_max_n", "over_limit",
        "wrong_hole", "failures"}``; empty bins are left out.
    """
    var = VARIATIONS[name]
    groups: dict[str, list[dict[str, Any]]] = {}
    have = [r for r in rows if r.get(name) not in ("", None)]
    if var.numeric and len(var.edges) >= 2:
        order = [_label(var.edges, i) for i in range(len(var.edges) - 1)]
        for r in have:
            groups.setdefault(order[_bin_of(float(r[name]), var.edges)], []).append(r)
    else:
        order = sorted({str(r[name]) for r in have})
        for r in have:
            groups.setdefault(str(r[name]), []).append(r)
    out = []
    for label in order:
        if label not in groups:
            continue
        f = _figures(groups[label])
        out.append({"value": label, "n": f["n"], "success_rate": f["success_rate"], "ci95": f["ci95"],
                    "lateral_p99_mm": f["lateral_error_mm"]["p99"], "peak_max_n": f["peak_force_n"]["max"],
                    "over_limit": f["force_over_limit"], "wrong_hole": f["wrong_hole"],
                    "failures": f["failures"]})
    return out


def split_table(summary: dict[str, Any]) -> str:
    """The summary's split by variation as text: one line a bin (success with its 95 % CI, lateral p99, peak, wrong)."""
    lines = []
    for name, groups in summary.get("by_variation", {}).items():
        lines.append(f"by {name} ({VARIATIONS[name].doc}):")
        for g in groups:
            lo, hi = g["ci95"]
            p99, peak = g["lateral_p99_mm"], g["peak_max_n"]
            lines.append(f"  {g['value']:>11}  n {g['n']:>4}  success {100 * g['success_rate']:6.2f} % "
                         f"({100 * lo:.1f}-{100 * hi:.1f})  lateral p99 {'-' if p99 is None else f'{p99:.3f}'} mm  "
                         f"peak {'-' if peak is None else f'{peak:.2f}'} N  wrong hole {g['wrong_hole']}")
    return "\n".join(lines)
