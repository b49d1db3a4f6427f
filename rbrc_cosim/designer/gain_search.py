"""The search of :func:`~rbrc_cosim.designer.optimiser.optimise_gains`: the objective
J = ln(-ln(1 - P(F|Θ))) in scaled gains with its gradient (and the support's stability
penalty, :mod:`stability`), BFGS runs with a Newton metric, the test of whether a second
start has entered the first's optimum, and fresh judgements of the gains found."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from rbrc_cosim.designer.stability import SupportStability
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.robust import RobustModel, RobustResult, average, average_gradient


@dataclass(frozen=True)
class Step:
    """One evaluation of the objective: which start, ln P(F|Θ), the free gains."""

    start: int
    log_pf: float
    gains: np.ndarray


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


BASIN = 1e-4   # J within which the second finishing start counts as in the first's optimum


class _Basin:
    """A BFGS callback that stops the second start to finish where it enters the first's
    optimum x₁: where the first's final quadratic model puts it within :data:`BASIN` of
    J(x₁), and its own J is within 2·BASIN. From there BFGS would descend to x₁, a local
    minimum already judged afresh (Example 1's second finishing starts all end there,
    after 5 to 15 iterations)."""

    def __init__(self, x1, hessian, j1):
        self.x1, self.hessian, self.j1 = x1, hessian, j1
        self.entered = False

    @classmethod
    def of(cls, res, inv) -> "_Basin | None":
        """About a finished run ``res``, ``inv`` its :func:`_curvature` (None: no basin)."""
        if inv is None:
            return None
        return cls(np.array(res.x), np.linalg.inv(inv), float(res.fun))

    def __call__(self, intermediate_result):
        d = intermediate_result.x - self.x1
        if (0.5 * d @ self.hessian @ d < BASIN
                and intermediate_result.fun - self.j1 < 2 * BASIN):
            self.entered = True
            raise StopIteration


@dataclass(frozen=True)
class Judged:
    """Gains judged afresh: P(F|Θ) with the design point searched anew, and whether the
    loop is stable there and at the nominal θ."""

    gains: np.ndarray
    robust: RobustResult
    stable: bool


class _GainSearch:
    """The state of one :func:`optimise_gains` call: the objective in scaled gains
    x = G / scale, its history, and every fresh judgement made."""

    def __init__(self, model: RobustModel, scale: np.ndarray, theta0, draws, gtol: float,
                 progress: Progress | None, support: SupportStability | None = None):
        self.model, self.scale, self.theta0, self.draws = model, scale, theta0, draws
        self.gtol, self.progress = gtol, progress
        self.support = support      # stability over the support: a penalty of J
        self.history: list[Step] = []
        self._last: dict = {}   # start → (state, x, objective's value): objective
        self._judged: dict[bytes, Judged] = {}

    def stable_start(self, x: np.ndarray) -> np.ndarray:
        """x shrunk by halves until the loop is stable at the nominal θ (zero gains, the
        passive AMD, always are: where few random gains are stable, drawing until one is
        could take very long)."""
        for _ in range(40):
            if self.model.cond.evaluate(self.theta0, x * self.scale).stable:
                return x
            x = 0.5 * x
        return np.zeros_like(x)

    def objective(self, x, start: int, state: dict):
        """J = ln(-ln(1 - P(F|Θ))) and its gradient in x; ``state`` carries the design
        points' warm starts from one evaluation to the next. The last value of each
        start and state is remembered: a run continued where the screening stopped, and
        BFGS's first call after :meth:`converge`, ask for it again."""
        key = np.asarray(x, dtype=float).tobytes()
        last = self._last.get(start)
        if last is not None and last[0] is state and last[1] == key:
            return last[2]
        value = self._objective(x, start, state)
        self._last[start] = (state, key, value)
        return value

    def _objective(self, x, start: int, state: dict):
        g = x * self.scale
        if self.draws is not None:
            r = average_gradient(self.model.cond, g, self.draws)
        else:
            r = self.model.laplace_gradient(g, state)
            if r.design_point.stable:           # warm starts for the next gains
                state.update(r.searched)
        self.history.append(Step(start, r.log_pf, g.copy()))
        if self.progress is not None:
            self.progress(1)
        J, grad = expected_crossings(r.log_pf, r.grad_gains * self.scale)
        if self.support is None:
            return J, grad
        penalty, dp = self.support.penalty(g)
        return J + penalty, grad + dp * self.scale

    def run(self, start: int, x0, state: dict, iters: int, hess_inv=None, callback=None):
        return minimize(self.objective, x0, args=(start, state), jac=True, method="BFGS",
                        callback=callback,
                        options={"gtol": self.gtol, "maxiter": iters, "hess_inv0": hess_inv})

    def converge(self, start: int, x0, state: dict, iters: int, fallback=None, metric=None,
                 basin=None):
        """BFGS from x0 to convergence, its initial inverse Hessian that of
        :meth:`newton_metric` (``fallback`` where that is degenerate), or ``metric`` where
        given (the second start to finish takes the first's final one: a metric of its
        own costs k gradients, more than it saves; Example 1's C1-C4 took 137 evaluations
        so, 151 with each its own). The gain landscape
        is a long, nearly flat valley (condition numbers of 10⁴ in x: lagged
        measurements, and floors that move together in the first mode), along which BFGS
        from the identity creeps, its steps growing by a factor of two at a time; with
        the Hessian it steps across in a few."""
        x0 = np.asarray(x0, dtype=float)
        if metric is None:
            _, grad = self.objective(x0, start, state)
            metric = self.newton_metric(x0, grad, start, state)
        return self.run(start, x0, state, iters, metric if metric is not None else fallback,
                        basin)

    def newton_metric(self, x, grad, start: int, state: dict, h: float = 1e-3):
        """The inverse of ∇²J at x by forward differences of the exact gradient (one more
        gradient per free gain, steps h·max(1, |x_i|)), each eigenvalue replaced by its
        magnitude (floored at 1e-6 of the largest) so that it is positive definite: a
        Newton step where J is convex, a step downhill where it is not. None where the
        differences are flat or not finite (P = 1 around x)."""
        k = len(x)
        H = np.zeros((k, k))
        for i in range(k):
            e = np.zeros(k)
            e[i] = h * max(1.0, abs(x[i]))
            H[:, i] = (self._objective(x + e, start, dict(state))[1] - grad) / e[i]
        H = 0.5 * (H + H.T)
        if not np.all(np.isfinite(H)):
            return None
        lam, V = np.linalg.eigh(H)
        top = np.abs(lam).max()
        if top <= 0:
            return None
        inv = (V / np.maximum(np.abs(lam), 1e-6 * top)) @ V.T
        inv = 0.5 * (inv + inv.T)
        try:
            np.linalg.cholesky(inv)
        except np.linalg.LinAlgError:
            return None
        return inv

    def fresh(self, x) -> Judged:
        """The gains at x judged with the design point searched afresh: warm-started
        searches can follow a local maximum that is no longer the highest and report too
        small a P. Each x is judged once."""
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._judged:
            g = x * self.scale
            if self.draws is not None:
                r = average(self.model.cond, g, self.draws)
                ok = np.isfinite(r.log_pf) and r.pf < 1.0
            else:
                r = self.model.laplace(g)
                ok = r.design_point.stable
            self._judged[key] = Judged(g, r, bool(ok and self.model.cond.evaluate(
                self.theta0, g).stable))
        return self._judged[key]

    def cold(self, x) -> float:
        """The objective at x, judged afresh (the support's penalty with it)."""
        J = expected_crossings(self.fresh(x).robust.log_pf, np.zeros(1))[0]
        return J + (self.support.penalty(x * self.scale)[0] if self.support else 0.0)
