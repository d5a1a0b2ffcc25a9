"""Efficiency against the Cramér–Rao bound, judged over runs.

One run's error over the bound (``theta_error_over_bound``, ``d34_error_over_bound``) is one
draw: for an efficient unbiased estimator of θ, E‖θ̃‖² = tr C, so its *RMS over runs* is 1 and
any unbiased estimator's is ≥ 1, while the median of the per-run ratios sits below 1 when a few
directions carry most of tr C. The figure to quote is the RMS over runs, with its confidence
interval (a percentile bootstrap over the runs, seeded, of the sorted values: the same report
each time, whatever order the runs come in — a sweep's rows follow its job ids).
"""

from __future__ import annotations

import numpy as np

from clhbvs.streams import stream

RESAMPLES = 2000
LEVEL = 0.95


def rms_over_runs(ratios: list[float | None]) -> tuple[float, float, float] | None:
    """(√mean(r²), the 95 % bootstrap interval) of the runs' error-over-bound ratios; None with
    fewer than two runs that have one."""
    r = np.asarray([x for x in ratios if x is not None and np.isfinite(x)], float)
    if len(r) < 2:
        return None
    sq = np.sort(r * r)  # the interval is the runs', not their order's
    rng = stream("bootstrap", 0)
    means = sq[rng.integers(0, len(sq), (RESAMPLES, len(sq)))].mean(axis=1)
    lo, hi = np.quantile(np.sqrt(means), [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    return float(np.sqrt(sq.mean())), float(lo), float(hi)


def format_rms(v: tuple[float, float, float] | None) -> str:
    return "—" if v is None else f"{v[0]:.3g} [{v[1]:.3g}, {v[2]:.3g}]"
