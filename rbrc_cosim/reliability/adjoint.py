"""The adjoint of eq. (20) that every gradient of ln P(F|θ) goes through (see
:mod:`conditional`), the directional derivative along a complex-step closed loop, and the
gain gradient of eqs. (15)-(21) by hand.

With Λ = Φᵀ Λ Φ + W, W = ∂ log P / ∂Σ_u,

    d log P / dz = tr(Λ ∂Q/∂z) + 2 ⟨Λ Φ Σ_u, ∂Φ/∂z⟩ + (explicit terms at fixed Σ_u).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.reliability import clumping
from rbrc_cosim.reliability.discrete import ClosedLoop, Layout
from rbrc_cosim.reliability.discrete import transposed as _T
from rbrc_cosim.reliability.response import moments

_H = 1e-30  # complex step


@dataclass
class Adjoint:
    """What a gradient needs of one solved closed loop: Σ_u (eq. 20), the adjoint Λ of
    Λ = ΦᵀΛΦ + W, 2ΛΦΣ_u, and ∂ln P/∂σ², ∂ln P/∂σ̇² of every quantity."""

    Sigma: np.ndarray
    Lam: np.ndarray
    LPS: np.ndarray
    d_var: np.ndarray
    d_rate: np.ndarray
    # Vanmarcke's criterion (:mod:`clumping`): the series of Φ and ∂ln P/∂λ₁, ∂ln P/∂λ₂
    # (their σ² parts are in d_var, their Φ parts in LPS)
    series: clumping.Series | None = None
    d_l1: np.ndarray | None = None
    d_l2: np.ndarray | None = None

    def row(self, r: int) -> "Adjoint":
        """Row r of a batched adjoint."""
        def pick(x):
            return None if x is None else x[r]
        return Adjoint(self.Sigma[r], self.Lam[r], self.LPS[r], self.d_var[r], self.d_rate[r],
                       None if self.series is None else self.series.row(r),
                       pick(self.d_l1), pick(self.d_l2))

    def along(self, dPhi, dQ, dvar, drate):
        """d ln P along a perturbation of the closed loop (:func:`perturbation`), Rice's
        criterion (or any whose only explicit terms are σ² and σ̇²)."""
        return _directional(self.Lam, self.LPS, self.d_var, self.d_rate, dPhi, dQ, dvar, drate)

    def directional(self, cl_c: ClosedLoop, along=None):
        """d ln P along the complex step(s) carried by ``cl_c``; ``along``: its
        :func:`perturbation`, if at hand."""
        value = self.along(*(along or perturbation(self.Sigma, cl_c)))
        if self.series is None:
            return value
        # the λ's explicit parts through a, b and B_n (Φ's are in LPS, σ²'s in d_var)
        sp = clumping.spectral(cl_c, self.Sigma, 0.0, self.series, cl_c.a, cl_c.b, cl_c.Bn)
        return (value + np.sum(np.imag(sp.l1) / _H * self.d_l1, -1)
                + np.sum(np.imag(sp.l2) / _H * self.d_l2, -1))


def perturbation(Sigma, cl_c: ClosedLoop):
    """∂Φ, ∂Q, ∂σ²_q and ∂σ²_q̇ (at fixed Σ_u) along the complex step(s) carried by cl_c."""
    mc = moments(Sigma, cl_c)
    return (np.imag(cl_c.Phi) / _H, np.imag(cl_c.Q) / _H, np.imag(mc.var) / _H,
            np.imag(mc.var_rate) / _H)


def _directional(Lam, LPS, d_var, d_rate, dPhi, dQ, dvar, drate):
    """d log P along a perturbation: tr(Λ ∂Q) + ⟨2ΛΦΣ, ∂Φ⟩ + the explicit moment terms."""
    return (np.sum(Lam * dQ, (-1, -2)) + np.sum(LPS * dPhi, (-1, -2))
            + np.sum(dvar * d_var, -1) + np.sum(drate * d_rate, -1))


def _per_gain(X: np.ndarray, Y: np.ndarray, dK: np.ndarray) -> np.ndarray:
    """Σ_u X[i, u] (Y[i] · dK_j[u]) for every row i and gain j: (…, rows, n_free), one
    product per actuator u (a few; einsum's path search costs more than the sums)."""
    out = X[..., :1] * (Y @ _T(dK[..., 0, :]))
    for u in range(1, dK.shape[-2]):
        out = out + X[..., u:u + 1] * (Y @ _T(dK[..., u, :]))
    return out


def _contract(dK: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Σ_{u,c} dK_j[u, c] M[c, u] for every gain j (…, n_free)."""
    flat = dK.reshape(dK.shape[:-2] + (-1,))
    return (flat @ _T(M).reshape(M.shape[:-2] + (-1, 1)))[..., 0]


def gain_gradient(layout: Layout, cl: ClosedLoop, adj: Adjoint):
    """d ln P / dg_j for all free gains at once (…, n_free), by differentiating eqs.
    (15)-(21) by hand: Φ, B̄_u and the quantity rows are affine in the gains (u = K_U U +
    K_n n, K_U and K_n with a row per actuator). ``cl`` and ``adj`` may carry a leading
    batch axis (several θ)."""
    batch = adj.Sigma.shape[:-2]
    if layout.n_free == 0:
        return np.zeros(batch + (0,))
    Sigma, Lam, LPS, d_var, d_rate = adj.Sigma, adj.Lam, adj.LPS, adj.d_var, adj.d_rate
    n = cl.L0.shape[-1]
    dKU, dKn = layout.gain_directions(cl.L0, n)          # (…, j, u, nU), (j, u, n_o)
    Bce, Bn, Sn, a, b, D = cl.Bce, cl.Bn, cl.Sn, cl.a, cl.b, cl.D
    t_phi = _contract(dKU, _T(LPS) @ Bce)                             # ⟨2ΛΦΣ, ∂Φ⟩
    t_q = 2.0 * _contract(dKn, _T((_T(Bce) @ Lam @ Bn) * Sn))         # tr(Λ ∂Q)
    aS = a @ Sigma
    bS = b * Sn
    ds = 2.0 * (_per_gain(D, aS, dKU) + _per_gain(D, bS, dKn))
    arS = cl.ar @ Sigma
    dr = 2.0 * (_per_gain(cl.PBc, arS, dKU) + _per_gain(cl.PBc, cl.br * Sn, dKn))
    if cl.diff.any():
        d = cl.diff
        ad, Dd, aSd, bSd = a[..., d, :], D[..., d, :], aS[..., d, :], bS[..., d, :]
        aB = ad @ Bce                                                # (…, nd, n_u)
        dlag = (_per_gain(Dd, aSd @ _T(cl.Phi), dKU)                 # da Φ Σ aᵀ
                + _per_gain(aB, aSd, dKU)                            # a dΦ Σ aᵀ
                + _per_gain(Dd, ad @ cl.Phi @ Sigma, dKU)            # a Φ Σ daᵀ
                + _per_gain(Dd, bSd @ _T(Bn), dKU)                   # da Bn Sn bᵀ
                + _per_gain(aB, bSd, dKn)                            # a dBn Sn bᵀ
                + _per_gain(Dd, (ad @ Bn) * Sn, dKn))                # a Bn Sn dbᵀ
        dr[..., d, :] = 2.0 * (ds[..., d, :] - dlag) / cl.dt**2
    return (t_phi + t_q + (d_var[..., None, :] @ ds)[..., 0, :]
            + (d_rate[..., None, :] @ dr)[..., 0, :])
