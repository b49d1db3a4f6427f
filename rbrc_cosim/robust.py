"""Robust failure probability P(F|Θ) = ∫ P(F|θ) p(θ|Θ) dθ, eqs. (25)-(28).

Three routes:

- :meth:`RobustModel.laplace`: the asymptotic expansion of eq. (28), in standard
  coordinates u (θ = T(u), p(θ)dθ = φ(u)du). With l(u) = ln P(F|θ(u)) - |u|²/2 and
  L = -∇²l at the design point u*,

      P(F|Θ) ≈ (2π)^{N_θ/2} P(F|θ*) φ(u*) / √det L = P(F|θ*) e^{-|u*|²/2} / √det L,

  N_θ being the number of uncertain parameters (the paper prints N_q: a typo).
- :func:`monte_carlo` over the prior and :func:`importance_sampling` around the design
  point, each with the estimator's coefficient of variation.
- :func:`average`: the mean of P(F|θ) over given draws (e.g. from a posterior).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .conditional import ConditionalModel
from .priors import PriorSet


U_MAX = 8.0   # the design point search's box in standard coordinates


@dataclass
class DesignPoint:
    """The maximum u* of l(u) (eq. 27) and -∇²l there (L of eq. 28)."""

    u: np.ndarray
    theta: np.ndarray
    log_pf: float          # ln P(F|θ*)
    l: float               # ln P(F|θ*) - |u*|²/2
    L: np.ndarray
    hessian_asymmetry: float
    stable: bool

    @property
    def hessian_ok(self) -> bool:
        return bool(self.hessian_asymmetry < 1e-3 and np.all(np.linalg.eigvalsh(self.L) > 0))


@dataclass
class RobustResult:
    pf: float
    log_pf: float
    method: str
    design_point: DesignPoint | None = None
    cov: float | None = None      # coefficient of variation of a sampling estimator
    n: int | None = None
    grad_gains: np.ndarray | None = None


class RobustModel:
    """l(u) = ln P(F|θ(u), G) - |u|²/2 for one problem and controller layout."""

    def __init__(self, conditional: ConditionalModel, prior: PriorSet, step: float = 1e-3):
        self.cond = conditional
        self.prior = prior
        self.n = len(prior)
        self.step = step

    def theta(self, u) -> np.ndarray:
        return self.prior.from_standard(u)

    def integrand(self, u, gains, gradient: str = "theta"):
        """l(u), ∇_u l and (if asked) ∇_G l."""
        u = np.asarray(u, dtype=float)
        ev = self.cond.evaluate(self.theta(u), gains, gradient)
        l = ev.log_pf - 0.5 * u @ u
        gu = ev.grad_theta * self.prior.dtheta_du(u) - u if ev.grad_theta is not None else None
        return l, gu, ev.grad_gains, ev

    def design_point(self, gains, u0=None, L0=None, hessian: bool = True) -> DesignPoint:
        """Maximise l(u). Given a start u0 and a Hessian L0 from a nearby problem (the
        previous gains of an optimiser), by Newton steps with L0 fixed; otherwise by BFGS
        with the exact gradient, then Newton steps with the finite-difference Hessian of
        the gradient (checked for symmetry and definiteness)."""
        u0 = np.zeros(self.n) if u0 is None else np.asarray(u0, dtype=float)
        if L0 is not None:
            u = u0.copy()
            for _ in range(30):
                _, gu, _, ev = self.integrand(u, gains)
                if not ev.stable:
                    break
                step = np.linalg.solve(L0, gu)
                u = u + step
                if np.max(np.abs(u)) > U_MAX:
                    break
                if np.linalg.norm(step) < 1e-9:
                    return self._point(u, gains) if hessian else u
        u, H = self._search(u0, gains)
        return self._point(u, gains, H) if hessian else u

    def _search(self, u0, gains) -> np.ndarray:

        def f(u):
            l, gu, _, _ = self.integrand(u, gains)
            return -l, -gu

        # bounded to |u_i| ≤ 8: beyond, the prior mass (φ(8) ≈ 5e-15) is nothing, and an
        # unbounded line search could map u to an infinite θ (a lognormal's exp)
        bounds = [(-U_MAX, U_MAX)] * self.n
        res = minimize(f, np.clip(u0, -U_MAX, U_MAX), jac=True, method="L-BFGS-B",
                       bounds=bounds, options={"gtol": 1e-9, "ftol": 1e-15, "maxiter": 300})
        u = res.x
        # one Newton step with the finite-difference Hessian polishes what BFGS left
        H, _ = self.hessian(u, gains)
        try:
            step = np.linalg.solve(-H, -res.jac)
        except np.linalg.LinAlgError:
            step = np.zeros_like(u)
        if np.all(np.isfinite(step)) and np.linalg.norm(step) < 0.1:
            u = np.clip(u + step, -U_MAX, U_MAX)
        return u, H

    def _point(self, u, gains, H=None) -> DesignPoint:
        if H is None:
            H, _ = self.hessian(u, gains)
        l, _, _, ev = self.integrand(u, gains, "none")
        asym = float(np.linalg.norm(H - H.T) / max(np.linalg.norm(H), 1e-300))
        L = -0.5 * (H + H.T)
        return DesignPoint(u, self.theta(u), ev.log_pf, l, L, asym, ev.stable)

    def hessian(self, u, gains, with_gains: bool = False):
        """∇²_u l by central differences of the exact gradient (and ∂²l/∂u∂G if asked)."""
        h = self.step
        H = np.zeros((self.n, self.n))
        M = np.zeros((self.n, len(np.atleast_1d(gains)))) if with_gains else None
        mode = "both" if with_gains else "theta"
        for i in range(self.n):
            e = np.zeros(self.n)
            e[i] = h
            _, gp, ggp, _ = self.integrand(u + e, gains, mode)
            _, gm, ggm, _ = self.integrand(u - e, gains, mode)
            H[i] = (gp - gm) / (2 * h)
            if with_gains:
                M[i] = (ggp - ggm) / (2 * h)
        return H, M

    def laplace(self, gains, u0=None) -> RobustResult:
        """Eq. (28)."""
        dp = self.design_point(gains, u0)
        return RobustResult(*_laplace_value(dp), "laplace", design_point=dp)

    def laplace_gradient(self, gains, u0=None, L0=None) -> RobustResult:
        """Eq. (28) and its exact total derivative with respect to the gains.

        d/dG [l(u*) - ½ ln det L(u*)] = ∂_G l - ½(∂_G ln det L + ∇_u ln det L · du*/dG), with
        du*/dG = L⁻¹ ∂²l/∂u∂G (implicit function theorem) and
        ∂_z ln det L = -Σ_m λ_m⁻¹ ∂²/∂s² ∂_z l(u* + s v_m), (λ_m, v_m) the eigenpairs of L.
        """
        gains = np.asarray(gains, dtype=float)
        u = self.design_point(gains, u0, L0, hessian=False)
        H, M = self.hessian(u, gains, with_gains=True)
        dp = self._point(u, gains, H)
        if not dp.stable:
            return RobustResult(1.0, 0.0, "laplace", design_point=dp,
                                grad_gains=np.zeros_like(gains))
        lam, V = np.linalg.eigh(dp.L)
        if np.any(lam <= 0):
            warnings.warn("the Hessian at the design point is not positive definite; "
                          "the asymptotic formula does not apply", RuntimeWarning)
        h = self.step
        _, gu0, gg0, _ = self.integrand(dp.u, gains, "both")
        t_u = np.zeros(self.n)
        t_g = np.zeros_like(gains)
        for m in range(self.n):
            _, gup, ggp, _ = self.integrand(dp.u + h * V[:, m], gains, "both")
            _, gum, ggm, _ = self.integrand(dp.u - h * V[:, m], gains, "both")
            t_u -= (gup - 2 * gu0 + gum) / h**2 / lam[m]
            t_g -= (ggp - 2 * gg0 + ggm) / h**2 / lam[m]
        du_dg = np.linalg.solve(dp.L, M)
        grad = gg0 - 0.5 * (t_g + t_u @ du_dg)
        pf, log_pf = _laplace_value(dp)
        return RobustResult(pf, log_pf, "laplace", design_point=dp, grad_gains=grad)


def _laplace_value(dp: DesignPoint) -> tuple[float, float]:
    sign, logdet = np.linalg.slogdet(dp.L)
    if sign <= 0:
        return 1.0, 0.0
    log_pf = min(dp.l - 0.5 * logdet, 0.0)
    return float(np.exp(log_pf)), float(log_pf)


def average(cond: ConditionalModel, gains, thetas: np.ndarray) -> RobustResult:
    """P(F|Θ) ≈ mean of P(F|θ_j) over the given draws θ_j (rows), with the estimator's
    coefficient of variation (independent draws assumed)."""
    thetas = np.atleast_2d(thetas)
    p = np.array([cond.evaluate(t, gains).pf for t in thetas])
    mean = float(p.mean())
    cov = float(p.std(ddof=1) / np.sqrt(len(p)) / mean) if len(p) > 1 and mean > 0 else np.inf
    return RobustResult(mean, float(np.log(mean)) if mean > 0 else -np.inf, "average",
                        cov=cov, n=len(p))


def average_gradient(cond: ConditionalModel, gains, thetas: np.ndarray) -> RobustResult:
    """:func:`average` with the exact gain gradient of its logarithm,
    ∇ ln mean P_j = Σ_j P_j ∇ln P_j / Σ_j P_j (the draws are fixed, so it is smooth)."""
    thetas = np.atleast_2d(thetas)
    gains = np.asarray(gains, dtype=float)
    evs = [cond.evaluate(t, gains, "gains") for t in thetas]
    logp = np.array([e.log_pf if e.stable else 0.0 for e in evs])
    grads = np.array([e.grad_gains if e.stable else np.zeros_like(gains) for e in evs])
    top = logp.max()
    w = np.exp(logp - top)
    log_mean = top + np.log(w.mean())
    grad = (w[:, None] * grads).sum(0) / w.sum()
    p = np.exp(logp)
    mean = float(np.exp(log_mean))
    cov = float(p.std(ddof=1) / np.sqrt(len(p)) / mean) if len(p) > 1 and mean > 0 else np.inf
    return RobustResult(mean, float(log_mean), "average", cov=cov, n=len(p), grad_gains=grad)


def monte_carlo(model: RobustModel, gains, n: int, rng: np.random.Generator) -> RobustResult:
    """Direct Monte Carlo over the prior."""
    r = average(model.cond, gains, model.prior.sample(n, rng))
    r.method = "monte-carlo"
    return r


def importance_sampling(model: RobustModel, gains, n: int, rng: np.random.Generator,
                        dp: DesignPoint | None = None) -> RobustResult:
    """Importance sampling with the Gaussian N(u*, L⁻¹) fitted at the design point."""
    dp = dp or model.design_point(gains)
    C = np.linalg.inv(dp.L)
    chol = np.linalg.cholesky(C)
    z = rng.standard_normal((n, model.n))
    u = dp.u + z @ chol.T
    log_q = -0.5 * np.sum(z**2, 1) - np.log(np.diag(chol)).sum()
    log_phi = -0.5 * np.sum(u**2, 1)
    p = np.array([model.cond.evaluate(model.theta(ui), gains).pf for ui in u])
    w = p * np.exp(log_phi - log_q)
    mean = float(w.mean())
    cov = float(w.std(ddof=1) / np.sqrt(n) / mean) if mean > 0 else np.inf
    return RobustResult(mean, float(np.log(mean)) if mean > 0 else -np.inf, "importance",
                        design_point=dp, cov=cov, n=n)
