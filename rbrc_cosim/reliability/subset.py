"""Subset simulation (Au & Beck 2001, "Estimation of small failure probabilities in high
dimensions by subset simulation", Probabilistic Engineering Mechanics 16, 263–277).

The failure event is {Y(u) ≥ 1} for a response ratio Y of standard normal inputs u. Level 0
draws N samples of u; each level j then takes the p₀N samples of largest Y as seeds, sets
the intermediate threshold b_j between them and the rest, and grows from each seed a
Markov chain of 1/p₀ states conditional on Y > b_j by the modified (component-wise)
Metropolis algorithm: each component proposes ξ_i = u_i + σε_i and keeps it with
probability min(1, φ(ξ_i)/φ(u_i)), and the candidate replaces the state only if
Y(ξ) > b_j. When b_j would reach 1, P(F) = p₀^j · (the fraction of level j's samples
with Y ≥ 1).

Its coefficient of variation (Au & Beck's eqs. 19–29): δ_j² = (1 - P_j)/(N P_j) · (1 + γ_j),
with γ_j = 2 Σ_{k=1}^{N_s-1} (1 - k/N_s) ρ_j(k), ρ_j(k) the correlation of the indicator
I(Y > b_{j+1}) k states apart along the chains (γ_0 = 0: independent samples), and
δ² ≈ Σ_j δ_j² (the levels taken as uncorrelated, as they do).

Every sample of level 0 is seeded by (seed, 0, index) and every chain of level j by
(seed, j, chain): the result is the same for any number of workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.failure import exceeds

MAX_LEVELS = 30


@dataclass
class SubsetResult:
    pf: float
    cov: float
    thresholds: list[float]        # b_1, b_2, … (the last level's is the failure threshold 1)
    level_probabilities: list[float]
    level_covs: list[float]
    acceptance: list[float]        # per conditional level: accepted candidates / proposals
    evaluations: int
    per_level: int
    level_probability: float
    max_ratio: list[float] = field(default_factory=list)   # the largest Y of each level


def level0_block(performance, dim: int, seed: int, indices: list[int]):
    """Y and u of level-0 samples ``indices``."""
    out = []
    for k in indices:
        u = np.random.default_rng([seed, 0, k]).standard_normal(dim)
        out.append((u, float(performance(u))))
    return out


def chain(performance, u0: np.ndarray, y0: float, threshold: float, states: int, seed: int,
          level: int, index: int, spread: float = 1.0):
    """A chain of ``states`` states (the seed first) conditional on Y > threshold, by the
    modified Metropolis algorithm; returns the states' (u, Y) and the accepted count."""
    rng = np.random.default_rng([seed, level, index])
    u, y = u0, y0
    out, accepted = [(u, y)], 0
    for _ in range(states - 1):
        xi = u + spread * rng.standard_normal(u.size)
        keep = rng.random(u.size) < np.exp(0.5 * (u * u - xi * xi))
        cand = np.where(keep, xi, u)
        if keep.any():
            yc = float(performance(cand))
            if yc > threshold:
                u, y = cand, yc
                accepted += 1
        out.append((u, y))
    return out, accepted


def _gamma(indicator: np.ndarray, p: float) -> float:
    """γ_j of Au & Beck from the indicator (chains × states)."""
    nc, ns = indicator.shape
    if ns < 2 or p <= 0 or p >= 1:
        return 0.0
    r0 = p * (1 - p)
    g = 0.0
    for k in range(1, ns):
        rk = np.mean(indicator[:, :-k] * indicator[:, k:]) - p * p
        g += 2 * (1 - k / ns) * rk / r0
    return max(g, 0.0)


def subset_simulation(performance: Callable[[np.ndarray], float], dim: int, *,
                      per_level: int = 1000, level_probability: float = 0.1, seed: int = 0,
                      map_fn=None, block: int = 50,
                      progress: Progress | None = None) -> SubsetResult:
    """P(Y(u) ≥ 1), u ~ N(0, I_dim), by subset simulation (module docstring).
    ``map_fn(fn, [args, ...])`` runs the tasks (default: in this process)."""
    p0 = float(level_probability)
    if not 0 < p0 <= 0.5:
        raise ParameterError("level_probability", f"the level probability p₀ must be in "
                             f"(0, 0.5], got {level_probability}")
    nc = int(round(per_level * p0))
    ns = int(round(1 / p0))
    if nc < 2 or abs(nc * ns - per_level) > 0 or abs(1 / p0 - ns) > 1e-9:
        raise ParameterError("per_level", f"the samples per level ({per_level}) times p₀ "
                             f"({p0:g}) must be a whole number of chains ≥ 2, and 1/p₀ a "
                             "whole number of states per chain")
    run = map_fn or (lambda fn, args: [fn(*a) for a in args])
    blocks = [list(range(i, min(i + block, per_level))) for i in range(0, per_level, block)]
    samples = [s for part in run(level0_block, [(performance, dim, seed, b) for b in blocks])
               for s in part]
    if progress:
        progress(1)
    evaluations = per_level
    p_level, covs, thresholds, acceptance, peaks = [], [], [], [], []
    gamma = 0.0
    pf = 1.0
    indicator_shape = None
    for level in range(1, MAX_LEVELS + 1):
        y = np.array([s[1] for s in samples])
        peaks.append(float(np.max(y)))
        order = np.argsort(y)[::-1]
        b = 0.5 * (y[order[nc - 1]] + y[order[nc]])
        if b >= 1.0 or level == MAX_LEVELS:
            ind = exceeds(y).astype(float)        # the failure event (failure.py)
            frac = float(np.mean(ind))
            if indicator_shape is not None:
                gamma = _gamma(ind.reshape(indicator_shape), frac)
            p_level.append(frac)
            covs.append(float(np.sqrt((1 - frac) / (per_level * frac) * (1 + gamma)))
                        if frac > 0 else float("inf"))
            thresholds.append(1.0)
            pf *= frac
            break
        ind = (y > b).astype(float)
        if indicator_shape is not None:
            gamma = _gamma(ind.reshape(indicator_shape), p0)
        p_level.append(p0)
        covs.append(float(np.sqrt((1 - p0) / (per_level * p0) * (1 + gamma))))
        thresholds.append(float(b))
        pf *= p0
        seeds = [samples[i] for i in order[:nc]]
        parts = run(chain, [(performance, u, yy, b, ns, seed, level, c)
                            for c, (u, yy) in enumerate(seeds)])
        samples = [s for states, _ in parts for s in states]
        acceptance.append(sum(a for _, a in parts) / (nc * (ns - 1)))
        evaluations += nc * (ns - 1)
        indicator_shape = (nc, ns)
        if progress:
            progress(1)
    cov = float(np.sqrt(np.sum(np.square(covs))))
    return SubsetResult(pf, cov, thresholds, p_level, covs, acceptance, evaluations,
                        per_level, p0, peaks)
