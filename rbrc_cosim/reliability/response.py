"""Stationary response statistics, eqs. (20)-(21).

Σ_u = Φ Σ_u Φᵀ + B̄_u Σ_f B̄_uᵀ (eq. 20) is solved by the bilinear map to a continuous
equation and Bartels–Stewart on a real Schur form (:class:`LyapunovPair`, O(n³)), never by
the Kronecker "direct" method (O(n⁶)). An unstable closed loop (spectral radius of
Φ ≥ 1) has no stationary covariance: it is reported as ``stable = False``, not raised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from rbrc_cosim.reliability.discrete import ClosedLoop


def spectral_radius(Phi: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(Phi)))) if Phi.size else 0.0


def _no_sort(wr, wi):
    return False


def lyapunov(Phi: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """X = Φ X Φᵀ + Q (eq. 20)."""
    return LyapunovPair(Phi).forward(Q)


class LyapunovPair:
    """Both discrete Lyapunov equations of one Φ from one real Schur factorisation:

        X = Φ X Φᵀ + Q      (eq. 20, the covariance)
        Λ = Φᵀ Λ Φ + W      (its adjoint, for gradients).

    The bilinear map b = (Φᵀ - I)(Φᵀ + I)⁻¹ turns them into the continuous equations
    bᵀX + Xb = -2(Φ+I)⁻¹Q(Φᵀ+I)⁻¹ and bΛ + Λbᵀ = -2(Φᵀ+I)⁻¹W(Φ+I)⁻¹, which share b = U T Uᵀ
    and are solved by LAPACK's triangular Sylvester solver (Bartels–Stewart).
    """

    def __init__(self, Phi: np.ndarray):
        n = Phi.shape[0]
        eye = np.eye(n)
        self.inv_p = np.linalg.inv(Phi + eye)            # (Φ + I)⁻¹
        b = (Phi.T - eye) @ self.inv_p.T
        self.T, _, wr, wi, self.U, _, info = lapack.dgees(_no_sort, b)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgees failed (info {info})")
        mu = wr + 1j * wi                   # μ = (λ - 1)/(λ + 1) for the eigenvalues λ of Φ
        self.spectral_radius = float(np.max(np.abs((1 + mu) / (1 - mu)))) if n else 0.0

    @classmethod
    def if_stable(cls, Phi: np.ndarray) -> tuple["LyapunovPair | None", float]:
        """The pair and Φ's spectral radius, or (None, radius ≥ 1) where Φ is not stable
        (no stationary response)."""
        try:
            pair = cls(Phi)
        except np.linalg.LinAlgError:            # an eigenvalue at -1
            return None, 1.0
        return (pair if pair.spectral_radius < 1.0 else None), pair.spectral_radius

    def _solve(self, C: np.ndarray, trana: str, tranb: str) -> np.ndarray:
        Ct = self.U.T @ C @ self.U
        Y, scale, info = lapack.dtrsyl(self.T, self.T, -Ct, trana=trana, tranb=tranb)
        if info < 0:
            raise np.linalg.LinAlgError(f"dtrsyl failed (info {info})")
        X = self.U @ (Y * (1.0 / scale)) @ self.U.T
        return 0.5 * (X + X.T)

    def forward(self, Q: np.ndarray) -> np.ndarray:
        return self._solve(2.0 * self.inv_p @ Q @ self.inv_p.T, "T", "N")

    def adjoint(self, W: np.ndarray) -> np.ndarray:
        return self._solve(2.0 * self.inv_p.T @ W @ self.inv_p, "N", "T")


@dataclass
class Moments:
    """σ_q² and σ_q̇² of every performance quantity (eqs. 21, 23)."""

    var: np.ndarray
    var_rate: np.ndarray


def moments(Sigma: np.ndarray, cl: ClosedLoop) -> Moments:
    """σ_q², σ_q̇² from Σ_u; linear in Σ_u, and evaluated in complex arithmetic when the
    closed-loop data are complex (for complex-step derivatives at fixed Σ_u)."""
    Sn = cl.Sn
    aS = cl.a @ Sigma
    var = np.sum(aS * cl.a, -1) + (cl.b**2) @ Sn
    var_rate = np.sum((cl.ar @ Sigma) * cl.ar, -1) + (cl.br**2) @ Sn
    if cl.diff.any():
        d = cl.diff
        a, b = cl.a[..., d, :], cl.b[..., d, :]
        lag1 = (np.sum((a @ cl.Phi) @ Sigma * a, -1)
                + np.sum((a @ cl.Bn) * Sn * b, -1))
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
