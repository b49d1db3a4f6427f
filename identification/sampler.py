"""Posterior sampling with emcee, in the standard normal coordinates of the prior.

p(u|D) ∝ p(D|θ(u)) φ(u): the walkers move in u, where the prior is N(0, I) whatever its
kind; draws are mapped back to θ. The ensemble starts from the Laplace approximation of the
posterior, N(u*, H⁻¹) with u* the maximum a posteriori point (L-BFGS-B on central-difference
gradients, each gradient one batched call of the likelihood) and H the finite-difference
Hessian of -ln p(u|D) there: the walkers start spread as the posterior is, in all its
correlations, so the burn-in only has to remove the Gaussian approximation's error.
The moves are differential evolution's (:func:`moves`).
"""

from __future__ import annotations

import contextlib

import json
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import emcee
import numpy as np
from scipy.optimize import minimize

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.priors import PriorSet

from . import checkpoint as ckpt


def moves() -> list:
    """Differential-evolution moves only. emcee's DESnookerMove (which we used at 20 %)
    samples a narrower distribution than its target: alone, 0.81 of the sd of an 8-D
    Gaussian, 0.97 mixed at 20 %; on Example 1's posteriors 0.88 of the Laplace sd, which
    made the stiffness posteriors fail simulation-based calibration
    (``tests/test_sampler_calibration.py``, docs/findings/identification.md)."""
    return [(emcee.moves.DEMove(), 1.0)]


@dataclass
class Chains:
    """Draws after burn-in: θ (chain=walker, draw, parameter), and the sample statistics."""

    theta: np.ndarray
    log_prob: np.ndarray          # (chain, draw)
    accepted: np.ndarray          # (chain, draw) 1 where the move was accepted
    acceptance_fraction: np.ndarray
    tau: np.ndarray               # integrated autocorrelation time per parameter (steps)
    burn: int
    steps: int
    map_theta: np.ndarray
    map_log_posterior: float      # ln p(u*|D) + const at the MAP point (standard coordinates)
    names: list[str]
    warnings: list[str]
    sampler: str = "emcee"
    log_evidence: float | None = None      # TMCMC: ln p(D) and its standard error
    log_evidence_se: float | None = None
    stages: int | None = None
    mean_log_likelihood: float | None = None   # TMCMC: E_post[ln p(D|θ)], the data fit

    @property
    def map(self) -> dict[str, float]:
        """The MAP point θ*, by parameter name."""
        return dict(zip(self.names, self.map_theta.tolist()))


class LogPosterior:
    """ln p(D|θ(u)) - |u|²/2 for a batch of u; -inf where θ is outside the prior's support."""

    def __init__(self, likelihood, prior: PriorSet):
        self.likelihood = likelihood
        self.prior = prior

    def __call__(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_2d(u)
        theta = self.prior.from_standard(u)
        ok = np.all(np.isfinite(theta), axis=1) & np.isfinite(self.prior.logpdf(theta))
        out = np.full(len(u), -np.inf)
        if ok.any():
            out[ok] = self.likelihood(theta[ok]) - 0.5 * np.sum(u[ok] ** 2, axis=1)
        return np.where(np.isfinite(out), out, -np.inf)


U_BOX = 7.0   # the MAP search stays within |u_i| ≤ 7 (prior density e^-24.5 there): beyond
              # |u| ≈ 8.3 a truncated normal's θ = T(u) is infinite in double precision


def _gradient(logpost: LogPosterior, u: np.ndarray, h: float) -> tuple[float, np.ndarray]:
    """-ln p(u|D) and its central-difference gradient, from one batched call."""
    dim = len(u)
    E = h * np.eye(dim)
    f = -logpost(np.vstack([u, u + E, u - E]))
    return float(f[0]), (f[1:dim + 1] - f[dim + 1:]) / (2 * h)


def hessian(logpost: LogPosterior, u: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The Hessian of -ln p(u|D) at u by central differences with a step per coordinate
    (the 2N + 4·N(N-1)/2 + 1 points in one batched call)."""
    dim = len(u)
    E = np.diag(steps)
    i, j = np.triu_indices(dim, 1)
    pts = [u[None], u + E, u - E,
           u + E[i] + E[j], u + E[i] - E[j], u - E[i] + E[j], u - E[i] - E[j]]
    f = -logpost(np.vstack(pts))
    f0, fp, fm = f[0], f[1:dim + 1], f[dim + 1:2 * dim + 1]
    m = len(i)
    pp, pm, mp, mm = (f[2 * dim + 1 + k * m:2 * dim + 1 + (k + 1) * m] for k in range(4))
    H = np.diag((fp - 2 * f0 + fm) / steps**2)
    H[i, j] = H[j, i] = (pp - pm - mp + mm) / (4 * steps[i] * steps[j])
    return H


SCREEN = 64   # prior points the MAP search screens (one batched call of the likelihood)


def screen_points(dim: int) -> np.ndarray:
    """:data:`SCREEN` points spread over the prior N(0, I): a scrambled Sobol sequence of
    fixed seed mapped through Φ⁻¹ (the same points for every run)."""
    from scipy.stats import norm, qmc
    return np.clip(norm.ppf(qmc.Sobol(dim, scramble=True, seed=0).random(SCREEN)),
                   -U_BOX, U_BOX)


def _local_map(logpost: LogPosterior, dim: int, u0: np.ndarray):
    """L-BFGS-B from u0 in the box |u_i| ≤ U_BOX on batched central-difference gradients
    (Nelder–Mead first where the gradient is not finite there)."""
    fun = lambda u: _gradient(logpost, u, 1e-6)  # noqa: E731
    box = [(-U_BOX, U_BOX)] * dim
    opts = {"gtol": 1e-3, "ftol": 1e-13, "maxiter": 2000}
    res = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=box, options=opts)
    if not (np.isfinite(res.fun) and np.all(np.isfinite(res.jac))):
        f = lambda u: -float(logpost(u[None])[0])  # noqa: E731
        res = minimize(f, u0, method="Nelder-Mead", bounds=box,
                       options={"maxiter": 4000, "xatol": 1e-6, "fatol": 1e-6,
                                "adaptive": True})
        res = minimize(fun, res.x, jac=True, method="L-BFGS-B", bounds=box, options=opts)
    return res


def find_map(logpost: LogPosterior, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The MAP point u* and the Cholesky factor R of the Laplace approximation's covariance
    H⁻¹ = R Rᵀ at u* (a diagonal 0.1 where H is not positive definite along a coordinate:
    a start that the burn-in has to spread).

    The local search (:func:`_local_map`) starts from the prior mean. A posterior with
    several maxima can hold it in a lower one (a real building's record, where the model's
    second mode can stand in for the record's first), so the prior is screened too
    (:func:`screen_points`): where a screened point lies higher than the maximum found,
    the search is repeated from the highest point, and the higher maximum wins."""
    res = _local_map(logpost, dim, np.zeros(dim))
    pts = screen_points(dim)
    values = logpost(pts)
    best = int(np.argmax(values))
    if np.isfinite(values[best]) and not (np.isfinite(res.fun) and -res.fun >= values[best]):
        other = _local_map(logpost, dim, pts[best])
        if np.isfinite(other.fun) and not other.fun >= res.fun:
            res = other
    if not np.isfinite(res.fun):
        raise ProblemError("the posterior is zero everywhere the maximum a posteriori "
                           "search looked: the record and the problem's priors disagree")
    u = res.x
    diag = np.diag(hessian(logpost, u, np.full(dim, 1e-4)))
    sd = np.where(diag > 0, 1.0 / np.sqrt(np.abs(diag)), 0.1)
    H = hessian(logpost, u, 0.1 * np.minimum(sd, 1.0))
    try:
        R = np.linalg.cholesky(np.linalg.inv(H))
    except np.linalg.LinAlgError:
        R = np.diag(0.1 * np.minimum(sd, 1.0))
    return u, R


def _fingerprint(fingerprint: dict | None, seed: int) -> str:
    return json.dumps({"seed": int(seed), **(fingerprint or {})}, sort_keys=True)


def _check_fingerprint(saved, checkpoint, fingerprint: dict | None, seed: int) -> None:
    """Refuse a checkpoint of another record, seed or setting: its chain would be returned
    as if it were this one's."""
    old, new = json.loads(saved.fingerprint), json.loads(_fingerprint(fingerprint, seed))
    differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if differ:
        detail = ", ".join(f"{k} {old.get(k)}" for k in differ)[:200]
        raise ParameterError("checkpoint", f"the checkpoint '{checkpoint}' was made with "
                             f"another {' and '.join(differ)} ({detail}); delete it, or give "
                             "the same ones to resume it")


BLOCK = 25                  # steps between looks at the clock (checkpoint, progress)
SAVE_EVERY = 5.0            # seconds between checkpoints


class _NoBar:
    def update(self, n: int) -> None:
        pass


def _run_blocks(sampler, state, steps: int, checkpoint, u_map, fingerprint: str,
                show_progress: bool) -> None:
    """Advance the chain to ``steps`` in blocks of :data:`BLOCK` steps (the same chain as
    one call: the generator's state carries over), saving the checkpoint every
    :data:`SAVE_EVERY` seconds and at the end."""
    import time

    from tqdm import tqdm

    def save():
        b = sampler.backend
        n = b.iteration
        ckpt.save(checkpoint, ckpt.Checkpoint(b.chain[:n], b.log_prob[:n], b.accepted,
                                              sampler.random_state, u_map, fingerprint))

    last = time.monotonic()
    # no tqdm at all unless shown: even a disabled one makes tqdm's multiprocessing lock,
    # a named semaphore that a Dask worker killed at Ctrl-C leaves for the resource
    # tracker to report as leaked
    with (tqdm(total=steps, initial=sampler.iteration, desc="emcee", unit=" step")
          if show_progress else contextlib.nullcontext(_NoBar())) as bar:
        while sampler.iteration < steps:
            n = min(BLOCK, steps - sampler.iteration)
            with np.errstate(invalid="ignore"):   # emcee's -inf - -inf for walkers that
                sampler.run_mcmc(state, n, progress=False)   # stay where p = 0: rejected
            state = None
            bar.update(n)
            if checkpoint is not None and (time.monotonic() - last > SAVE_EVERY
                                           or sampler.iteration >= steps):
                save()
                last = time.monotonic()


def sample(likelihood, prior: PriorSet, *, walkers: int = 32, steps: int = 2000,
           burn: int | None = None, seed: int = 0, checkpoint: str | Path | None = None,
           fingerprint: dict | None = None, show_progress: bool = False) -> Chains:
    """Run the ensemble sampler; resume from ``checkpoint`` (HDF5) if it holds a run of the
    same ``fingerprint`` (what the chain depends on besides its length: the data's
    checksum, the seed, the likelihood, ...), and refuse one of another."""
    dim = len(prior)
    if walkers < 2 * dim:
        raise ParameterError("walkers", f"the number of walkers must be at least twice the "
                             f"number of parameters ({2 * dim}), got {walkers}")
    if steps < 10:
        raise ParameterError("steps", f"the number of steps must be at least 10, got {steps}")
    burn = steps // 4 if burn is None else burn
    if not 0 <= burn < steps - 1:
        raise ParameterError("burn", f"the burn-in must leave at least two steps of the "
                             f"{steps}, got {burn}")
    logpost = LogPosterior(likelihood, prior)
    backend = emcee.backends.Backend()
    saved = None
    if checkpoint is not None and Path(checkpoint).is_file():
        saved = ckpt.load(checkpoint)
        if saved.chain.shape[1:] != (walkers, dim):
            raise ParameterError("checkpoint", f"the checkpoint '{checkpoint}' is for "
                                 f"{saved.chain.shape[1]} walkers × {saved.chain.shape[2]} "
                                 "parameters; delete it or give the same number of walkers")
        _check_fingerprint(saved, checkpoint, fingerprint, seed)
        backend.reset(walkers, dim)
        backend.grow(saved.steps, None)
        backend.chain[:saved.steps] = saved.chain
        backend.log_prob[:saved.steps] = saved.log_prob
        backend.accepted[:] = saved.accepted
        backend.iteration = saved.steps
        backend.random_state = saved.random_state
    sampler = emcee.EnsembleSampler(walkers, dim, logpost, vectorize=True, backend=backend,
                                    moves=moves())
    if saved is None:
        rng = np.random.default_rng(seed)
        u_map, R = find_map(logpost, dim)
        state = u_map + rng.standard_normal((walkers, dim)) @ R.T
        sampler.random_state = np.random.RandomState(seed).get_state()
    else:
        u_map, state = saved.map_u, None
    _run_blocks(sampler, state, steps, checkpoint, u_map, _fingerprint(fingerprint, seed),
                show_progress)
    chain = sampler.get_chain()                  # (steps, walkers, dim)
    lp = sampler.get_log_prob()
    if chain.shape[0] < steps:
        raise ProblemError(f"the checkpoint holds {chain.shape[0]} steps, fewer than {steps}")
    chain, lp = chain[:steps], lp[:steps]
    moved = np.any(chain[1:] != chain[:-1], axis=2)
    accepted = np.vstack([np.ones((1, walkers), bool), moved])
    notes = []
    log = logging.getLogger("emcee.autocorr")
    level = log.level
    log.setLevel(logging.ERROR)      # we report a short chain ourselves, below
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tau = emcee.autocorr.integrated_time(chain[burn:], quiet=True)
    finally:
        log.setLevel(level)
    if not np.all(np.isfinite(tau)):
        notes.append(f"the autocorrelation time τ of the chain ({steps - burn} steps after "
                     "burn-in) cannot be estimated (a parameter that never moved): run "
                     "longer, and check the record against the problem")
    elif np.any(steps - burn < 50 * tau):
        notes.append(f"the chain ({steps - burn} steps after burn-in) is shorter than 50 τ "
                     f"(τ up to {np.max(tau):.0f} steps): run longer for reliable estimates")
    theta = prior.from_standard(chain[burn:])    # (draw, walker, dim)
    lp_map = float(logpost(np.asarray(u_map)[None])[0])   # also after a resume, from its u*
    return Chains(np.transpose(theta, (1, 0, 2)), lp[burn:].T, accepted[burn:].T.astype(np.int8),
                  sampler.acceptance_fraction, np.asarray(tau), burn, steps,
                  prior.from_standard(u_map), lp_map, prior.names, notes)
