"""A controller's response statistics and failure probabilities (eqs. 20-28): what
``rbrc evaluate`` reports."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.designer.sampling_check import SamplingCheck, whole_number, sampling_check
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Actual, Nominal, theta_of
from rbrc_cosim.reliability.conditional import CRITERIA, Criterion, Evaluation
from rbrc_cosim.reliability.robust import RobustResult


@dataclass
class ControllerEvaluation:
    """P(F|θ) at the nominal or actual parameters (eqs. 22-24, with σ, σ̇ and the
    out-crossing rate ν of each quantity) and P(F|Θ) over the prior (eq. 28)."""

    problem: Problem
    controller: Controller
    theta: Nominal | Actual
    conditional: Evaluation
    robust: RobustResult | None
    check: SamplingCheck | None = None     # eq. (28) against fresh prior draws
    first_passage: dict | None = None      # P(F|θ) by each first-passage route asked for
    criterion: str = "rice"                # the first passage of pf_conditional, pf_robust

    @property
    def pf_conditional(self) -> float:
        return self.conditional.pf if self.conditional.stable else 1.0

    def quantities(self) -> dict[str, dict]:
        ev = self.conditional
        return {q.name: {"sigma": float(ev.sigma[i]), "sigma_rate": float(ev.sigma_rate[i]),
                         "threshold": q.threshold,
                         "crossing_rate": float(ev.crossing_rate[i]) if ev.stable
                         else float("inf")}
                for i, q in enumerate(self.problem.quantities)}

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc evaluate``."""
        c = self.controller
        return {"problem": self.problem.name, "controller": c.name, "gains": c.gains.tolist(),
                "gains_source": c.describes, "theta": self.theta.label,
                "quantities": self.quantities(), "pf_conditional": self.pf_conditional,
                "pf_robust": self.robust.pf if self.robust else None,
                "stable": bool(self.conditional.stable),
                "spectral_radius": self.conditional.spectral_radius,
                "criterion": self.criterion} | (
                    {"check": self.check.to_dict()} if self.check is not None else {}) | (
                    {"first_passage": self.first_passage} if self.first_passage else {})


FIRST_PASSAGE = ("rice", "vanmarcke", "discrete")


def evaluate(problem: Problem, controller: Controller,
             theta: Nominal | Actual | str = "nominal", *, check_draws: int = 0,
             first_passage: tuple[str, ...] = (), chains: int = 20000,
             seed: int = 0, criterion: Criterion = "rice") -> ControllerEvaluation:
    """``controller`` on ``problem`` (its design parameters applied here): P(F|θ)
    at the nominal or actual θ, and P(F|Θ) by the asymptotic formula where the problem has
    uncertain parameters.

    Parameters
    ----------
    problem : Problem
    controller : Controller
        E.g. ``Controller.of(problem, "C3")``, a design's ``.controller``, or
        :func:`~rbrc_cosim.designer.record.read_controller` of a design record.
    theta : Nominal, Actual, or "nominal" / "actual"
        The θ of P(F|θ) (:mod:`rbrc_cosim.model.uncertainty`).
    check_draws : int
        Fresh prior draws of ``seed`` on which eq. (28) is checked by plain Monte Carlo of
        eq. (25) (:mod:`~rbrc_cosim.designer.sampling_check`); 0: none.
    first_passage : tuple of "rice", "vanmarcke", "discrete"
        P(F|θ) also by these routes: Rice's Poisson out-crossings (eq. 24), Vanmarcke's
        clumping correction, and the exact first passage of the discrete Gaussian loop
        by ``chains`` simulated chains of ``seed`` (± its s.e.).
    criterion : "rice" or "vanmarcke"
        The first passage of P(F|θ) and P(F|Θ) themselves (a design's own:
        :func:`~rbrc_cosim.designer.record.recorded_criterion`).

    Returns
    -------
    ControllerEvaluation
        σ, σ̇ and the out-crossing rate of every quantity, P(F|θ) (eq. 24), P(F|Θ) (eq.
        28) and the loop's spectral radius; ``.to_dict()`` is ``rbrc evaluate --json``.

    Raises
    ------
    ParameterError
        A θ other than the nominal or actual one, or an actual value the problem lacks.
    ProblemError
        Gains that do not fit the configuration, or a sensor that reads the command
        directly (an acceleration with an ideal actuator and no filter).

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> r.evaluate(p, r.Controller.of(p, "C3")).conditional.pf      # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    at = theta_of(theta, problem, (Nominal, Actual))
    if criterion not in CRITERIA:
        raise ParameterError("criterion", f"'{criterion}' is not a criterion; give "
                             f"{' or '.join(CRITERIA)}")
    rm = robust_model(problem, controller.layout, criterion=criterion)
    ev = rm.cond.evaluate(at.vector(problem), controller.gains)
    robust = rm.laplace(controller.gains) if problem.uncertain else None
    whole_number("check_draws", check_draws)
    whole_number("chains", chains, 1)
    check = None
    if check_draws and robust is not None:
        draws = PriorSet(problem).sample(int(check_draws), np.random.default_rng([seed, 4000]))
        check = sampling_check(rm.cond, controller.gains, draws, robust.pf)
    routes = {}
    for route in first_passage:
        routes[route] = _first_passage(rm.cond, ev, at.vector(problem), controller.gains,
                                       route, chains, seed)
    return ControllerEvaluation(problem, controller, at, ev, robust, check, routes or None,
                                criterion)


def _first_passage(cond, ev: Evaluation, theta, gains, route: str, chains: int,
                   seed: int) -> dict:
    """P(F|θ) by one first-passage route (``ev``: eq. 24's evaluation at ``theta``, Rice's
    route), with its s.e. where it is sampled."""
    from rbrc_cosim.reliability.first_passage import discrete_first_passage, vanmarcke_pf
    if route not in FIRST_PASSAGE:
        raise ParameterError("first_passage", f"'{route}' is not a first-passage route; "
                             f"give {', '.join(FIRST_PASSAGE)}")
    if route == "rice":
        return {"pf": ev.pf if ev.stable else 1.0}
    if route == "vanmarcke":
        return {"pf": vanmarcke_pf(cond.closed_loop(theta, gains), cond.thresholds,
                                   cond.T)}
    failed = discrete_first_passage(cond, theta, gains, cond.T,
                                    np.random.default_rng([seed, 24]), chains)
    p = float(failed.mean())
    return {"pf": p, "se": float(np.sqrt(max(p * (1 - p), 0.0) / len(failed))),
            "chains": int(len(failed))}
