"""Stability over the prior's support, as a penalty of the design objective (issue 41).

Eq. (28) sees P(F|θ) near its design point only, and the sampling route counts an
unstable draw as P(F|θ) = 1 with no gradient back. So the designer also watches the
closed loop at fixed points of the prior (or posterior) support: each parameter alone at
±:data:`AXIS` standard deviations, and :data:`POINTS` draws of a seed stream of its own.
At each point j the slowest decay rate of the loop is s_j = -ln ρ(Φ_j)/Δt (1/s, ρ the
spectral radius), and the objective gains

    W Σ_j z_j²,   z_j = max(0, (s_min - s_j)/s_min),   s_min = :data:`DECAY_MIN`

(z² beyond z = 1 taken as 2z - 1), which is zero while every point decays faster than
s_min (C1-C4 of Example 1: their slowest points decay at 0.37-0.43 /s) and grows as a
loop nears instability.
Its gradient in the gains is exact: dρ = Re(μ̄/|μ| · (V⁻¹ dΦ V)_kk) at the eigenvalue μ_k
of largest modulus, dΦ along a complex step in each gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.reliability.adjoint import _H
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.discrete import close_loop, zoh

AXIS = 4.0          # standard deviations of each parameter's own extreme points
POINTS = 64         # draws of the support (the sampling check's 4000 judge it)
DECAY_MIN = 0.01    # 1/s: a slowest mode decaying slower than e^{-t/100 s} is penalised
WEIGHT = 1.0        # of the penalty, against J = ln(-ln(1 - P)): a point at s = 0 costs
                    # what an e-fold of the expected crossings does


@dataclass(frozen=True)
class Support:
    """The support's verdict on some gains: how many points, the slowest decay rate
    among them (1/s; negative: unstable there) and how many are unstable."""

    points: int
    slowest_decay: float
    unstable: int

    def to_dict(self) -> dict:
        return {"points": self.points, "slowest_decay": self.slowest_decay,
                "unstable": self.unstable}


class SupportStability:
    """The penalty (module docstring) of one controller layout over fixed θ points:
    ``density`` (a PriorSet or FittedGaussian) gives the axis points and ``points`` draws
    of ``rng``; or, where ``draws`` are given (the sampling route's, or a posterior's),
    those draws are the points."""

    def __init__(self, cond: ConditionalModel, density, rng: np.random.Generator,
                 draws: np.ndarray | None = None, points: int = POINTS):
        if draws is not None:
            self.thetas = np.atleast_2d(np.asarray(draws, dtype=float))
        else:
            n = len(density)
            axis = np.concatenate([AXIS * np.eye(n), -AXIS * np.eye(n)])
            self.thetas = np.concatenate([density.from_standard(axis),
                                          density.sample(points, rng)])
        self.cond = cond
        problem = cond.problem
        self._plant = cond.family.at(self.thetas)         # the gains do not move them
        self._disc = zoh(self._plant, problem.dt)

    def _loops(self, gains):
        return close_loop(self.cond.problem, self._plant, self._disc, self.cond.layout,
                          gains, self.cond.quantities)

    def decay(self, gains) -> np.ndarray:
        """s_j = -ln ρ(Φ_j)/Δt at every point (1/s)."""
        mu = np.linalg.eigvals(self._loops(np.asarray(gains, dtype=float)).Phi)
        return -np.log(np.max(np.abs(mu), -1)) / self.cond.problem.dt

    def verdict(self, gains) -> Support:
        s = self.decay(gains)
        return Support(len(s), float(s.min()), int(np.sum(s <= 0)))

    def penalty(self, gains) -> tuple[float, np.ndarray]:
        """The penalty and its gradient in the gains."""
        gains = np.asarray(gains, dtype=float)
        Phi = self._loops(gains).Phi
        dt = self.cond.problem.dt
        s = -np.log(np.max(np.abs(np.linalg.eigvals(Phi)), -1)) / dt
        short = np.maximum(0.0, (DECAY_MIN - s) / DECAY_MIN)
        grad = np.zeros(len(gains))
        if not short.any():
            return 0.0, grad
        live = np.flatnonzero(short > 0)          # the eigenvectors of these points only
        mu, V = np.linalg.eig(Phi[live])
        k = np.argmax(np.abs(mu), -1)
        top = mu[np.arange(len(live)), k]
        Vl = np.linalg.inv(V)                                      # rows: left eigvecs
        w = Vl[np.arange(len(live)), k]                            # (P, n)
        v = V[np.arange(len(live)), :, k]                          # (P, n)
        phase = np.conj(top) / np.abs(top)
        for j in range(len(gains)):
            gc = gains.astype(complex)
            gc[j] += 1j * _H
            dPhi = np.imag(self._loops(gc).Phi[live]) / _H
            dmu = np.einsum("pa,pab,pb->p", w, dPhi, v)
            drho = np.real(phase * dmu)
            ds = -drho / (np.abs(top) * dt)
            grad[j] = WEIGHT * np.sum(_huber_slope(short[live]) * (-ds / DECAY_MIN))
        return float(WEIGHT * np.sum(_huber(short))), grad


def _huber(z):
    """z² up to 1, then 2z - 1: a loop far from stable is pushed back, not thrown out."""
    return np.where(z <= 1.0, z * z, 2.0 * z - 1.0)


def _huber_slope(z):
    return np.where(z <= 1.0, 2.0 * z, 2.0)
