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

from rbrc_cosim.reliability.discrete import ClosedLoop, every_row
from rbrc_cosim.reliability.discrete import transposed as _T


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

    :meth:`stack` makes one for a stack of Φ (several θ): the factorisations and solves
    row by row, the products around them for the stack at once; its ``forward`` and
    ``adjoint`` then take and give stacks.
    """

    def __init__(self, Phi: np.ndarray):
        n = Phi.shape[0]
        self._set(np.linalg.inv(Phi + np.eye(n))[None], Phi[None])
        self.spectral_radius = float(self.radii[0])

    def _set(self, inv_p: np.ndarray, Phis: np.ndarray) -> None:
        """(Φ + I)⁻¹ and the Schur factors of b for every row (raises LinAlgError where
        dgees fails)."""
        n = Phis.shape[-1]
        self.inv_p = inv_p                                     # (Φ + I)⁻¹
        b = (_T(Phis) - np.eye(n)) @ _T(inv_p)
        self.T, self.U = np.empty_like(b), np.empty_like(b)
        mu = np.empty(b.shape[:-1], complex)  # μ = (λ - 1)/(λ + 1), λ the eigenvalues of Φ
        for r, br in enumerate(b):
            T, _, wr, wi, U, _, info = lapack.dgees(_no_sort, br)
            if info != 0:
                raise np.linalg.LinAlgError(f"dgees failed (info {info})")
            self.T[r], self.U[r] = T, U
            mu[r].real, mu[r].imag = wr, wi
        self.radii = (np.max(np.abs((1 + mu) / (1 - mu)), -1) if n
                      else np.zeros(len(b)))

    @classmethod
    def if_stable(cls, Phi: np.ndarray) -> tuple["LyapunovPair | None", float]:
        """The pair and Φ's spectral radius, or (None, radius ≥ 1) where Φ is not stable
        (no stationary response)."""
        try:
            pair = cls(Phi)
        except np.linalg.LinAlgError:            # an eigenvalue at -1
            return None, 1.0
        return (pair if pair.spectral_radius < 1.0 else None), pair.spectral_radius

    @classmethod
    def stack(cls, Phis: np.ndarray) -> tuple["LyapunovPair | None", np.ndarray, np.ndarray]:
        """The pair of the stable rows of a stack of Φ, those rows' indices, and every
        row's spectral radius (1 where Φ has an eigenvalue at -1)."""
        pair = cls.__new__(cls)
        try:
            pair._set(np.linalg.inv(Phis + np.eye(Phis.shape[-1])), Phis)
        except np.linalg.LinAlgError:    # a row with an eigenvalue at -1: row by row
            return cls._row_by_row(Phis)
        keep = np.flatnonzero(pair.radii < 1.0)
        if len(keep) == len(Phis):               # the usual case
            return pair, keep, pair.radii
        if not len(keep):
            return None, keep, pair.radii
        return pair.rows(keep), keep, pair.radii

    @classmethod
    def _row_by_row(cls, Phis):
        """:meth:`stack` one row at a time (:meth:`if_stable` for each)."""
        found = [cls.if_stable(P) for P in Phis]
        radii = np.array([rho for _, rho in found])
        keep = np.array([r for r, (p, _) in enumerate(found) if p is not None], int)
        if not len(keep):
            return None, keep, radii
        pair = cls.__new__(cls)
        pair.inv_p = np.concatenate([found[r][0].inv_p for r in keep])
        pair.T = np.concatenate([found[r][0].T for r in keep])
        pair.U = np.concatenate([found[r][0].U for r in keep])
        pair.radii = radii[keep]
        return pair, keep, radii

    def rows(self, idx) -> "LyapunovPair":
        """The pair of some rows of a stack (this pair itself where they are all of them)."""
        if every_row(idx, len(self.T)):
            return self
        sub = LyapunovPair.__new__(LyapunovPair)
        sub.inv_p, sub.T, sub.U = self.inv_p[idx], self.T[idx], self.U[idx]
        sub.radii = self.radii[idx]
        return sub

    def _solve(self, C: np.ndarray, trana: str, tranb: str) -> np.ndarray:
        """The equations of C (a stack): row r by the factors of row r, or all by one
        pair's."""
        Ct = _T(self.U) @ C @ self.U
        Y = np.empty_like(Ct)
        shared = len(self.T) == 1
        for r in range(len(Ct)):
            T = self.T[0 if shared else r]
            y, scale, info = lapack.dtrsyl(T, T, -Ct[r], trana=trana, tranb=tranb)
            if info < 0:
                raise np.linalg.LinAlgError(f"dtrsyl failed (info {info})")
            Y[r] = y * (1.0 / scale)
        X = self.U @ Y @ _T(self.U)
        return 0.5 * (X + _T(X))

    def forward(self, Q: np.ndarray) -> np.ndarray:
        """X of X = ΦXΦᵀ + Q: Q one matrix, or a stack (a row per Φ of a stack, or any
        number for one Φ)."""
        single = Q.ndim == 2
        X = self._solve(2.0 * self.inv_p @ (Q[None] if single else Q) @ _T(self.inv_p),
                        "T", "N")
        return X[0] if single else X

    def adjoint(self, W: np.ndarray) -> np.ndarray:
        """Λ of Λ = ΦᵀΛΦ + W, W as in :meth:`forward`."""
        single = W.ndim == 2
        X = self._solve(2.0 * _T(self.inv_p) @ (W[None] if single else W) @ self.inv_p,
                        "N", "T")
        return X[0] if single else X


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
    """W = ∂/∂Σ_u of Σ_i α_i σ²_{q_i} + β_i σ²_{q̇_i} (symmetric), for the adjoint equation;
    ``cl``, α and β may carry a leading batch axis (several θ at once)."""
    a, ar = np.real(cl.a), np.real(cl.ar)
    W = _T(a * alpha[..., None]) @ a + _T(ar * np.where(cl.diff, 0.0, beta)[..., None]) @ ar
    if cl.diff.any():
        d = cl.diff
        ad = a[..., d, :]
        aa = _T(ad * (beta[..., d] / cl.dt**2)[..., None]) @ ad
        Phi = np.real(cl.Phi)
        W = W + 2.0 * aa - (_T(Phi) @ aa + aa @ Phi)
    return 0.5 * (W + _T(W))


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
