"""Vanmarcke's (1975) clumping correction as a design criterion: ln P(F|θ) with its exact
partials, on the spectral moments of the discrete closed loop (eqs. 15-21).

**Spectral moments by series.** With R[k] = E[q[k] q[0]] the lag covariances of a
quantity, R[0] = σ², and for k ≥ 1 R[k] = a Φᵏ Σ_u aᵀ + a Φᵏ⁻¹ B_n Σ_n bᵀ, the one-sided
discrete spectrum G(ω) = (Δt/π)[R[0] + 2 Σ_k R[k] cos ωkΔt] on (0, π/Δt) has

    λ₀ = R[0],
    λ₁ = π/(2Δt) R[0] - 4/(πΔt) Σ_{k odd} R[k]/k²,
    λ₂ = π²/(3Δt²) R[0] + 4/Δt² Σ_{k≥1} (-1)ᵏ R[k]/k².

With 1/k² = ∫₀^∞ s e^{-ks} ds the sums are matrix functions of Φ,

    Σ_{k odd} Φᵏ/k² = Φ N_o,   N_o = ∫ s e^{-s} (I - e^{-2s} Φ²)⁻¹ ds,
    Σ_{k≥1} (-1)ᵏ Φᵏ/k² = -Φ N_a,   N_a = ∫ s e^{-s} (I + e^{-s} Φ)⁻¹ ds,

(and Φᵏ⁻¹ gives N itself), each by the trapezoid rule in x = ln s. The integrands' poles
lie at s = ln μ + iπm for Φ's eigenvalues |μ| < 1, at least π/2 off the real x axis, so
the rule converges as e^{-π²/h}: :data:`STEP` gives rounding. These are the moments that
:func:`~rbrc_cosim.reliability.first_passage.spectral_moments` takes on a frequency grid,
by another route.

**The criterion.** As in :func:`~rbrc_cosim.reliability.first_passage.vanmarcke_pf`,

    ν_VM,q = ν_q [1 - exp(-√(π/2) δ_q^1.2 r_q)] / [1 - exp(-r_q²/2)],   r_q = β_q/σ_q,
    P(F|θ) = 1 - Π_q (1 - P₀,q) exp(-Σ_q ν_VM,q T),   P₀,q = erfc(r_q/√2),

with ν_q Rice's rate (eq. 23) and δ_q = √(1 - λ₁²/(λ₀λ₂)). The partials of ln P in σ²,
σ̇², λ₁ and λ₂ are by the complex step (the formula is analytic); the gradient in Σ_u and
Φ of the moments themselves is :func:`weights`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.special import erfcx

from rbrc_cosim.reliability.discrete import ClosedLoop
from rbrc_cosim.reliability.discrete import transposed as _T

STEP = 0.3                     # the trapezoid's step in x = ln s
_X = (math.log(1e-9), math.log(60.0))   # beyond: below rounding of the integrals
_H = 1e-30                     # complex step
_DELTA2_FLOOR = 1e-12          # δ² below this (rounding): taken as this, flat


def _nodes(step: float = STEP) -> tuple[np.ndarray, np.ndarray]:
    """(τ = e^{-s}, h s²) of the trapezoid rule in x = ln s for ∫ s f(s) ds."""
    x = np.arange(_X[0], _X[1] + step, step)
    s = np.exp(x)
    return np.exp(-s), step * s * s


@dataclass
class Series:
    """N_o and N_a (module docstring) of a real Φ (or a stack of them), and Φ itself."""

    Phi: np.ndarray
    No: np.ndarray
    Na: np.ndarray
    step: float = STEP

    @classmethod
    def of(cls, Phi: np.ndarray, step: float = STEP) -> "Series":
        Phi = np.real(Phi)
        No, Na = np.zeros_like(Phi), np.zeros_like(Phi)
        for _, wt, Mo, Ma in _resolvents(Phi, step):
            No += wt * Mo
            Na += wt * Ma
        return cls(Phi, No, Na, step)

    def row(self, r) -> "Series":
        return Series(self.Phi[r], self.No[r], self.Na[r], self.step)


def _resolvents(Phi: np.ndarray, step: float):
    """(τ, the node's weight, (I - τ²Φ²)⁻¹, (I + τΦ)⁻¹) at each node, one at a time (a
    stack of Φ at once: memory bounded by the stack, not by the nodes)."""
    tau, w = _nodes(step)
    eye = np.eye(Phi.shape[-1])
    P2 = Phi @ Phi
    for t, wt in zip(tau, w * tau):
        yield t, wt, np.linalg.inv(eye - (t * t) * P2), np.linalg.inv(eye + t * Phi)


class Spectral(NamedTuple):
    """λ₀, λ₁, λ₂ of every quantity (…, n_q)."""

    l0: np.ndarray
    l1: np.ndarray
    l2: np.ndarray


def _lagged(N, Phi, Sigma, a, b, Bn, Sn):
    """a Φ N Σ aᵀ + a N B_n Σ_n bᵀ per quantity (a, b, B_n may be complex: the complex step
    at fixed Φ, N and Σ_u)."""
    aT = _T(a)
    return (np.sum(a * _T(Phi @ N @ Sigma @ aT), -1)
            + np.sum(a * _T(N @ (Bn * Sn) @ _T(b)), -1))


def spectral(cl: ClosedLoop, Sigma: np.ndarray, var, series: Series,
             a=None, b=None, Bn=None) -> Spectral:
    """λ₀ = ``var``, λ₁, λ₂ (module docstring); ``a``, ``b``, ``B_n`` in place of the closed
    loop's where given (complex: along a complex step)."""
    a = np.real(cl.a) if a is None else a
    b = np.real(cl.b) if b is None else b
    Bn = np.real(cl.Bn) if Bn is None else Bn
    dt = cl.dt
    odd = _lagged(series.No, series.Phi, Sigma, a, b, Bn, cl.Sn)
    alt = -_lagged(series.Na, series.Phi, Sigma, a, b, Bn, cl.Sn)
    return Spectral(var, math.pi / (2 * dt) * var - 4.0 / (math.pi * dt) * odd,
                    math.pi**2 / (3 * dt**2) * var + 4.0 / dt**2 * alt)


def weights(cl: ClosedLoop, Sigma: np.ndarray, series: Series, c1: np.ndarray,
            c2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∂/∂Σ_u (symmetric) and ∂/∂Φ (at fixed Σ_u, a, b) of Σ_q c1_q λ₁_q + c2_q λ₂_q,
    leaving out their R[0] = σ² parts (those go with σ²'s own weight).

    Both sums are J(N) = tr(Φ N Σ_u C) + tr(N E) with C = Σ_q c_q a_qᵀ a_q and
    E = B_n Σ_n Σ_q c_q b_qᵀ a_q, so ∂J/∂Σ_u = (C Φ N)ᵀ and ∂J/∂Φ = (N Σ_u C)ᵀ + the part
    through N: with Y = Σ_u C Φ + E, dN_o = Σ w τ² M (dΦ Φ + Φ dΦ) M gives
    Σ w τ² (Φ K + K Φ)ᵀ, and dN_a = -Σ w τ M dΦ M gives -Σ w τ Kᵀ, K = M Y M."""
    dt = cl.dt
    a, b, Bn = np.real(cl.a), np.real(cl.b), np.real(cl.Bn)
    Phi = series.Phi
    W = np.zeros_like(Sigma)
    G = np.zeros_like(Phi)
    Ys = []
    for c, N in ((-4.0 / (math.pi * dt) * c1, series.No), (4.0 / dt**2 * c2, -series.Na)):
        # the alternating sum enters λ₂ as -J(N_a): its weight's sign is carried by -N_a
        C = _T(a * c[..., None]) @ a
        E = (Bn * cl.Sn) @ _T(b * c[..., None]) @ a
        W = W + _T(C @ Phi @ N)
        P = Sigma @ C
        G = G + _T(N @ P)
        Ys.append(P @ Phi + E)
    Ko, Ka = np.zeros_like(Phi), np.zeros_like(Phi)
    for t, wt, Mo, Ma in _resolvents(Phi, series.step):
        Ko += (wt * t * t) * (Mo @ Ys[0] @ Mo)
        Ka += (wt * t) * (Ma @ Ys[1] @ Ma)
    G = G + _T(Phi @ Ko + Ko @ Phi) + _T(Ka)      # -N_a's -dN_a: +Σ w τ M dΦ M
    return 0.5 * (W + _T(W)), G


class LogPf(NamedTuple):
    """ln P (or a share's), its partials in σ², σ̇², λ₁, λ₂, and ln ν_VM per quantity."""

    log_pf: np.ndarray
    d_var: np.ndarray
    d_rate: np.ndarray
    d_l1: np.ndarray
    d_l2: np.ndarray
    log_nu: np.ndarray


def _log_pf(var, var_rate, l1, l2, thresholds, T, share):
    """ln P or ln P_S (module docstring) and ln ν_VM, elementwise analytic in the inputs
    (…, n_q); quantities with σ = 0 or σ̇ = 0 take no part."""
    live = (np.real(var) > 0) & (np.real(var_rate) > 0)
    var = np.where(live, var, 1.0)
    var_rate = np.where(live, var_rate, 1.0)
    r2 = thresholds**2 / var
    r = np.sqrt(r2)
    log_nu = 0.5 * np.log(var_rate / var) - math.log(math.pi) - 0.5 * r2
    d2 = 1.0 - l1 * l1 / (var * np.where(live, l2, 1.0))
    d2 = np.where(np.real(d2) > _DELTA2_FLOOR, d2, _DELTA2_FLOOR)
    clump = -np.expm1(-math.sqrt(math.pi / 2) * d2**0.6 * r) / -np.expm1(-0.5 * r2)
    log_vm = log_nu + np.log(clump)
    # -ln(1 - P₀) with P₀ = erfc(r/√2), in logs: ln P₀ + ln(-ln(1-P₀)/P₀)
    log_p0 = np.log(erfcx(r / math.sqrt(2))) - 0.5 * r2
    p0 = np.exp(log_p0)
    small = np.real(p0) < 1e-8
    ratio = np.where(small, 1.0 + 0.5 * p0, -np.log1p(-np.where(small, 0.5, p0))
                     / np.where(small, 0.5, p0))
    terms = np.stack([log_vm + math.log(T), log_p0 + np.log(ratio)])    # (2, …, n_q)
    terms = np.where(live, terms, -np.inf)
    per_q = _logaddexp(terms[0], terms[1])                       # ln y_q
    ly = _logsumexp(per_q, -1)                                   # ln y, y = Σ y_q
    y = np.exp(ly)
    logp = np.where(np.real(y) < 1e-8, ly - 0.5 * y, np.log(-np.expm1(-y)))
    if share is not None:
        S = share & live
        logp = logp + _logsumexp(np.where(S, per_q, -np.inf), -1) - ly
    return logp, np.where(live, log_vm, -np.inf)


def _logaddexp(x, y):
    top = np.maximum(np.real(x), np.real(y))
    top = np.where(np.isfinite(top), top, 0.0)
    return top + np.log(np.exp(x - top) + np.exp(y - top))


def _logsumexp(x, axis):
    top = np.max(np.real(x), axis)
    top = np.where(np.isfinite(top), top, 0.0)
    return top + np.log(np.sum(np.exp(x - np.expand_dims(top, axis)), axis))


def log_pf(var, var_rate, l1, l2, thresholds, T: float, share=None) -> LogPf:
    """ln P(F|θ) by Vanmarcke's correction, or with ``share`` (quantity indices, or a
    boolean mask per row) the log of that group's share P Σ_S y_q / Σ y_q (y_q a mode's
    term of -ln(1 - P)), with the partials; inputs (…, n_q) real."""
    var, var_rate, l1, l2 = (np.real(np.asarray(x, dtype=float)) for x in (var, var_rate, l1, l2))
    nq = var.shape[-1]
    if share is not None and not (isinstance(share, np.ndarray) and share.dtype == bool):
        mask = np.zeros(nq, bool)
        mask[list(share)] = True
        share = mask
    base = np.stack([var, var_rate, l1, l2])                       # (4, …, n_q)
    # one complex step per (input, quantity): (4, n_q, 4, …, n_q)
    eye = np.eye(nq)
    steps = base[None, None].astype(complex) + 0j
    steps = np.broadcast_to(steps, (4, nq) + base.shape).copy()
    for k in range(4):
        steps[k, :, k] += 1j * _H * eye.reshape((nq,) + (1,) * (base.ndim - 2) + (nq,))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lp, lv = _log_pf(steps[:, :, 0], steps[:, :, 1], steps[:, :, 2], steps[:, :, 3],
                         thresholds, T, share)
    value = np.real(lp[0, 0])
    grad = np.imag(lp) / _H                                        # (4, n_q, …)
    grad = np.moveaxis(grad, 1, -1)                                # (4, …, n_q)
    finite = np.isfinite(value)
    grad = np.where(np.asarray(finite)[..., None], grad, 0.0)
    return LogPf(value, grad[0], grad[1], grad[2], grad[3], np.real(lv[0, 0]))
