"""Discrete-time and output-history augmented systems, eqs. (10)-(19).

ZOH of eq. (8) by one matrix exponential of the block matrix [[A, B, B_c], [0, 0, 0]]Δt,
which needs no A⁻¹ (eq. 10 as printed fails for singular A). The controller of eq. (12),
u[k] = Σ_p G_p z[k-p], is closed around the augmented state
U[k] = [v[k], z[k-1], ..., z[k-N_p]] (eq. 14), giving U[k+1] = Φ U[k] + B̄_u f̄[k] with
Φ = Ā_u + B̄_uc (eqs. 15-19).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from scipy.linalg import expm

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.plant import Plant
from rbrc_cosim.model.problem import Problem


@dataclass
class Discrete:
    """Ā, B̄, B̄_c of eq. (10)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Bcd: np.ndarray
    dt: float


def _block(A: np.ndarray, Bs: tuple[np.ndarray, ...], dt: float) -> np.ndarray:
    """[[A, B_1, B_2, …], [0, 0, 0, …]]Δt, batched over leading axes."""
    n = A.shape[-1]
    m = n + sum(B.shape[-1] for B in Bs)
    blk = np.zeros(A.shape[:-2] + (m, m), dtype=np.result_type(A, *Bs))
    blk[..., :n, :n] = A
    k = n
    for B in Bs:
        blk[..., :n, k:k + B.shape[-1]] = B
        k += B.shape[-1]
    return blk * dt


def _split(E: np.ndarray, n: int, widths: list[int]) -> tuple[np.ndarray, list[np.ndarray]]:
    bounds = np.cumsum([n] + widths)
    return E[..., :n, :n], [E[..., :n, a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def hold(A: np.ndarray, Bs: tuple[np.ndarray, ...], dt: float):
    """The exact discretisation of ẋ = A x + Σ B_i u_i with every u_i held over Δt
    (eq. 10): (e^{AΔt}, [Γ_1, Γ_2, …]), Γ_i = ∫₀^Δt e^{As} ds B_i, from one exponential of
    the block matrix (no A⁻¹, so a singular A is no problem)."""
    return _split(expm(_block(A, Bs, dt)), A.shape[-1], [B.shape[-1] for B in Bs])


def _plant_discrete(E: np.ndarray, plant: Plant, dt: float) -> Discrete:
    Ad, (Bd, Bcd) = _split(E, plant.n, [plant.B.shape[-1], plant.Bc.shape[-1]])
    return Discrete(Ad, Bd, Bcd, dt)


def zoh(plant: Plant, dt: float) -> Discrete:
    """Eq. (10): w and u held over each interval."""
    return _plant_discrete(expm(_block(plant.A, (plant.B, plant.Bc), dt)), plant, dt)


COND_MAX = 1e6   # eigenvector conditioning above which zoh_complex_step uses complex expm


def zoh_complex_step(plant: Plant, dt: float) -> Discrete:
    """:func:`zoh` of complex-step plants: along the last batch axis one real plant X plus
    i times small perturbations E_j (θ + ih e_j). The same to rounding as the complex
    exponential, e^{X + iE} = e^X + i L(X, E) + O(|E|²), but from one eigendecomposition
    X = VΛV⁻¹ per real plant instead of one exponential per direction: the Fréchet
    derivative is L(X, E) = V ((V⁻¹EV) ∘ D) V⁻¹ with D_ij = (e^λi - e^λj)/(λi - λj)
    (e^λi where they meet), written e^λj expm1(λi - λj)/(λi - λj) to keep close
    eigenvalues accurate. Where V is ill-conditioned (cond₁ > COND_MAX: near-defective),
    the complex exponential is used."""
    blk = _block(plant.A, (plant.B, plant.Bc), dt)
    X, E = np.real(blk[..., 0, :, :]), np.imag(blk)
    lam, V = np.linalg.eig(X)
    try:
        Vi = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return zoh(plant, dt)
    norm1 = lambda M: np.abs(M).sum(-2).max(-1)  # noqa: E731
    if not np.all(norm1(V) * norm1(Vi) < COND_MAX):
        return zoh(plant, dt)
    z = lam[..., :, None] - lam[..., None, :]
    tiny = np.abs(z) < 1e-8
    phi = np.where(tiny, 1.0 + 0.5 * z, np.expm1(z) / np.where(tiny, 1.0, z))
    D = np.exp(lam)[..., None, :] * phi
    Vb, Vib = V[..., None, :, :], Vi[..., None, :, :]
    L = np.real(Vb @ ((Vib @ E @ Vb) * D[..., None, :, :]) @ Vib)
    return _plant_discrete(expm(X)[..., None, :, :] + 1j * L, plant, dt)


@dataclass(frozen=True)
class Layout:
    """Which entries of G_0..G_Np are free (eq. 12); the rest are fixed at zero.

    Each G_p is n_u × n_o: a row per actuator of the problem (``outputs``, the order of u),
    a column per sensor. The controller commands ``actuators`` (rows of u not among them
    stay zero) and, in each of its free lags, the entries of ``pattern`` (its actuators ×
    sensors; None: all). Free gains are ordered lag-major, then actuator, then sensor: with
    one actuator, one gain per sensor for each free lag.
    """

    sensors: tuple[str, ...]
    lags: tuple[int, ...]
    actuators: tuple[str, ...] = ("amd",)
    outputs: tuple[str, ...] = ("amd",)
    pattern: tuple[tuple[int, ...], ...] | None = None

    @classmethod
    def none(cls) -> "Layout":
        """No feedback: no sensor read, no free gain (a bare or passive structure)."""
        return cls((), ())

    @classmethod
    def of(cls, problem: Problem, name: str) -> "Layout":
        """The layout of the problem's controller configuration ``name``."""
        from rbrc_cosim.model.problem import free_pattern
        c = problem.controller_config(name)
        pattern = tuple(tuple(r) for r in free_pattern(problem, name))
        full = all(all(r) for r in pattern)
        return cls(tuple(c.sensors), tuple(c.lags), tuple(problem.commanded(name)),
                   tuple(problem.actuator_names), None if full else pattern)

    @property
    def n_p(self) -> int:
        return max(self.lags) if self.lags else 0

    @property
    def n_o(self) -> int:
        return len(self.sensors)

    @property
    def n_u(self) -> int:
        return len(self.outputs)

    def free_entries(self) -> list[tuple[int, int]]:
        """(row of u, sensor) of each free entry of a free lag's G_p, in gain order."""
        return list(self._entries)

    @cached_property
    def _entries(self) -> tuple[tuple[int, int], ...]:
        rows = [self.outputs.index(a) for a in self.actuators]
        return tuple((u, i) for r, u in enumerate(rows) for i in range(self.n_o)
                     if self.pattern is None or self.pattern[r][i])

    @cached_property
    def _gain_index(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lag, row of u, sensor) of every free gain, in gain order: G's entries."""
        idx = np.array([(p, u, i) for p in self.lags for u, i in self._entries],
                       dtype=int).reshape(-1, 3)
        return idx[:, 0], idx[:, 1], idx[:, 2]

    @property
    def n_free(self) -> int:
        return len(self._entries) * len(self.lags)

    def gain_matrices(self, gains) -> np.ndarray:
        """G with shape (N_p+1, N_u, N_o); fixed entries are zero."""
        gains = np.asarray(gains)
        if gains.shape != (self.n_free,):
            raise ProblemError(f"expected {self.n_free} gains "
                               f"({len(self.lags)} lags × {len(self.free_entries())} free "
                               f"entries of actuators × sensors), got {gains.size}")
        G = np.zeros((self.n_p + 1, self.n_u, self.n_o), dtype=np.result_type(gains, float))
        G[self._gain_index] = gains
        return G

    def gain_directions(self, L0: np.ndarray, n: int):
        """dK_U/dg_j (…, n_free, n_u, nU) and dK_n/dg_j (n_free, n_u, n_o) for every free
        gain g_j, where u = K_U U + K_n n; L0's leading batch axes (several θ) lead dK_U's."""
        nU = n + self.n_p * self.n_o
        dKU = np.zeros(L0.shape[:-2] + (self.n_free, self.n_u, nU), dtype=L0.dtype)
        dKn = np.zeros((self.n_free, self.n_u, self.n_o))
        j = 0
        for p in self.lags:
            for u, i in self.free_entries():
                if p == 0:
                    dKU[..., j, u, :n] = L0[..., i, :]
                    dKn[j, u, i] = 1.0
                else:
                    dKU[..., j, u, n + (p - 1) * self.n_o + i] = 1.0
                j += 1
        return dKU, dKn

    def labels(self) -> list[str]:
        """G_p(sensor), or G_p(actuator, sensor) when the problem has several actuators."""
        if self.n_u == 1:
            return [f"G_{p}({self.sensors[i]})" for p in self.lags
                    for _, i in self.free_entries()]
        return [f"G_{p}({self.outputs[u]}, {self.sensors[i]})" for p in self.lags
                for u, i in self.free_entries()]

    dynamic = False

    @property
    def feeds_back(self) -> bool:
        return self.n_free > 0

    @property
    def n_state(self) -> int:
        """The controller's state: the readings' history z[k-1] … z[k-N_p] (eq. 14)."""
        return self.n_p * self.n_o

    def feedback(self, L0: np.ndarray, gains, dtype):
        """The law of eq. (12) on U[k] = [v[k], z[k-1], …, z[k-N_p]] (eq. 14):
        (K_U, K_n, S, S_n) with u[k] = K_U U[k] + K_n n[k] and the history's update
        x_c[k+1] = S U[k] + S_n n[k] (the rows of eqs. 15-19 below the plant's)."""
        G = self.gain_matrices(gains)
        n, no, npl = L0.shape[-1], self.n_o, self.n_p
        nc = npl * no
        dtype = np.result_type(dtype, G)
        S = np.zeros(L0.shape[:-2] + (nc, n + nc), dtype)
        if npl:          # z[k] = L₀ v[k] into the first slot, z[k-p] into slot p + 1
            S[..., :no, :n] = L0
            S[..., no:, n:n + nc - no] = np.eye(nc - no)
        Sn = np.zeros((nc, no))
        Sn[:no] = np.eye(no)[:nc]
        return feedback_gain(G, L0, dtype), G[0], S, Sn


def controller_law(problem: Problem, name: str):
    """The law of the problem's controller configuration ``name``: a :class:`Layout` of
    free gains (eq. 12), or a fixed :class:`~rbrc_cosim.reliability.dynamic.StateSpaceLaw`."""
    c = problem.controller_config(name)
    if c.kind == "state-space":
        from rbrc_cosim.reliability.dynamic import StateSpaceLaw
        return StateSpaceLaw.of(problem, name)
    return Layout.of(problem, name)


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
    # for the analytic gain gradient
    L0: np.ndarray | None = None
    Bce: np.ndarray | None = None   # [B̄_c; 0]: u enters U[k+1] through it
    D: np.ndarray | None = None     # q = P v + D u, (n_q, n_u)
    PBc: np.ndarray | None = None   # q̇ = P A v + PBc u (0 where diff), (n_q, n_u)

    _BATCHED = ("Phi", "Q", "Bn", "a", "b", "ar", "br", "L0", "Bce", "D", "PBc")

    def as_batch(self) -> "ClosedLoop":
        """This closed loop as a batch of one (a leading axis of length 1)."""
        return replace(self, **{k: getattr(self, k)[None] for k in self._BATCHED
                                if getattr(self, k) is not None})

    def row(self, r) -> "ClosedLoop":
        """Entry r of a closed loop assembled for several θ at once (leading batch axis), or
        the entries of an index array r (still batched; this loop itself where r is every
        row in order, the usual case of a stable batch)."""
        if every_row(r, len(self.Phi)):
            return self
        return replace(self, **{k: getattr(self, k)[r] for k in self._BATCHED
                                if getattr(self, k) is not None})


def transposed(X: np.ndarray) -> np.ndarray:
    """X transposed in its last two axes (a stack of matrices each transposed)."""
    return X.swapaxes(-1, -2)


def every_row(idx, n: int) -> bool:
    """Whether the index array ``idx`` picks all n rows of a stack in order (picking them
    would only copy it)."""
    return (not np.isscalar(idx) and len(idx) == n
            and bool(np.array_equal(idx, np.arange(n))))


def feedback_gain(G: np.ndarray, L0: np.ndarray, dtype=None) -> np.ndarray:
    """K_U of eq. (12) closed around U[k] = [v[k], z[k-1], …, z[k-N_p]] (eq. 14):
    u[k] = K_U U[k] + G_0 n[k], with z[k] = L₀ v[k] + n[k]. ``G`` is (N_p + 1, N_u, N_o),
    ``L0`` (…, N_o, n) with any leading batch axes."""
    npl, nu, no, n = G.shape[0] - 1, G.shape[1], G.shape[-1], L0.shape[-1]
    KU = np.zeros(L0.shape[:-2] + (nu, n + npl * no), dtype or np.result_type(G, L0))
    KU[..., :n] = G[0] @ L0
    for p in range(1, npl + 1):
        KU[..., n + (p - 1) * no:n + p * no] = G[p]
    return KU


def noise_variances(problem: Problem, layout: Layout) -> np.ndarray:
    return np.array([problem.sensor(s).noise_std ** 2 for s in layout.sensors])


def close_loop(problem: Problem, plant: Plant, disc: Discrete, layout: Layout, gains,
               quantities: list[str] | None = None) -> ClosedLoop:
    """Assemble Φ, the excitation/noise covariance and the quantity rows (eqs. 15-21).

    The plant and discrete matrices may carry leading batch dimensions (several θ at
    once, as the complex-step gradient uses); the gains may not.
    """
    n, no = plant.n, layout.n_o
    batch = disc.Ad.shape[:-2]
    T = transposed
    for s in layout.sensors:
        if plant.rows[s][1].any():
            raise ProblemError(f"sensor '{s}' measures a quantity that depends directly on the "
                               "current command u (an acceleration with an ideal actuator, or a "
                               "displacement under a reduction's static correction); "
                               "give it a `cutoff` (low-pass filter) or use a hydraulic actuator")
    L0 = (np.concatenate([plant.rows[s][0] for s in layout.sensors], -2) if no
          else np.zeros(batch + (0, n)))
    KU, Kn, S, Sn_rows = layout.feedback(L0, gains,
                                         np.result_type(disc.Ad, disc.Bd, disc.Bcd, L0))
    nu = plant.Bc.shape[-1]
    if KU.shape[-2] != nu:
        if layout.feeds_back:
            raise ProblemError(f"the controller commands {KU.shape[-2]} actuator(s); the "
                               f"plant has {nu}")
        KU = np.zeros(KU.shape[:-2] + (nu, KU.shape[-1]), KU.dtype)   # no feedback
        Kn = np.zeros((nu, Kn.shape[-1]))
    dtype = np.result_type(disc.Ad, disc.Bcd, KU, S)
    nU = KU.shape[-1]               # u[k] = K_U U[k] + K_n n[k], U = [v; x_c] (eqs. 14-19)
    Phi = np.zeros(batch + (nU, nU), dtype)
    Phi[..., :n, :] = disc.Bcd @ KU
    Phi[..., :n, :n] += disc.Ad
    Phi[..., n:, :] = S
    Bn = np.zeros(batch + (nU, no), dtype)
    Bn[..., :n, :] = disc.Bcd @ Kn
    Bn[..., n:, :] = Sn_rows
    Bw = np.zeros(batch + (nU, disc.Bd.shape[-1]), dtype)
    Bw[..., :n, :] = disc.Bd
    Sn = noise_variances(problem, layout)
    Sw = 2 * np.pi / disc.dt  # Σ_w of eq. (10), unit spectral intensity
    Q = Sw * (Bw @ T(Bw)) + (Bn * Sn) @ T(Bn)

    names = quantities if quantities is not None else [
        q.name for q in problem.quantities if q.name in plant.rows]
    if not names:
        raise ProblemError(f"problem '{problem.name}' has no [[quantities]]: a failure "
                           "probability needs at least one performance quantity with a "
                           "threshold (a problem without them serves to identify)")
    P = np.concatenate([plant.rows[k][0] for k in names], -2)     # q = P v + D u
    D = np.concatenate([plant.rows[k][1] for k in names], -2)      # (…, n_q, n_u)
    PB = np.abs(P @ plant.B).reshape(-1, len(names), plant.B.shape[-1])
    scale = 1 + np.abs(P).reshape(-1, len(names), n).sum(-1, keepdims=True)
    diff = ((D != 0).reshape(-1, len(names), D.shape[-1]).any((0, 2))
            | (PB > 1e-12 * scale).any((0, 2)))
    a = np.zeros(batch + (len(names), nU), dtype=np.result_type(dtype, P))
    a[..., :n] = P
    a += D @ KU
    b = D @ Kn
    PBc = np.where(diff[:, None], 0.0, P @ plant.Bc)   # exact rate: q̇ = P(A v + B_c u)
    ar = np.zeros_like(a)
    ar[..., :n] = np.where(diff[:, None], 0.0, P @ plant.A)
    ar += PBc @ KU
    br = PBc @ Kn
    Bce = np.zeros(batch + (nU, nu), dtype)
    Bce[..., :n, :] = disc.Bcd
    return ClosedLoop(Phi, Q, Bn, Sn, a, b, ar, br, diff, disc.dt, names, L0, Bce, D, PBc)
