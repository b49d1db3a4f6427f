"""Re-optimise the gains under the posterior (§3.2; ``rbrc redesign``): P(F|D) as the
average of P(F|θ) over thinned posterior draws (eq. 25 with p(θ|D)), or eq. (28) over a
Gaussian fitted to all the draws in the prior's standard coordinates."""

from __future__ import annotations

from pathlib import Path

import xarray as xr

from rbrc_cosim.designer.optimiser import Design, design
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.model.problem import Problem

from .posterior import draws as posterior_draws
from .posterior import check_posterior, load_posterior

METHODS = ("average", "asymptotic")


def redesign(problem: Problem, controller: str, posterior, *, method: str = "average",
             draws: int = 200, seed: int = 0, progress=None) -> Design:
    """The gains of configuration ``controller`` that minimise P(F|D).

    Parameters
    ----------
    problem : Problem
    controller : str
        A configuration of the problem.
    posterior : path or xarray.Dataset
        A posterior record (``rbrc identify --out``) or its ``posterior`` group, e.g. an
        Identification's ``.posterior``.
    method : {"average", "asymptotic"}
        The average of P(F|θ) over ``draws`` thinned draws, or eq. (28) over a Gaussian
        fitted to every draw.
    draws : int
    seed : int
        Seed of the optimiser's random starts.

    Returns
    -------
    Design
        As :func:`rbrc_cosim.designer.optimiser.design`, over the posterior.

    Raises
    ------
    ProblemError
        A posterior of other parameters than the problem's uncertain ones.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> d = r.redesign(p, "C3", r.identify(p, "run.nc").posterior)    # doctest: +SKIP
    """
    if method not in METHODS:
        raise ParameterError("method", f"the method must be one of {', '.join(METHODS)}, "
                             f"got '{method}'")
    problem.controller_config(controller)
    if isinstance(posterior, xr.Dataset):
        check_posterior(posterior, problem, "the posterior dataset")
        post = posterior
    else:
        post = load_posterior(Path(posterior), problem)
    if method == "asymptotic":
        over = {"density": FittedGaussian.fit(PriorSet(problem),
                                              posterior_draws(post, problem.uncertain))}
    else:
        over = {"draws": posterior_draws(post, problem.uncertain, draws)}
    return design(problem, controller, seed=seed, progress=progress, **over)
