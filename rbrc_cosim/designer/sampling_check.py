"""A design's P(F|Θ) checked by the sampling route: eq. (25) estimated by plain Monte Carlo
over θ draws that the design never saw, P̂ = (1/n) Σ_j P(F|θ_j) with its standard error,
an unstable closed loop at a draw counted as P(F|θ_j) = 1.

The asymptotic expansion (eq. 28) sees P(F|θ) only about its design points: a small region
of θ where the loop is unstable (a few draws in thousands for a 16-lag controller of
Example 1) is invisible to it, and with it a P(F|Θ) several times the one claimed. A
design from draws (the sampling route with common random numbers) is optimistic by its own
selection. Both are caught here: a claim more than ``LIMIT`` standard errors from the
fresh estimate, or any unstable draw, is said with its numbers.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.reliability.conditional import ConditionalModel

LIMIT = 3.0          # standard errors between the claim and the fresh estimate
# the relative error allowed to eq. (28) beside its s.e.: the expansion is exact only as
# P(F|θ) → 0 about its design points (Example 1's C1-C4 and L8-L32 against 20 000 draws:
# 1-3 % low; a 40-storey building's C3, 80 uncertain parameters: 2.8 % high)
ASYMPTOTIC = 0.10
DRAWS = 4000         # fresh draws a design is checked on (rbrc design --check-draws)


@dataclass(frozen=True)
class SamplingCheck:
    """The claimed P(F|Θ) against the sampled one: ``pf`` ± ``se`` over ``n`` fresh draws
    of ``over``, ``unstable`` of which give an unstable closed loop. ``claimed_se``: the
    claim's own standard error where it is a sampled estimate too (the sampling route's),
    0 for eq. (28); ``tolerance``: the relative error the claim's own method is allowed
    (:data:`ASYMPTOTIC` for eq. 28, 0 for a sampled claim)."""

    claimed: float
    pf: float
    se: float
    n: int
    unstable: int
    over: str = "prior"
    claimed_se: float = 0.0
    tolerance: float = 0.0

    @property
    def z(self) -> float:
        """(claimed − sampled) / their combined s.e.; ±inf when neither has a spread."""
        se = math.hypot(self.se, self.claimed_se)
        if se > 0:
            return (self.claimed - self.pf) / se
        return 0.0 if self.claimed == self.pf else math.copysign(math.inf,
                                                                 self.claimed - self.pf)

    @property
    def agrees(self) -> bool:
        """No unstable draw, and the claim within ``LIMIT`` combined s.e. of the sampled
        estimate or within ``tolerance`` of it."""
        close = abs(self.claimed - self.pf) <= self.tolerance * self.pf
        return self.unstable == 0 and (abs(self.z) <= LIMIT or close)

    def message(self) -> str | None:
        """What is wrong, in one sentence with the numbers; None when it agrees."""
        if self.agrees:
            return None
        parts = []
        if abs(self.z) > LIMIT and abs(self.claimed - self.pf) > self.tolerance * self.pf:
            parts.append(f"the claimed P(F|Θ) = {self.claimed:.3g} is {abs(self.z):.1f} "
                         "combined s.e. "
                         f"{'below' if self.z < 0 else 'above'} the sampled "
                         f"{self.pf:.3g} ± {self.se:.2g}")
        if self.unstable:
            parts.append(f"{self.unstable} of {self.n} {self.over} draws "
                         f"({100 * self.unstable / self.n:.2g} %) give an unstable loop, "
                         "each counted as a failure")
        return ("sampling check of the design: " + "; ".join(parts) + " (the asymptotic "
                "expansion sees P(F|θ) only about its design points: design with "
                "--integral sampling)")

    def to_dict(self) -> dict:
        return asdict(self) | {"z": self.z if math.isfinite(self.z) else None,
                               "agrees": self.agrees}


def sampling_check(cond: ConditionalModel, gains, thetas: np.ndarray, claimed: float,
                   over: str = "prior", claimed_se: float = 0.0,
                   tolerance: float = ASYMPTOTIC) -> SamplingCheck:
    """The check of ``gains`` (claimed P(F|Θ) ``claimed`` ± ``claimed_se``) on the rows
    of ``thetas``; ``tolerance`` as :class:`SamplingCheck`'s (eq. 28's by default)."""
    thetas = np.atleast_2d(thetas)
    evs = cond.evaluate_many(thetas, np.asarray(gains, dtype=float))
    p = np.array([e.pf if e.stable else 1.0 for e in evs])
    unstable = int(sum(not e.stable for e in evs))
    se = float(p.std(ddof=1) / math.sqrt(len(p))) if len(p) > 1 else math.inf
    return SamplingCheck(float(claimed), float(p.mean()), se, len(p), unstable, over,
                         float(claimed_se), float(tolerance))


def checked(d, over, n: int, seed: int):
    """The design ``d`` with its :class:`SamplingCheck` (``d.check``) on ``n`` fresh
    draws of ``over`` (an :class:`~rbrc_cosim.designer.integral.Integral`; a seed stream
    apart from the design's; for a design on thinned posterior draws, the draws thinning
    left out), a warning when it disagrees; as it is where there is nothing fresh to
    draw (every posterior draw used) or ``n`` is 0."""
    if not n or not d.problem.uncertain:
        return d
    thetas = over.fresh(int(n), np.random.default_rng([seed, 4000]))
    if thetas is None:
        return d
    applied = d.controller.applied_to(d.problem)
    sampled = d.robust.method == "average"
    cov = d.robust.cov if sampled else 0.0
    cond = ConditionalModel(applied, d.layout, getattr(d, "criterion", "rice"))
    d.check = sampling_check(cond, d.gains, thetas, d.pf,
                             over.fresh_label,
                             d.pf * cov if np.isfinite(cov) else 0.0,
                             0.0 if sampled else ASYMPTOTIC)
    if (msg := d.check.message()) is not None:
        logging.getLogger("rbrc_cosim").warning(msg)
    return d


def whole_number(field: str, n, least: int = 0) -> None:
    """``n`` an integer of at least ``least``, else a ParameterError naming ``field``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < least:
        raise ParameterError(field, f"give a whole number ≥ {least}, got {n!r}")
