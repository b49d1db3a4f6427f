"""The failure event F of a simulated run (Yuen & Beck 2003, §2.3, eq. 22): some
performance quantity q crosses its threshold b_q during T, that is |q[k]| > b_q at a
control step k of the counted window. Every Monte Carlo estimate of P(F) here uses this
one criterion: the ensembles of ``rbrc validate``, subset simulation (its last level's
Y = max_q peak |q| / b_q above 1) and the fragility curves.

A sample that is NaN or infinite (the run diverged, or an FMU's output was not finite)
counts as a crossing: a run that left every bound failed. A threshold exactly met is not
crossed.
"""

from __future__ import annotations

import numpy as np


def crossed(x: np.ndarray, threshold: float) -> np.ndarray:
    """Where |x| > b, a NaN counting as a crossing."""
    return ~(np.abs(np.asarray(x, float)) <= threshold)


def first_crossing(x: np.ndarray, threshold: float, dt: float) -> float:
    """The time (s, from the window's start) of the first crossing of ``threshold`` by
    ``x`` sampled every ``dt``; NaN if it never crosses."""
    hit = np.flatnonzero(crossed(x, threshold))
    return float(hit[0] * dt) if hit.size else float("nan")


def peak_ratio(x: np.ndarray, threshold: float) -> float:
    """max_k |x[k]| / b: above 1 exactly where :func:`first_crossing` finds a crossing;
    infinite where a sample is not finite (a diverged run failed)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return float("nan")
    if not np.isfinite(x).all():
        return float("inf")
    return float(np.max(np.abs(x)) / threshold)


def exceeds(ratios) -> np.ndarray:
    """Where a :func:`peak_ratio` is above 1 (a NaN, a quantity the case lacks: not)."""
    r = np.asarray(ratios, float)
    return np.where(np.isnan(r), False, r > 1.0)


def failed(ratios) -> bool:
    """The run failed: some quantity's :func:`peak_ratio` is above 1."""
    return bool(np.any(exceeds(ratios)))
