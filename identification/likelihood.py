"""Likelihoods p(D|θ) of recorded data, vectorised over a batch of θ (emcee's walkers).

- :class:`MeasuredExcitation`: the excitation and the command were measured. The model's
  predicted outputs L₀v[k] (eq. 11) come from the discrete model (eq. 10) driven by them;
  the prediction errors are Gaussian and independent, with one variance per channel
  marginalised analytically under p(σ²) ∝ 1/σ²:  ln p(D|θ) = -(K/2) Σ_i ln S_i(θ) + const,
  S_i the sum of squared errors of channel i.
- :class:`Ambient`: the excitation was not measured; it is the problem's stochastic model.
  The likelihood is the product of the innovations' densities of the Kalman filter of the
  same discrete model (measurement noise from the problem's sensors), started from the
  record's initial state: at rest (a co-simulated record: x[0] = 0 known, P₀ = 0) or in
  stationary motion (an ambient record: P₀ the state's stationary covariance). The
  time-varying filter is stepped until its C P_k Cᵀ is the steady state's; the
  steady-state filter, in C, takes over from there. Started from the steady-state
  covariance instead, as it was until 2026-12-18, the filter took a stationary record's
  first innovations for huge surprises, and its estimates lay several posterior sd off
  (``bench/ambient_start.py``); on a record at rest the difference is small.
"""

from __future__ import annotations

import ctypes
import functools

import numpy as np
from scipy import fft as sp_fft

from rbrc_cosim.fmu.kernels import compiled_library
from rbrc_cosim.model.family import PlantFamily
from rbrc_cosim.model.problem import Problem, WhiteNoise
from rbrc_cosim.reliability.discrete import zoh

from .data import Data
from .error_models import ErrorModel, ar_log_likelihood, band_log_likelihood


CFLAGS = ("-std=c99", "-O3", "-shared", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off")


TRANSIENT_TOL = 1e-6     # the filter's start is stepped until C P_k Cᵀ is the steady
                         # state's to this fraction of S (transient_filter)
INTERLEAVE_FROM = 8      # walkers; fewer are stepped one after another (measured faster)


@functools.lru_cache(maxsize=2)
def _stepper(name: str = "rbrc_lti_response_interleaved"):
    lib = compiled_library("identification", "state_space.c", CFLAGS,
                           "the likelihood's state-space filter")
    fn = getattr(lib, name)
    f64 = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long,
                   f64, f64, f64, f64, f64]
    fn.restype = ctypes.c_int
    return fn


def lti_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """y[k] = C x[k] of x[k+1] = A x[k] + B u[k], x[0] = 0, for a batch of systems.

    A (W, n, n), B (W, n, N_i), C (W, N_o, n), inputs (N_i, K); returns (W, K, N_o) (a
    view). The systems are stepped in C (``state_space.c``), all W in lock-step with the
    walker innermost (long vectors; AVX2 where the CPU has it): O(K n (n + N_i + N_o)) per
    system, the same numbers to the bit as stepping them one by one
    (:func:`lti_response_per_system`), and several times faster than
    :func:`lti_response_fft` (the tests' second route). A non-finite state (an unstable
    system) makes the rest of its rows NaN, which the sampler's log-posterior turns into
    -inf.
    """
    W, n, ni = B.shape
    no, K = C.shape[-2], inputs.shape[1]
    if W < INTERLEAVE_FROM:          # too few walkers to fill a vector: one by one
        return lti_response_per_system(A, B, C, inputs)
    y = np.empty((K, no, W))

    def last(M):                     # the walker axis last: (W, r, c) -> (r, c, W)
        return np.ascontiguousarray(np.moveaxis(M, 0, -1), dtype=np.float64)
    u = np.ascontiguousarray(inputs.T, dtype=np.float64)
    if _stepper()(W, n, ni, no, K, last(A), last(B), last(C), u, y) == 2:
        raise MemoryError("the state-space filter could not allocate its state")
    return np.moveaxis(y, -1, 0)


def lti_response_per_system(A, B, C, inputs) -> np.ndarray:
    """:func:`lti_response` stepping one system after another (the kernel it replaced):
    the tests' check that interleaving the walkers changed no bit."""
    W, n, ni = B.shape
    no, K = C.shape[-2], inputs.shape[1]
    y = np.empty((W, K, no))

    def T(M):
        return np.ascontiguousarray(np.swapaxes(M, -1, -2), dtype=np.float64)
    if _stepper("rbrc_lti_response")(W, n, ni, no, K, T(A), T(B), T(C), T(inputs), y) == 2:
        raise MemoryError("the state-space filter could not allocate its state")
    return y


def lti_response_fft(A: np.ndarray, B: np.ndarray, C: np.ndarray, inputs: np.ndarray,
                     chunk: int = 1) -> np.ndarray:
    """:func:`lti_response` by another route, for the tests and the benchmark.

    The Markov parameters C A^m B come from repeated squaring (⌈log₂K⌉ batched products),
    the convolution with the inputs from an FFT: O(K log K) per channel, no loop over time.
    The batch is processed ``chunk`` systems at a time: larger blocks leave the cache.
    """
    if A.shape[0] > chunk:
        return np.concatenate([lti_response_fft(A[i:i + chunk], B[i:i + chunk],
                                                C[i:i + chunk], inputs, chunk)
                               for i in range(0, A.shape[0], chunk)])
    W, n, ni = B.shape
    K = inputs.shape[1]
    H = B.copy()                                  # [A^0 B, ..., A^(m-1) B] along the last axis
    P = A.copy()                                  # A^m
    m = 1
    while m < K:
        H = np.concatenate([H, P @ H], axis=-1)
        P = P @ P
        m *= 2
    H = H[..., :K * ni]                           # column block m is A^m B
    no = C.shape[-2]
    g = (C @ H).reshape(W, no, K, ni).transpose(0, 1, 3, 2)   # Markov parameters (W, N_o, N_i, K)
    L = sp_fft.next_fast_len(2 * K - 1, real=True)
    Gf = sp_fft.rfft(g, n=L, axis=-1)
    Uf = sp_fft.rfft(inputs, n=L, axis=-1)        # (N_i, L/2+1)
    Yf = (Gf * Uf).sum(axis=2)
    y = sp_fft.irfft(Yf, n=L, axis=-1)[..., :K]   # y[k] = Σ_m g[m] u[k-m]
    out = np.zeros((W, K, y.shape[1]))
    out[:, 1:] = y[..., :-1].transpose(0, 2, 1)   # x[k] depends on u up to k-1
    return out


def filter_riccati(A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray,
                   tol: float = 1e-12, maxiter: int = 60) -> np.ndarray:
    """The steady-state prior covariance P of the Kalman filter,
    P = A P Aᵀ - A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q, for a batch (leading axis) of systems,
    by the structure-preserving doubling algorithm (quadratic convergence)."""
    n = A.shape[-1]
    I = np.eye(n)
    Ak = np.swapaxes(A, -1, -2).copy()
    Gk = np.swapaxes(C, -1, -2) @ np.linalg.solve(R, C)
    Hk = Q.copy()
    for _ in range(maxiter):
        M = I + Gk @ Hk
        Minv_A = np.linalg.solve(M, Ak)
        Minv_G = np.linalg.solve(M, Gk)
        H_new = Hk + np.swapaxes(Ak, -1, -2) @ Hk @ Minv_A
        Gk = Gk + Ak @ Minv_G @ np.swapaxes(Ak, -1, -2)
        Ak = Ak @ Minv_A
        done = np.abs(H_new - Hk).max(axis=(-1, -2)) <= tol * np.abs(H_new).max(axis=(-1, -2))
        Hk = H_new
        if np.all(done):
            break
    return 0.5 * (Hk + np.swapaxes(Hk, -1, -2))


def stationary_covariance(A: np.ndarray, Q: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Σ = A Σ Aᵀ + Q for each stable system of a batch (zero where not ``ok``): the state's
    covariance in stationary motion, the filter's initial one for an ambient record."""
    from rbrc_cosim.reliability.response import LyapunovPair
    out = np.zeros_like(Q)
    rows = np.flatnonzero(ok)
    if len(rows):
        pair, keep, _ = LyapunovPair.stack(A[rows])
        if pair is not None:
            out[rows[keep]] = pair.forward(Q[rows[keep]])
    return out


@functools.lru_cache(maxsize=1)
def _transient():
    lib = compiled_library("identification", "state_space.c", CFLAGS,
                           "the likelihood's state-space filter")
    fn = lib.rbrc_kalman_transient
    f64 = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
    fn.argtypes = ([ctypes.c_int] * 4 + [ctypes.c_long] + [f64] * 7 + [ctypes.c_double]
                   + [f64] * 6)
    fn.restype = ctypes.c_long
    return fn


def transient_filter(A, Bc, C, Q, R, P0, P_ss, z, u, tol: float = TRANSIENT_TOL):
    """The Kalman filter from x̂[0] = 0 with covariance P0, for a batch of systems (leading
    axis W), stepped while C P_k Cᵀ differs from the steady state's C P Cᵀ by more than
    ``tol`` of R + C P Cᵀ in any system: (M steps, Σ_k e_kᵀ S_k⁻¹ e_k, Σ_k ln det S_k, x̂[M]).

    S_k = C P_k Cᵀ + R, K_k = A P_k Cᵀ S_k⁻¹, e_k = z_k − C x̂_k,
    x̂_{k+1} = A x̂_k + K_k e_k + B_c u_k, P_{k+1} = A P_k Aᵀ + Q − K_k S_k K_kᵀ.

    Stepped in C (``state_space.c``); :func:`transient_filter_numpy` is the tests' second
    route. Where some S_k is not positive definite (a walker far out), the numpy route
    answers."""
    c = lambda X: np.ascontiguousarray(X, dtype=float)       # noqa: E731
    W, n = A.shape[0], A.shape[-1]
    no, nu = C.shape[-2], Bc.shape[-1]
    CPC = C @ P_ss @ np.swapaxes(C, -1, -2)
    scale = np.abs(CPC + R).max(axis=(-1, -2))
    P = c(np.where(np.isfinite(P0), P0, 0.0))
    q, logdet, x = np.zeros(W), np.zeros(W), np.zeros((W, n))
    M = _transient()(W, n, no, nu, len(z), c(A), c(Bc), c(C), c(Q), c(R), c(CPC), c(scale),
                     float(tol), c(z), c(u.T), P, q, logdet, x)
    if M < 0:
        return transient_filter_numpy(A, Bc, C, Q, R, P0, P_ss, z, u, tol)
    return int(M), q, logdet, x


def transient_filter_numpy(A, Bc, C, Q, R, P0, P_ss, z, u, tol: float = TRANSIENT_TOL):
    """:func:`transient_filter` in numpy, batched over the systems."""
    T = lambda X: np.swapaxes(X, -1, -2)       # noqa: E731
    W, n = A.shape[0], A.shape[-1]
    x = np.zeros((W, n))
    q, logdet = np.zeros(W), np.zeros(W)
    P = np.where(np.isfinite(P0), P0, 0.0)
    CPC_ss = C @ P_ss @ T(C)
    scale = np.abs(CPC_ss + R).max(axis=(-1, -2))
    K = len(z)
    for k in range(K):
        CP = C @ P
        CPC = CP @ T(C)
        if np.all(np.abs(CPC - CPC_ss).max(axis=(-1, -2)) <= tol * scale):
            return k, q, logdet, x
        S = CPC + R
        Sinv = np.linalg.inv(S)
        gain = A @ T(CP) @ Sinv
        e = z[k] - (C @ x[..., None])[..., 0]
        q += np.einsum("wi,wij,wj->w", e, Sinv, e)
        logdet += np.linalg.slogdet(S)[1]
        x = (A @ x[..., None] + gain @ e[..., None] + Bc @ u[:, k][:, None])[..., 0]
        P = A @ P @ T(A) + Q - gain @ S @ T(gain)
        P = 0.5 * (P + T(P))
    return K, q, logdet, x


class _Model:
    """The discrete model (eq. 10) for a batch of θ, with the sensors' rows L₀."""

    def __init__(self, problem: Problem, data: Data):
        self.problem = problem
        self.data = data
        self.family = PlantFamily(problem)
        self.names = self.family.names

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        """ln p(D|θ) for each row of ``thetas``; −inf for a θ with an infinite or NaN
        entry (a standard coordinate far out), which has no model."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        finite = np.all(np.isfinite(thetas), axis=-1)
        if finite.all():
            return self.log_likelihood(thetas)
        out = np.full(len(thetas), -np.inf)
        if finite.any():
            out[finite] = self.log_likelihood(thetas[finite])
        return out

    def matrices(self, thetas: np.ndarray):
        plant = self.family.at(thetas)
        d = zoh(plant, self.problem.dt)
        L0 = np.concatenate([plant.rows[s][0] for s in self.data.sensors], -2)
        return d, L0


class MeasuredExcitation(_Model):
    """Output-error likelihood with the measured excitation and command as inputs; the
    prediction error white, AR(P) per channel, or white over a frequency band
    (:mod:`identification.error_models`; an int is an AR order)."""

    def __init__(self, problem: Problem, data: Data, error: ErrorModel | int = 0):
        super().__init__(problem, data)
        self.error = error if isinstance(error, ErrorModel) else ErrorModel(order=error)
        self.order = self.error.order
        self.bins = (self.error.bins(len(data.measurement), problem.dt)
                     if self.error.band is not None else None)
        if not all(isinstance(problem.excitation_for(d), WhiteNoise)
                   for d in problem.directions):
            raise ValueError("the measured-excitation likelihood replays the measured ground "
                             "acceleration through a white-noise excitation model's input "
                             "(every shaking direction's)")

    def predict(self, thetas: np.ndarray) -> np.ndarray:
        """Predicted outputs (W, K, N_o) for a batch of θ (W, N_θ)."""
        thetas = np.atleast_2d(thetas)
        d, L0 = self.matrices(thetas)
        b_ag = d.Bd / np.sqrt(self._S0(thetas))[:, None, :]   # per unit ground acceleration
        B = np.concatenate([b_ag, d.Bcd], axis=-1)
        inputs = np.vstack([self.data.excitation_rows, self.data.command_rows])
        return lti_response(d.Ad, B, L0, inputs)

    def predict_by_recursion(self, thetas: np.ndarray) -> np.ndarray:
        """The same prediction by stepping eq. (10): a second route, for the tests."""
        thetas = np.atleast_2d(thetas)
        d, L0 = self.matrices(thetas)
        W, n = thetas.shape[0], d.Ad.shape[-1]
        b_ag = d.Bd / np.sqrt(self._S0(thetas))[:, None, :]   # per unit ground acceleration
        ag, u = self.data.excitation_rows, self.data.command_rows   # (directions, K), (n_u, K)
        K = ag.shape[1]
        forcing = (np.einsum("wnd,dk->wkn", b_ag, ag)
                   + np.einsum("wnu,uk->wkn", d.Bcd[..., :u.shape[0]], u))
        Ad = d.Ad
        v = np.zeros((W, n, 1))
        states = np.empty((W, K, n))
        for k in range(K):
            states[:, k] = v[..., 0]
            v = Ad @ v
            v[..., 0] += forcing[:, k]
        return np.einsum("wkn,won->wko", states, L0)

    def _S0(self, thetas):
        """S0 of each shaking direction at each θ: (W, directions)."""
        out = np.empty((len(thetas), len(self.problem.directions)))
        for j, d in enumerate(self.problem.directions):
            s0 = self.problem.excitation_for(d).S0
            out[:, j] = ([self.family.values_at(t)[s0] for t in thetas] if isinstance(s0, str)
                         else float(s0))
        return out

    def log_likelihood(self, thetas: np.ndarray) -> np.ndarray:
        # in the stepper's own layout (K, N_o, W): contiguous, no copy of the prediction
        err = np.moveaxis(self.predict(thetas), 0, -1) - self.data.measurement[:, :, None]
        valid = self.data.valid
        if self.bins is not None:
            return band_log_likelihood(err, self.bins, valid)
        if self.order:
            return ar_log_likelihood(err, self.order, valid)
        if valid is None:
            sse = np.einsum("kow,kow->wo", err, err)  # (W, N_o)
            return -0.5 * self.data.n * np.sum(np.log(sse), axis=1)
        # samples left out (gaps, a transient) do not count: K_i samples in channel i
        err = np.where(valid[:, :, None], err, 0.0)
        sse = np.einsum("kow,kow->wo", err, err)
        return -0.5 * np.sum(valid.sum(0) * np.log(sse), axis=1)


class Product:
    """The likelihood of several records of one structure: the sum of their log-likelihoods
    (independent records)."""

    def __init__(self, parts: list):
        self.parts = parts

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        return sum(p(thetas) for p in self.parts)


class Ambient(_Model):
    """Innovations likelihood of the steady-state Kalman filter; excitation withheld."""

    def __init__(self, problem: Problem, data: Data, error: ErrorModel | int = 0):
        super().__init__(problem, data)
        error = error if isinstance(error, ErrorModel) else ErrorModel(order=error)
        if not error.white:
            raise ValueError("the ambient likelihood's innovations are white by construction: "
                             f"the error model {error} applies to --likelihood measured")
        if data.valid is not None and not data.valid.all():
            raise ValueError("the ambient likelihood needs every sample: the record has gaps "
                             "or a discarded transient (use --likelihood measured)")
        self.R = np.diag([problem.sensor(s).noise_std ** 2 for s in data.sensors])
        if np.any(np.diag(self.R) <= 0):
            raise ValueError("the ambient likelihood needs every sensor's noise_std > 0")

    def log_likelihood(self, thetas: np.ndarray) -> np.ndarray:
        d, L0 = self.matrices(thetas)
        No = L0.shape[-2]
        z = self.data.measurement
        K = len(z)
        Sw = 2 * np.pi / self.problem.dt
        stable = np.max(np.abs(np.linalg.eigvals(d.Ad)), axis=-1) < 1.0
        Q = Sw * d.Bd @ np.swapaxes(d.Bd, -1, -2)
        P = filter_riccati(d.Ad, L0, Q, self.R)
        S = L0 @ P @ np.swapaxes(L0, -1, -2) + self.R
        Sinv = np.linalg.inv(S)
        logdet = np.linalg.slogdet(S)[1]
        gains = d.Ad @ P @ np.swapaxes(L0, -1, -2) @ Sinv
        ok = stable & np.all(np.isfinite(P), axis=(-1, -2))
        u = self.data.command_rows
        # the first steps by the time-varying filter from the record's initial covariance,
        # until it is the steady-state one (module docstring)
        P0 = (np.zeros_like(P) if self.data.at_rest
              else stationary_covariance(d.Ad, Q, ok))
        M, q0, logdet0, x0 = transient_filter(d.Ad, d.Bcd, L0, Q, self.R, P0, P, z, u)
        # then e[k] = z[k] - L0 x̂[k], x̂[k+1] = (A - K L0) x̂[k] + K z[k] + B_c u[k] from
        # x̂[M] (an extra input, an impulse at step M, puts A_f x̂[M] into x̂[M+1])
        if M == K:                       # the filter never settled: all of it stepped
            return np.where(ok & np.isfinite(q0),
                            -0.5 * (q0 + logdet0 + K * No * np.log(2 * np.pi)), -np.inf)
        Af = d.Ad - gains @ L0
        impulse = np.zeros((1, K - M))
        impulse[0, 0] = 1.0
        Bf = np.concatenate([gains, d.Bcd, Af @ x0[..., None]], axis=-1)
        inputs = np.vstack([z[M:].T, u[:, M:], impulse])
        e = z[None, M:] - lti_response(Af, Bf, L0, inputs)   # (W, K - M, No)
        e[:, 0] -= (L0 @ x0[..., None])[..., 0]              # the free response at step M
        q = q0 + np.sum((e @ Sinv) * e, axis=(1, 2))        # Σ_k e[k]ᵀ S_k⁻¹ e[k]
        ll = -0.5 * (q + logdet0 + (K - M) * logdet + K * No * np.log(2 * np.pi))
        return np.where(ok & np.isfinite(ll), ll, -np.inf)
