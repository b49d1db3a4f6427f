"""The θ gradient of ln P(F|θ) in one pass: reverse mode through eqs. (10)-(21).

With the adjoint solution Λ of eq. (20) fixed (:class:`~rbrc_cosim.reliability.adjoint
.Adjoint`), d ln P/dθ_j is the derivative of the functional

    F = tr(Λ Q) + ⟨2ΛΦΣ_u, Φ⟩ + Σ_i (∂ln P/∂σ_i²) σ_i² + (∂ln P/∂σ̇_i²) σ̇_i²

of the closed-loop data at fixed Σ_u. The complex step (:mod:`conditional`) takes it along
each θ_j in turn: N_θ closed loops, each through a Fréchet derivative of the exponential,
O(N_θ n³). Here F is differentiated once backwards, to the matrix W = ∂F/∂E of the block
exponential E = e^{[[A, B, B_c], [0]]Δt} (eq. 10) and to the plant's output rows; the
adjoint of the Fréchet derivative, ⟨W, L(X, Ẋ)⟩ = ⟨L(Xᵀ, W), Ẋ⟩, carries W back to the
block matrix X in one exponential of twice its size (:func:`frechet`), and the
plant being affine in θ, every parameter's term is a dot product with the plant's fixed
Jacobian: O(n³ + N_θ n²). The complex step stays as the test of this route.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from rbrc_cosim.reliability.discrete import feedback_gain
from rbrc_cosim.reliability.discrete import transposed as _T


def theta_gradient(plant, disc, cl, adj, layout, gains, jacobian: np.ndarray,
                   keys: list[str]) -> np.ndarray:
    """d ln P/dθ (…, N_θ) at real θ: ``plant``, its ZOH ``disc`` and closed loop ``cl``
    (eqs. 8-21) for ``layout`` and ``gains``, ``adj`` the adjoint data, ``jacobian`` the
    affine plant's ∂(flat plant)/∂θ with its row ``keys`` in order (see
    ``model.family.affine_plant``). Every array may carry the same leading batch axis
    (several θ at once)."""
    G = layout.gain_matrices(np.asarray(gains, dtype=float))
    Sigma, Lam, LPS, d_var, d_rate = adj.Sigma, adj.Lam, adj.LPS, adj.d_var, adj.d_rate
    n, nw, dt = plant.n, plant.B.shape[-1], cl.dt
    batch = plant.A.shape[:-2]
    no, npl = G.shape[-1], G.shape[0] - 1
    Phi, Bn, Sn, a, b, ar, br = cl.Phi, cl.Bn, cl.Sn, cl.a, cl.b, cl.ar, cl.br
    D, PBc, diff = cl.D, cl.PBc, cl.diff
    KU = feedback_gain(G, cl.L0)                        # (…, n_u, nU): u = K_U U + K_n n
    Kn = G[0]                                           # (n_u, N_o)
    # moments at fixed Σ (eqs. 21, 23) backwards; a diff row's rate is 2(σ² - lag1)/Δt²
    c = np.where(diff, 2.0 * d_rate / dt**2, 0.0)
    w_var = d_var + c
    w_rate = np.where(diff, 0.0, d_rate)
    g_a = 2.0 * w_var[..., None] * (a @ Sigma)
    g_b = 2.0 * w_var[..., None] * b * Sn
    g_ar = 2.0 * w_rate[..., None] * (ar @ Sigma)
    g_br = 2.0 * w_rate[..., None] * br * Sn
    g_Phi = LPS.copy()                                  # ⟨2ΛΦΣ, Φ⟩
    g_Bn = 2.0 * (Lam @ Bn) * Sn                        # tr(Λ Bn Sn Bnᵀ)
    if diff.any():                                      # lag1 = aΦΣaᵀ + aBn Sn bᵀ, weight -c
        d = np.flatnonzero(diff)
        ad, bd, cd = a[..., d, :], b[..., d, :], c[..., d][..., None]
        M = Phi @ Sigma
        g_a[..., d, :] -= cd * (ad @ (M + _T(M)) + (bd * Sn) @ _T(Bn))
        g_b[..., d, :] -= cd * ((ad @ Bn) * Sn)
        g_Phi -= _T(ad * cd) @ (ad @ Sigma)
        g_Bn -= _T(ad * cd) @ (bd * Sn)
    # the quantity rows: a = [P, 0] + D K_U, b = D K_n, ar = [P A, 0] + (P B_c) K_U
    g_P = g_a[..., :n].copy()
    g_D = g_a @ _T(KU) + g_b @ Kn.T                     # (…, n_q, n_u)
    g_PBc = np.where(diff[:, None], 0.0, g_ar @ _T(KU) + g_br @ Kn.T)
    g_KU = _T(D) @ g_a + _T(PBc) @ g_ar                 # (…, n_u, nU)
    g_PA = np.where(diff[:, None], 0.0, g_ar[..., :n])
    P = np.concatenate([plant.rows[k][0] for k in cl.names], -2)
    g_P += g_PA @ _T(plant.A) + g_PBc @ _T(plant.Bc)
    g_A = _T(P) @ g_PA
    g_Bc = _T(P) @ g_PBc
    # Φ (eqs. 15-19): [[Ad + B̄c K_U[:n], B̄c K_U[n:]], [L0, 0], [0, shift]]; B̄_u n
    g_KU = g_KU + _T(disc.Bcd) @ g_Phi[..., :n, :]
    g_Ad = g_Phi[..., :n, :n]
    g_Bcd = g_Phi[..., :n, :] @ _T(KU) + g_Bn[..., :n, :] @ Kn.T
    g_L0 = Kn.T @ g_KU[..., :n]                          # K_U[:, :n] = G_0 L0
    if npl:
        g_L0 += g_Phi[..., n:n + no, :n]
    g_Bd = 2.0 * (2.0 * np.pi / dt) * (Lam[..., :n, :n] @ disc.Bd)   # tr(Λ Σ_w Bw Bwᵀ)
    # back through the block exponential (eq. 10): ⟨W, L(X, Ẋ)⟩ = ⟨L(Xᵀ, W), Ẋ⟩
    nu = plant.Bc.shape[-1]
    m = n + nw + nu
    X = np.zeros(batch + (m, m))
    X[..., :n, :n], X[..., :n, n:n + nw], X[..., :n, n + nw:] = plant.A, plant.B, plant.Bc
    W = np.zeros(batch + (m, m))
    W[..., :n, :n], W[..., :n, n:n + nw], W[..., :n, n + nw:] = g_Ad, g_Bd, g_Bcd
    WX = frechet(_T(X) * dt, W) * dt
    g_A = g_A + WX[..., :n, :n]
    g_B = WX[..., :n, n:n + nw]
    g_Bc = g_Bc + WX[..., :n, n + nw:]
    # onto the affine plant's flat layout: A, B, Bc, then (P, D) of each row, keys sorted
    none = (np.zeros(batch + (n,)), np.zeros(batch + (nu,)))   # a row without a term
    rows = {name: (g_P[..., i, :], g_D[..., i, :]) for i, name in enumerate(cl.names)}
    for i, s in enumerate(layout.sensors):
        gp, gd = rows.get(s, none)
        rows[s] = (gp + g_L0[..., i, :], gd)
    parts = [x.reshape(batch + (-1,)) for x in (g_A, g_B, g_Bc)]
    for k in keys:
        parts.extend(rows.get(k, none))
    return np.concatenate(parts, -1) @ jacobian


def frechet(A: np.ndarray, E: np.ndarray) -> np.ndarray:
    """The Fréchet derivative L(A, E) of the matrix exponential at A along E, for stacks of
    matrices: the upper right block of exp([[A, E], [0, A]]) (Higham, Functions of
    Matrices, eq. 10.15), E scaled to A's norm first (L is linear in E), so that the
    block's scaling and squaring is chosen by A."""
    m = A.shape[-1]
    size = np.linalg.norm(E, 1, axis=(-2, -1))
    s = np.where(size > 0, np.linalg.norm(A, 1, axis=(-2, -1)) / np.where(size > 0, size, 1.0),
                 1.0)
    s = np.where(s > 0, s, 1.0)[..., None, None]
    Z = np.zeros(A.shape[:-2] + (2 * m, 2 * m))
    Z[..., :m, :m] = A
    Z[..., m:, m:] = A
    Z[..., :m, m:] = E * s
    return expm(Z)[..., :m, m:] / s
