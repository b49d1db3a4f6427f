"""What P(F|Θ) integrates P(F|θ) over, and by which route (eq. 25): the asymptotic
expansion of eq. (28) about the design points (the paper's), or the average over draws of
θ, the same draws for every gain (common random numbers), so that the average is smooth in
the gains and BFGS minimises it with its exact gradient. An unstable closed loop at a draw
counts as P(F|θ) = 1, a penalty the line search backs away from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Draws, Posterior, Prior, theta_of

INTEGRALS = ("laplace", "sampling")


def over_label(draws, density) -> str:
    """What P(F|Θ) integrates over, as a design record says it."""
    return ("posterior draws" if draws is not None else
            "posterior gaussian" if density is not None else "prior")


@dataclass(frozen=True)
class Integral:
    """What :func:`optimise_gains` integrates P(F|θ) over: ``draws`` (rows of θ, the
    sampling route of eq. 25 with common random numbers), ``density`` (eq. 28 over a
    fitted Gaussian), or neither (eq. 28 over the prior); ``over`` as the record says it;
    ``source``: what :meth:`fresh` draws from (the prior, the fitted Gaussian, or the
    posterior draws that thinning left out), None where there is nothing."""

    draws: np.ndarray | None
    density: FittedGaussian | None
    over: str
    source: object = None

    def fresh(self, n: int, rng: np.random.Generator) -> np.ndarray | None:
        """``n`` draws of the same θ that the design never saw, for its check."""
        if isinstance(self.source, (PriorSet, FittedGaussian)):
            return self.source.sample(n, rng)
        if isinstance(self.source, np.ndarray) and len(self.source) >= 2:
            # the posterior draws that thinning left out, evenly spaced (a chain's
            # neighbours are correlated: these are as independent as the thinned ones)
            return Draws(self.source).thinned(n).values
        return None

    @property
    def fresh_label(self) -> str:
        """What :meth:`fresh` draws from, as the check says it."""
        return ("fitted-Gaussian" if isinstance(self.source, FittedGaussian) else
                "posterior" if isinstance(self.source, np.ndarray) else "prior")


def routed(problem: Problem, theta, integral: str = "laplace", n_draws: int = 1000,
          seed: int = 0) -> Integral:
    """What P(F|Θ) integrates over, for ``theta`` by the route ``integral``: "laplace",
    eq. (28) over the prior or a fitted Gaussian (given draws or a posterior are averaged
    over); "sampling", the average over ``n_draws`` draws of ``seed`` from the prior or the
    fitted Gaussian (common random numbers: the same draws for every gain, so that the
    average is smooth in the gains and BFGS can minimise it)."""
    if integral not in INTEGRALS:
        raise ParameterError("integral", f"'{integral}' is not a route of P(F|Θ); give "
                             f"{' or '.join(INTEGRALS)}")
    if not problem.uncertain and isinstance(theta, (str, Prior)) and \
            str(getattr(theta, "label", theta)) == "prior":
        return Integral(None, None, "prior")
    source = theta_of(theta, problem, (Prior, Draws, Posterior, FittedGaussian))
    if isinstance(source, Posterior):
        source = source.draws(problem)
    if isinstance(source, Draws):
        return Integral(source.values, None, "posterior draws", source.unused)
    density = source if isinstance(source, FittedGaussian) else None
    sampler = density if density is not None else PriorSet(problem)
    if integral == "sampling":
        if not (isinstance(n_draws, (int, np.integer)) and n_draws >= 10):
            raise ParameterError("n_draws", f"the sampling route needs at least 10 draws, "
                                 f"got {n_draws!r}")
        draws = sampler.sample(int(n_draws), np.random.default_rng([seed, 25]))
        return Integral(draws, None, "prior draws" if density is None else
                        "posterior gaussian draws", sampler)
    return Integral(None, density, over_label(None, density), sampler)
