"""A controller's response statistics and failure probabilities (eqs. 20-28): what
``rbrc evaluate`` reports."""

from __future__ import annotations

from dataclasses import dataclass

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Actual, Nominal, theta_of
from rbrc_cosim.reliability.conditional import Evaluation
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
                "spectral_radius": self.conditional.spectral_radius}


def evaluate(problem: Problem, controller: Controller,
             theta: Nominal | Actual | str = "nominal") -> ControllerEvaluation:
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
    rm = robust_model(problem, controller.layout)
    ev = rm.cond.evaluate(at.vector(problem), controller.gains)
    robust = rm.laplace(controller.gains) if problem.uncertain else None
    return ControllerEvaluation(problem, controller, at, ev, robust)
