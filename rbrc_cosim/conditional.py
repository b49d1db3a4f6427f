"""Conditional failure probability P(F|θ) and its exact gradient, eqs. (22)-(24).

For each performance quantity, Rice's mean out-crossing rate of the double barrier ±β_i

    ν_i = σ_q̇ / (π σ_q) exp(-β_i² / (2σ_q²))                               (eq. 23)

and P(F|θ) ≈ 1 - exp(-Σ_i ν_i T) (eq. 24), computed as log P in a way that does not
underflow.

The gradient of log P with respect to θ and the gains costs one extra Lyapunov solve
(the adjoint of eq. 20): with Λ = Φᵀ Λ Φ + W, W = ∂ log P / ∂Σ_u,

    d log P / dz = tr(Λ ∂Q/∂z) + 2 ⟨Λ Φ Σ_u, ∂Φ/∂z⟩ + (explicit terms at fixed Σ_u),

where the partial derivatives of the cheap closed-loop assembly are taken by the complex
step (exact to rounding; the assembly, including the matrix exponential, is analytic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from .discrete import ClosedLoop, Layout, close_loop, zoh
from .models import build_plant, parameter_values
from .problem import Problem
from .response import Moments, lyapunov, moment_weights, moments, spectral_radius

_H = 1e-30  # complex step


def log_pf_from_moments(m: Moments, thresholds: np.ndarray, T: float):
    """log P(F|θ) (eq. 24) and its partials with respect to σ_q² and σ_q̇².

    Returns (log P, ∂/∂var, ∂/∂var_rate, log ν (per quantity, -inf where σ = 0)).
    """
    var, var_rate = np.real(m.var), np.real(m.var_rate)
    live = (var > 0) & (var_rate > 0)
    log_nu = np.full(var.shape, -np.inf)
    with np.errstate(divide="ignore"):
        log_nu[live] = (0.5 * np.log(var_rate[live] / var[live]) - np.log(np.pi)
                        - thresholds[live] ** 2 / (2 * var[live]))
    if not live.any():
        return -np.inf, np.zeros_like(var), np.zeros_like(var), log_nu
    top = log_nu[live].max()
    lx = top + np.log(np.exp(log_nu[live] - top).sum()) + np.log(T)   # log(νT)
    x = np.exp(lx)
    if x < 1e-8:
        logp, dlogp_dlx = lx - 0.5 * x, 1.0 - 0.5 * x
    else:
        logp, dlogp_dlx = np.log(-np.expm1(-x)), x / np.expm1(x)
    w = np.zeros_like(var)
    w[live] = np.exp(log_nu[live] + np.log(T) - lx)          # ∂ log(νT) / ∂ log ν_i
    g = dlogp_dlx * w
    d_var = np.zeros_like(var)
    d_rate = np.zeros_like(var)
    d_var[live] = g[live] * (-0.5 / var[live] + thresholds[live] ** 2 / (2 * var[live] ** 2))
    d_rate[live] = g[live] * 0.5 / var_rate[live]
    return logp, d_var, d_rate, log_nu


@dataclass
class Evaluation:
    """P(F|θ) for one θ and one set of gains."""

    stable: bool
    spectral_radius: float
    log_pf: float
    sigma: np.ndarray
    sigma_rate: np.ndarray
    log_nu: np.ndarray
    grad_theta: np.ndarray | None = None
    grad_gains: np.ndarray | None = None

    @property
    def pf(self) -> float:
        return float(np.exp(self.log_pf))

    @property
    def crossing_rate(self) -> np.ndarray:
        return np.exp(self.log_nu)


class ConditionalModel:
    """P(F|θ, G) of one problem and controller layout, as a function of the uncertain
    parameters θ (the problem's ``uncertain`` list, in order) and the free gains."""

    def __init__(self, problem: Problem, layout: Layout, base: str = "nominal"):
        self.problem = problem
        self.layout = layout
        self.names = problem.uncertain
        self.fixed = parameter_values(problem, "nominal") if base == "nominal" else base
        self.thresholds = np.array([q.threshold for q in problem.quantities])
        self.quantities = [q.name for q in problem.quantities]
        self.T = problem.duration
        self._cache_key = None

    def theta_dict(self, theta) -> dict:
        d = dict(self.fixed)
        d.update(zip(self.names, theta))
        return d

    def nominal_theta(self) -> np.ndarray:
        return np.array([self.problem.parameters[n].nominal for n in self.names])

    def actual_theta(self) -> np.ndarray:
        d = parameter_values(self.problem, "actual")
        return np.array([d[n] for n in self.names])

    def _discrete(self, theta):
        key = tuple(np.asarray(theta, dtype=complex).tolist())
        if key != self._cache_key:
            plant = build_plant(self.problem, self.theta_dict(theta))
            self._cached = (plant, zoh(plant, self.problem.dt))
            self._cache_key = key
        return self._cached

    def closed_loop(self, theta, gains) -> ClosedLoop:
        plant, disc = self._discrete(theta)
        return close_loop(self.problem, plant, disc, self.layout, gains, self.quantities)

    def evaluate(self, theta, gains, gradient: str = "none") -> Evaluation:
        """P(F|θ, G); ``gradient`` is 'none', 'gains', 'theta' or 'both'."""
        cl = self.closed_loop(theta, gains)
        rho = spectral_radius(cl.Phi)
        nq = len(self.quantities)
        if not rho < 1.0:
            nan = np.zeros(0)
            return Evaluation(False, rho, 0.0, np.full(nq, np.inf), np.full(nq, np.inf),
                              np.full(nq, np.inf),
                              np.zeros(len(self.names)) if gradient in ("theta", "both") else None,
                              np.zeros(self.layout.n_free) if gradient in ("gains", "both") else nan)
        Sigma = lyapunov(cl.Phi, cl.Q)
        m = moments(Sigma, cl)
        logp, d_var, d_rate, log_nu = log_pf_from_moments(m, self.thresholds, self.T)
        ev = Evaluation(True, rho, float(logp), np.sqrt(np.maximum(m.var, 0)),
                        np.sqrt(np.maximum(m.var_rate, 0)), log_nu)
        if gradient == "none" or not np.isfinite(logp):
            return ev
        W = moment_weights(cl, d_var, d_rate)
        Lam = solve_discrete_lyapunov(cl.Phi.T, W, method="bilinear")
        LPS = 2.0 * Lam @ cl.Phi @ Sigma

        def total(cl_c: ClosedLoop) -> float:
            """d log P along the complex perturbation carried by cl_c."""
            dPhi = np.imag(cl_c.Phi) / _H
            dQ = np.imag(cl_c.Q) / _H
            mc = moments(Sigma, cl_c)
            explicit = (d_var @ (np.imag(mc.var) / _H) + d_rate @ (np.imag(mc.var_rate) / _H))
            return float(np.sum(Lam * dQ) + np.sum(LPS * dPhi) + explicit)

        gains = np.asarray(gains, dtype=float)
        if gradient in ("gains", "both"):
            plant, disc = self._discrete(theta)
            g = np.zeros(self.layout.n_free)
            for j in range(self.layout.n_free):
                gc = gains.astype(complex)
                gc[j] += 1j * _H
                g[j] = total(close_loop(self.problem, plant, disc, self.layout, gc,
                                        self.quantities))
            ev.grad_gains = g
        if gradient in ("theta", "both"):
            theta = np.asarray(theta, dtype=float)
            g = np.zeros(len(self.names))
            for j in range(len(self.names)):
                tc = theta.astype(complex)
                tc[j] += 1j * _H
                plant = build_plant(self.problem, self.theta_dict(tc))
                g[j] = total(close_loop(self.problem, plant, zoh(plant, self.problem.dt),
                                        self.layout, gains, self.quantities))
            ev.grad_theta = g
        return ev
