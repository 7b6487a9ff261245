"""The statistics of a run of trials: Wilson intervals, percentiles, the JSON summary."""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

SUMMARY_KEYS = ("n", "success_rate", "ci95", "lateral_error_mm", "failures", "cycle_time_s", "peak_force_n")
"""The keys of the JSON summary (issue 7), in order."""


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


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The JSON summary of issue 7 over trial rows.

    Returns:
        ``{"n", "success_rate", "ci95": [lo, hi], "lateral_error_mm": {"p50", "p95", "p99", "max"},
        "failures": {cause: count}, "cycle_time_s": {"p50", "p95"}, "peak_force_n": {"max"}}``;
        a statistic of no value (no insertion) is None.
    """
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
    }
