"""A second first-passage approximation, to quantify the bias of the Poisson assumption in
eqs. (22)-(24): Vanmarcke's (1975) clumping correction for narrow-band processes,

    ν_VM = ν_Rice · [1 - exp(-√(π/2) δ^1.2 β/σ)] / [1 - exp(-β²/(2σ²))],
    P(F) ≈ 1 - (1 - P₀) exp(-Σ ν_VM T),

with δ = √(1 - λ₁²/(λ₀λ₂)) the spectral bandwidth factor of q and P₀ the probability of
starting beyond a threshold. The spectral moments λ_k = ∫ ω^k G(ω) dω come from the closed
loop's frequency response (eqs. 15-21) on a grid up to the Nyquist frequency.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from rbrc_cosim.reliability.discrete import ClosedLoop
from rbrc_cosim.reliability.response import stationary_response


def excitation_input(cl: ClosedLoop) -> np.ndarray:
    """B_x with B_x B_xᵀ = the excitation's part of Q (Q without the measurement noise),
    one column per excitation input."""
    Qw = cl.Q - (cl.Bn * cl.Sn) @ cl.Bn.T
    evals, evecs = np.linalg.eigh(0.5 * (Qw + Qw.T))
    keep = evals > 1e-12 * max(evals.max(), 1e-300)
    return evecs[:, keep] * np.sqrt(evals[keep])


def spectral_moments(cl: ClosedLoop, n_freq: int = 4096) -> np.ndarray:
    """(λ₀, λ₁, λ₂) per quantity (rows), one-sided, ω in rad/s, of the discrete spectrum."""
    dt = cl.dt
    nU = cl.Phi.shape[0]
    w = (np.arange(n_freq) + 0.5) * (math.pi / dt) / n_freq
    z = np.exp(1j * w * dt)
    # inputs: the excitation (through Q's excitation part) and each sensor's noise
    Bx = excitation_input(cl)
    B = np.hstack([Bx, cl.Bn * np.sqrt(cl.Sn)])
    D = np.hstack([np.zeros((len(cl.names), Bx.shape[1])), cl.b * np.sqrt(cl.Sn)])
    M = z[:, None, None] * np.eye(nU) - cl.Phi[None]
    R = np.linalg.solve(M, np.broadcast_to(B, (n_freq,) + B.shape))   # (F, nU, m)
    H = np.einsum("qu,fum->fqm", cl.a, R) + D[None]
    G = np.sum(np.abs(H) ** 2, axis=2)                      # (F, nq), up to a constant
    dw = w[1] - w[0]
    lam = np.stack([np.sum(G * w[:, None] ** k, 0) * dw for k in range(3)], 1)
    return lam


def vanmarcke_pf(cl: ClosedLoop, thresholds: np.ndarray, T: float) -> float:
    """P(F|θ) with Vanmarcke's clumping correction (see the module docstring)."""
    resp = stationary_response(cl)
    if not resp.stable:
        return 1.0
    sigma, sigma_rate = resp.sigma, resp.sigma_rate
    lam = spectral_moments(cl)
    live = sigma > 0
    rate = 0.0
    p_inside = 1.0
    for i in np.flatnonzero(live):
        r = thresholds[i] / sigma[i]
        nu = sigma_rate[i] / (math.pi * sigma[i]) * math.exp(-0.5 * r * r)
        l0, l1, l2 = lam[i]
        delta = math.sqrt(max(1.0 - l1 * l1 / (l0 * l2), 0.0))
        clump = (1.0 - math.exp(-math.sqrt(math.pi / 2) * delta**1.2 * r)) / \
            (1.0 - math.exp(-0.5 * r * r))
        rate += nu * clump
        p_inside *= 1.0 - 2.0 * ndtr(-r)
    return float(1.0 - p_inside * math.exp(-rate * T))


def discrete_first_passage(cond, thetas: np.ndarray, gains, T: float,
                           rng: np.random.Generator, chains_per_theta: int = 1) -> np.ndarray:
    """Failure indicators of the discrete closed loop (eqs. 15-21) by direct simulation:
    one chain per row of ``thetas`` (repeated ``chains_per_theta`` times), started from the
    stationary distribution N(0, Σ_u), every |q_i[k]| checked against β_i for k < T/Δt.

    The exact first passage of the same discrete Gaussian model that Rice's formula
    approximates, so P(F) from it minus eq. (24) is the error of the Poisson assumption alone.
    Unstable closed loops count as failures.
    """
    def factor(M):
        """F with F Fᵀ = M (M symmetric positive semi-definite)."""
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        return V * np.sqrt(np.maximum(w, 0.0))

    gains = np.asarray(gains, dtype=float)
    thetas = np.atleast_2d(thetas)
    cls = [cond.closed_loop(t, gains) for t in thetas]
    resp = [stationary_response(c) for c in cls]          # one Lyapunov solve per θ
    stable = np.repeat(np.array([r.stable for r in resp]), chains_per_theta)
    out = ~stable
    keep = [c for c, r in zip(cls, resp) if r.stable]
    sigmas = [r.Sigma for r in resp if r.stable]
    if not keep:
        return out
    idx = np.flatnonzero(stable)
    rep = lambda x: np.repeat(np.stack(x), chains_per_theta, axis=0)  # noqa: E731
    Phi = rep([c.Phi for c in keep])
    a = rep([c.a for c in keep])
    L0 = rep([factor(S) for S in sigmas])
    # excitation and noise enter separately, so the noise also reaches q through b
    Lw = rep([excitation_input(c) for c in keep])
    rank = Lw.shape[-1]                                 # the excitation's input count
    Bn = rep([c.Bn * np.sqrt(c.Sn) for c in keep])
    bs = rep([c.b * np.sqrt(c.Sn) for c in keep])
    n = Phi.shape[-1]
    thr = cond.thresholds
    m = len(idx)
    U = np.einsum("kij,kj->ki", L0, rng.standard_normal((m, n)))
    failed = np.zeros(m, bool)
    no = Bn.shape[-1]
    for _ in range(int(round(T / cond.problem.dt))):
        q = np.einsum("kij,kj->ki", a, U)
        U = np.einsum("kij,kj->ki", Phi, U) + np.einsum(
            "kij,kj->ki", Lw, rng.standard_normal((m, rank)))
        if no:
            e = rng.standard_normal((m, no))
            q += np.einsum("kij,kj->ki", bs, e)
            U += np.einsum("kij,kj->ki", Bn, e)
        failed |= np.any(np.abs(q) > thr, axis=1)
    out[idx] = failed
    return out
