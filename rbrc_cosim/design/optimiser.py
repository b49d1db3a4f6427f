"""Optimal robust controller design (§3): the gains G_p of eq. (12) minimising P(F|Θ).

The objective is ln P(F|Θ) by the asymptotic formula (eq. 28, expanded about each failure
mode's design point and summed: :mod:`robust`), minimised by BFGS with its
exact gradient (:meth:`RobustModel.laplace_gradient`). Robustness of the search:

- it works in ln(-ln(1 - P(F|Θ))), which is ln P for small P and the log of the
  expected number of out-crossings where P → 1: well scaled from 1 - 1e-10 to 1e-10;
- it starts from several points (all gains zero, which is the stable passive AMD, and
  random points shrunk until stable at the nominal θ), runs a few iterations from each and
  continues the best two (judged with fresh design-point searches) to convergence;
- an unstable closed loop at the design point counts as P(F) = 1, so the line search
  backs away from it; the returned gains are checked stable at the nominal θ and at
  the design point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.reliability.robust import RobustModel, RobustResult, average, average_gradient


@dataclass
class Design:
    """The result of :func:`design`: gains, P(F|Θ), design point and history."""

    problem: Problem
    controller: str
    layout: Layout
    gains: np.ndarray
    robust: RobustResult
    seconds: float
    history: list[tuple[int, float, np.ndarray]] = field(default_factory=list)
    starts: int = 1
    design_values: dict = field(default_factory=dict)   # chosen design parameters

    @property
    def pf(self) -> float:
        return self.robust.pf


def expected_crossings(log_pf: float, grad: np.ndarray) -> tuple[float, np.ndarray]:
    """The objective J = ln(-ln(1 - P)) and its gradient from ln P and ∇ln P.

    A monotone transform of P, so it has the same minimiser; it behaves like ln P for small
    P and like ln(ν T), the log of the expected number of out-crossings, where P → 1. There
    ln P saturates at 0 and its gradient vanishes, which would stall the search.
    """
    if log_pf >= 0.0:
        return 50.0, np.zeros_like(grad)          # P = 1: an unstable region
    one_minus_p = -np.expm1(log_pf)
    z = -np.log(one_minus_p)
    if z <= 0:
        return log_pf, grad
    dJ = np.exp(log_pf) / (one_minus_p * z)
    return float(np.log(z)), dJ * grad


def _curvature(res):
    """A screened BFGS run's inverse-Hessian estimate, to continue the run without
    learning the curvature anew; None where it is not safely positive definite."""
    H = 0.5 * (res.hess_inv + res.hess_inv.T)
    lam = np.linalg.eigvalsh(H)
    return H if lam.min() > 1e-8 * lam.max() else None


def gain_scale(problem: Problem, model: ConditionalModel) -> float:
    """A typical gain magnitude: the first modal ω² of the nominal structure, times 0.1
    (a force per unit mass that is a tenth of the stiffness force per unit displacement)."""
    plant = model.plant(model.nominal_theta())
    lam = np.linalg.eigvals(np.real(plant.A))
    w1 = np.min(np.abs(lam[np.abs(lam) > 1e-9]))
    return 0.1 * w1**2


def robust_model(problem: Problem, controller: str, by_mode: bool = True) -> RobustModel:
    """P(F|Θ) of ``controller``'s layout; ``by_mode=False``: eq. (28) as printed, one
    expansion of P(F|θ) about one design point."""
    layout = Layout.from_controller(problem.controller(controller))
    return RobustModel(ConditionalModel(problem, layout), PriorSet(problem), by_mode=by_mode)


def design(problem: Problem, controller: str, *, starts: int = 3, seed: int = 0,
           draws: np.ndarray | None = None, initial=None, progress=None, **options) -> Design:
    """Minimise ln P(F|Θ) over the free gains of ``controller`` and over the problem's
    design parameters (those with a `design` range, e.g. a filter cut-off).

    Design parameters are searched in an outer loop (bounded Brent for one, bounded
    Nelder–Mead for several), each trial value with the gains optimised by
    :func:`design_gains`, warm-started from the best gains so far.
    """
    t0 = time.perf_counter()
    names = problem.designed_for(controller)
    if not names:
        return design_gains(problem, controller, starts=starts, seed=seed, draws=draws,
                            initial=initial, progress=progress, **options)
    lo = np.array([problem.parameters[n].design.lower for n in names])
    hi = np.array([problem.parameters[n].design.upper for n in names])
    best: dict = {}

    def inner(values) -> float:
        values = np.clip(np.asarray(values, dtype=float), lo, hi)
        prob = problem.with_values(dict(zip(names, values.tolist())))
        first = not best
        d = design_gains(prob, controller, starts=starts if first else 1, seed=seed,
                         draws=draws, initial=initial if first else best["d"].gains,
                         progress=progress, **options)
        if first or d.robust.log_pf < best["d"].robust.log_pf:
            best["d"], best["values"] = d, values
        return d.robust.log_pf

    # positive ranges (cut-offs, frequencies) are searched in ln d, to 0.5 % of d
    logs = lo > 0
    to_x = lambda d: np.where(logs, np.log(np.where(logs, d, 1.0)), d)  # noqa: E731
    to_d = lambda x: np.where(logs, np.exp(x), x)                       # noqa: E731
    xlo, xhi = to_x(lo), to_x(hi)
    tol = np.where(logs, 5e-3, 5e-3 * (hi - lo))
    if len(names) == 1:
        minimize_scalar(lambda x: inner(to_d(np.array([x]))), bounds=(xlo[0], xhi[0]),
                        method="bounded", options={"xatol": float(tol[0])})
    else:
        x0 = to_x(np.array([problem.parameters[n].nominal for n in names]))
        minimize(lambda x: inner(to_d(x)), x0, method="Nelder-Mead",
                 bounds=list(zip(xlo, xhi)), options={"xatol": float(tol.min()), "fatol": 1e-4})
    d = best["d"]
    d.problem = problem
    d.design_values = dict(zip(names, best["values"].tolist()))
    d.seconds = time.perf_counter() - t0
    return d


def design_gains(problem: Problem, controller: str, *, starts: int = 3, seed: int = 0,
                 maxiter: int = 100, gtol: float = 3e-4, screen_iterations: int = 3,
                 draws: np.ndarray | None = None, initial=None, progress=None) -> Design:
    """Minimise ln P(F|Θ) over the free gains of ``controller`` (design parameters fixed
    at their nominal values).

    P(F|Θ) is the asymptotic formula of eq. (28) over the prior, or, given parameter
    ``draws`` (rows of θ, e.g. thinned posterior draws), the average of P(F|θ) over them
    (eq. 25 with p(θ|D, Θ) in place of the prior). ``initial`` gains, if given, are one of
    the starts.
    """
    t0 = time.perf_counter()
    model = robust_model(problem, controller)
    layout = model.cond.layout
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters; robust design needs "
                           "at least one parameter with a `prior`")
    if layout.n_free == 0:
        r = model.laplace(np.zeros(0))
        return Design(problem, controller, layout, np.zeros(0), r, time.perf_counter() - t0)
    scale = gain_scale(problem, model.cond)
    rng = np.random.default_rng(seed)
    theta0 = model.cond.nominal_theta() if draws is None else np.median(draws, axis=0)

    def stable_start(x):
        """x shrunk by halves until the loop is stable at the nominal θ (zero gains, the
        passive AMD, always are: where few random gains are stable, drawing until one is
        could take very long)."""
        for _ in range(40):
            if model.cond.evaluate(theta0, x * scale).stable:
                return x
            x = 0.5 * x
        return np.zeros_like(x)

    x0s = [np.zeros(layout.n_free)]
    if initial is not None:       # one of the starts; with starts=1, the only one
        x0s = x0s[:max(0, starts - 1)] + [stable_start(np.asarray(initial, float) / scale)]
    while len(x0s) < starts:
        x0s.append(stable_start(rng.normal(0.0, 0.5, layout.n_free)))
    history: list[tuple[int, float, np.ndarray]] = []

    def run(start: int, x0, state: dict, iters: int, hess_inv=None):
        def objective(x):
            g = x * scale
            if draws is not None:
                r = average_gradient(model.cond, g, draws)
                history.append((start, r.log_pf, g.copy()))
                if progress is not None:
                    progress(len(history))
                return expected_crossings(r.log_pf, r.grad_gains * scale)
            r = model.laplace_gradient(g, state)
            if r.design_point.stable:           # warm starts for the next gains
                state.update(r.searched)
            history.append((start, r.log_pf, g.copy()))
            if progress is not None:
                progress(len(history))
            return expected_crossings(r.log_pf, r.grad_gains * scale)

        return minimize(objective, x0, jac=True, method="BFGS",
                        options={"gtol": gtol, "maxiter": iters, "hess_inv0": hess_inv})

    judged: dict = {}

    def fresh(x):
        """Gains, P(F|Θ) and whether they are stable, at x with the design point searched
        afresh: warm-started searches can follow a local maximum that is no longer the
        highest and report too small a P. Each x is judged once."""
        key = np.asarray(x, dtype=float).tobytes()
        if key not in judged:
            g = x * scale
            if draws is not None:
                r = average(model.cond, g, draws)
                ok = np.isfinite(r.log_pf) and r.pf < 1.0
            else:
                r = model.laplace(g)
                ok = r.design_point.stable
            judged[key] = (g, r, ok and model.cond.evaluate(theta0, g).stable)
        return judged[key]

    def cold(x) -> float:
        return expected_crossings(fresh(x)[1].log_pf, np.zeros(1))[0]

    # a few BFGS iterations from every start, then the best two (judged afresh) to
    # convergence, each restarted without warm starts while its value proves too
    # optimistic; the better of the two wins (the gain landscape can have several basins,
    # and three iterations do not always tell which start reaches the deepest)
    runs = []
    for start, x0 in enumerate(x0s):
        state: dict = {}
        res = run(start, x0, state, screen_iterations if len(x0s) > 1 else maxiter)
        runs.append((cold(res.x) if len(x0s) > 1 else res.fun, res, state, start))
    finished = []
    for _, res, state, start in sorted(runs, key=lambda r: r[0])[:2]:
        if len(x0s) > 1 and not res.success:
            res = run(start, res.x, state, maxiter, _curvature(res))
        value = cold(res.x)
        for _ in range(2):
            if draws is not None or value <= res.fun + 1e-3:
                break
            res = run(start, res.x, {}, maxiter)
            value = cold(res.x)
        finished.append((value, res))
    res = min(finished, key=lambda r: r[0])[1]
    gains, final, ok = fresh(res.x)       # the reported value needs no history
    if not ok:        # a given initial guess, stable at θ0, may be unstable elsewhere
        gains, final, ok = fresh(run(len(x0s), np.zeros(layout.n_free), {}, maxiter).x)
    if not ok:
        raise RuntimeError("the optimiser ended on unstable gains; this is a bug")
    return Design(problem, controller, layout, gains, final, time.perf_counter() - t0,
                  history, len(x0s))
