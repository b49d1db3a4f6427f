"""Stationary response statistics, eqs. (20)-(21).

Σ_u = Φ Σ_u Φᵀ + B̄_u Σ_f B̄_uᵀ (eq. 20) is solved by scipy's bilinear (Schur-based)
method, never the Kronecker "direct" method. An unstable closed loop (spectral radius of
Φ ≥ 1) has no stationary covariance: it is reported as ``stable = False``, not raised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from .discrete import ClosedLoop


def spectral_radius(Phi: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(Phi)))) if Phi.size else 0.0


def lyapunov(Phi: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """X = Φ X Φᵀ + Q (eq. 20)."""
    X = solve_discrete_lyapunov(Phi, Q, method="bilinear")
    return 0.5 * (X + X.T)


@dataclass
class Moments:
    """σ_q² and σ_q̇² of every performance quantity (eqs. 21, 23)."""

    var: np.ndarray
    var_rate: np.ndarray


def moments(Sigma: np.ndarray, cl: ClosedLoop) -> Moments:
    """σ_q², σ_q̇² from Σ_u; linear in Σ_u, and evaluated in complex arithmetic when the
    closed-loop data are complex (for complex-step derivatives at fixed Σ_u)."""
    Sn = cl.Sn
    var = np.einsum("...ij,jk,...ik->...i", cl.a, Sigma, cl.a) + (cl.b**2) @ Sn
    var_rate = np.einsum("...ij,jk,...ik->...i", cl.ar, Sigma, cl.ar) + (cl.br**2) @ Sn
    if cl.diff.any():
        d = cl.diff
        a, b = cl.a[..., d, :], cl.b[..., d, :]
        lag1 = (np.einsum("...ij,...jk,kl,...il->...i", a, cl.Phi, Sigma, a)
                + np.einsum("...ij,...jk,k,...ik->...i", a, cl.Bn, Sn, b))
        var_rate = var_rate.astype(np.result_type(var_rate, lag1))
        var_rate[..., d] = 2.0 * (var[..., d] - lag1) / cl.dt**2
    return Moments(var, var_rate)


def moment_weights(cl: ClosedLoop, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """W = ∂/∂Σ_u of Σ_i α_i σ²_{q_i} + β_i σ²_{q̇_i} (symmetric), for the adjoint equation."""
    a, ar = np.real(cl.a), np.real(cl.ar)
    W = (a.T * alpha) @ a + (ar.T * np.where(cl.diff, 0.0, beta)) @ ar
    if cl.diff.any():
        d = cl.diff
        ad, bd = a[d], beta[d] / cl.dt**2
        aa = (ad.T * bd) @ ad
        Phi = np.real(cl.Phi)
        W = W + 2.0 * aa - (Phi.T @ aa + aa @ Phi)
    return 0.5 * (W + W.T)


@dataclass
class Response:
    """Stationary response of one closed loop."""

    stable: bool
    spectral_radius: float
    sigma: np.ndarray
    sigma_rate: np.ndarray
    Sigma: np.ndarray | None


def stationary_response(cl: ClosedLoop) -> Response:
    rho = spectral_radius(cl.Phi)
    nq = len(cl.names)
    if not rho < 1.0:
        return Response(False, rho, np.full(nq, np.inf), np.full(nq, np.inf), None)
    Sigma = lyapunov(cl.Phi, cl.Q)
    m = moments(Sigma, cl)
    return Response(True, rho, np.sqrt(np.maximum(m.var, 0.0)),
                    np.sqrt(np.maximum(m.var_rate, 0.0)), Sigma)
