"""Discrete-time and output-history augmented systems, eqs. (10)-(19).

ZOH of eq. (8) by one matrix exponential of the block matrix [[A, B, B_c], [0, 0, 0]]Δt,
which needs no A⁻¹ (eq. 10 as printed fails for singular A). The controller of eq. (12),
u[k] = Σ_p G_p z[k-p], is closed around the augmented state
U[k] = [v[k], z[k-1], ..., z[k-N_p]] (eq. 14), giving U[k+1] = Φ U[k] + B̄_u f̄[k] with
Φ = Ā_u + B̄_uc (eqs. 15-19).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .errors import ProblemError
from .models import Plant
from .problem import Controller, Problem


@dataclass
class Discrete:
    """Ā, B̄, B̄_c of eq. (10)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Bcd: np.ndarray
    dt: float


def zoh(plant: Plant, dt: float) -> Discrete:
    """Eq. (10): w and u held over each interval."""
    n, nw, nu = plant.n, plant.B.shape[1], plant.Bc.shape[1]
    blk = np.zeros((n + nw + nu, n + nw + nu), dtype=np.result_type(plant.A, plant.B, plant.Bc))
    blk[:n, :n] = plant.A
    blk[:n, n:n + nw] = plant.B
    blk[:n, n + nw:] = plant.Bc
    E = expm(blk * dt)
    return Discrete(E[:n, :n], E[:n, n:n + nw], E[:n, n + nw:], dt)


@dataclass(frozen=True)
class Layout:
    """Which entries of G_0..G_Np are free (eq. 12); the rest are fixed at zero.

    Free gains are ordered lag-major: for each free lag p, one gain per sensor.
    """

    sensors: tuple[str, ...]
    lags: tuple[int, ...]

    @classmethod
    def from_controller(cls, c: Controller) -> "Layout":
        return cls(tuple(c.sensors), tuple(c.lags))

    @property
    def n_p(self) -> int:
        return max(self.lags) if self.lags else 0

    @property
    def n_o(self) -> int:
        return len(self.sensors)

    @property
    def n_free(self) -> int:
        return len(self.sensors) * len(self.lags)

    def gain_matrices(self, gains) -> np.ndarray:
        """G with shape (N_p+1, N_u=1, N_o); fixed entries are zero."""
        gains = np.asarray(gains)
        if gains.shape != (self.n_free,):
            raise ProblemError(f"expected {self.n_free} gains "
                               f"({len(self.lags)} lags × {self.n_o} sensors), got {gains.size}")
        G = np.zeros((self.n_p + 1, 1, self.n_o), dtype=np.result_type(gains, float))
        for j, p in enumerate(self.lags):
            G[p, 0, :] = gains[j * self.n_o:(j + 1) * self.n_o]
        return G

    def labels(self) -> list[str]:
        return [f"G_{p}({s})" for p in self.lags for s in self.sensors]


@dataclass
class ClosedLoop:
    """Eqs. (15)-(21) for one θ and one set of gains.

    Performance quantity i is q_i = a_i U + b_i n (eq. 21); its rate is q̇_i = ar_i U + br_i n
    where the continuous model gives it exactly (q = P v with P B = 0: q̇ = P(A v + B_c u)),
    otherwise (``diff[i]``) the one-step difference (q[k+1] - q[k]) / Δt of the discrete
    process is used.
    """

    Phi: np.ndarray     # Ā_u + B̄_uc
    Q: np.ndarray       # B̄_u Σ_f B̄_uᵀ
    Bn: np.ndarray      # the noise columns of B̄_u
    Sn: np.ndarray      # Σ_n (diagonal entries)
    a: np.ndarray
    b: np.ndarray
    ar: np.ndarray
    br: np.ndarray
    diff: np.ndarray
    dt: float
    names: list[str]


def noise_variances(problem: Problem, layout: Layout) -> np.ndarray:
    return np.array([problem.sensor(s).noise_std ** 2 for s in layout.sensors])


def close_loop(problem: Problem, plant: Plant, disc: Discrete, layout: Layout, gains,
               quantities: list[str] | None = None) -> ClosedLoop:
    """Assemble Φ, the excitation/noise covariance and the quantity rows (eqs. 15-21)."""
    G = layout.gain_matrices(gains)
    n, no, npl = plant.n, layout.n_o, layout.n_p
    nU = n + npl * no
    rows = [plant.rows[s] for s in layout.sensors]
    L0 = np.zeros((no, n), dtype=np.result_type(float, *[P for P, _ in rows]))
    for i, s in enumerate(layout.sensors):
        P, D = plant.rows[s]
        if np.any(D != 0):
            raise ProblemError(f"sensor '{s}' measures a quantity that depends directly on the "
                               "current command u (an acceleration with an ideal actuator); "
                               "give it a `cutoff` (low-pass filter) or use a hydraulic actuator")
        L0[i] = P[0]
    dtype = np.result_type(disc.Ad, disc.Bd, disc.Bcd, G, L0)
    # u[k] = K_U U[k] + K_n n[k]
    KU = np.zeros((1, nU), dtype)
    KU[:, :n] = G[0] @ L0
    for p in range(1, npl + 1):
        KU[:, n + (p - 1) * no:n + p * no] = G[p]
    Kn = G[0]
    Phi = np.zeros((nU, nU), dtype)
    Phi[:n, :n] = disc.Ad
    Phi[:n] += disc.Bcd @ KU
    if npl:
        Phi[n:n + no, :n] = L0
        Phi[n + no:, n:nU - no] = np.eye((npl - 1) * no)
    Bw = np.zeros((nU, disc.Bd.shape[1]), dtype)
    Bw[:n] = disc.Bd
    Bn = np.zeros((nU, no), dtype)
    Bn[:n] = disc.Bcd @ Kn
    if npl:
        Bn[n:n + no] = np.eye(no)
    Sn = noise_variances(problem, layout)
    Sw = 2 * np.pi / disc.dt  # Σ_w of eq. (10), unit spectral intensity
    Q = Sw * (Bw @ Bw.T) + (Bn * Sn) @ Bn.T

    names = quantities if quantities is not None else [
        q.name for q in problem.quantities if q.name in plant.rows]
    P = np.vstack([plant.rows[k][0] for k in names])          # q = P v + D u
    D = np.array([plant.rows[k][1][0, 0] for k in names])
    PB = P @ plant.B
    diff = (D != 0) | np.any(np.abs(PB) > 1e-12 * (1 + np.abs(P).sum(1, keepdims=True)), 1)
    a = np.zeros((len(names), nU), dtype=np.result_type(dtype, P))
    a[:, :n] = P
    a += D[:, None] * KU
    b = D[:, None] * Kn
    PBc = np.where(diff, 0.0, (P @ plant.Bc)[:, 0])   # exact rate: q̇ = P(A v + B_c u)
    ar = np.zeros_like(a)
    ar[:, :n] = np.where(diff[:, None], 0.0, P @ plant.A)
    ar += PBc[:, None] * KU
    br = PBc[:, None] * Kn
    return ClosedLoop(Phi, Q, Bn, Sn, a, b, ar, br, diff, disc.dt, names)
