"""Re-optimise the gains under the posterior (§3.2; ``rbrc redesign``): P(F|D) as the
average of P(F|θ) over thinned posterior draws (eq. 25 with p(θ|D)), or eq. (28) over a
Gaussian fitted to all the draws in the prior's standard coordinates."""

from __future__ import annotations

from rbrc_cosim.designer.optimiser import Design, design
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Posterior, theta_of

METHODS = ("average", "asymptotic")


def redesign(problem: Problem, controller: str, posterior, *, method: str = "average",
             n_draws: int = 200, seed: int = 0, criterion: str = "rice",
             progress=None) -> Design:
    """The gains of configuration ``controller`` that minimise P(F|D).

    Parameters
    ----------
    problem : Problem
    controller : str
        A configuration of the problem.
    posterior : Posterior, path or xarray.Dataset
        A posterior record (``rbrc identify --out``) or its ``posterior`` group, e.g. an
        Identification's ``.posterior`` (:mod:`rbrc_cosim.model.uncertainty`).
    method : {"average", "asymptotic"}
        The average of P(F|θ) over ``n_draws`` thinned draws, or eq. (28) over a Gaussian
        fitted to every draw.
    n_draws : int
        The number of thinned draws (``method="average"``).
    seed : int
        Seed of the optimiser's random starts.
    criterion : "rice" or "vanmarcke"
        The first passage of P(F|θ) (:func:`rbrc_cosim.designer.optimiser.design`).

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
    post = theta_of(posterior, problem, (Posterior,), "posterior")
    over = (post.fitted(problem) if method == "asymptotic"
            else post.draws(problem, n_draws))
    return design(problem, controller, theta=over, seed=seed, criterion=criterion,
                  progress=progress)
