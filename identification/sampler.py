"""Posterior sampling with emcee, in the standard normal coordinates of the prior.

p(u|D) ∝ p(D|θ(u)) φ(u): the walkers move in u, where the prior is N(0, I) whatever its
kind; draws are mapped back to θ. The ensemble starts in a small ball around the maximum a
posteriori point found by an optimiser, scaled by the curvature there.
"""

from __future__ import annotations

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
    names: list[str]
    warnings: list[str]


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


def find_map(logpost: LogPosterior, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The MAP point in u (Nelder–Mead polished by BFGS) and a scale per coordinate from
    the finite-difference curvature there."""
    f = lambda u: -float(logpost(u[None])[0])  # noqa: E731
    res = minimize(f, np.zeros(dim), method="Nelder-Mead",
                   options={"maxiter": 4000, "xatol": 1e-6, "fatol": 1e-6, "adaptive": True})
    res = minimize(f, res.x, method="BFGS", options={"gtol": 1e-4})
    u = res.x
    h = 1e-4
    scale = np.empty(dim)
    f0 = f(u)
    for i in range(dim):
        e = np.zeros(dim)
        e[i] = h
        c = (f(u + e) - 2 * f0 + f(u - e)) / h**2
        scale[i] = 1.0 / np.sqrt(c) if c > 0 else 0.1
    return u, np.minimum(scale, 1.0)


def _fingerprint(fingerprint: dict | None, seed: int) -> str:
    return json.dumps({"seed": int(seed), **(fingerprint or {})}, sort_keys=True)


def _check_fingerprint(backend, checkpoint, fingerprint: dict | None, seed: int) -> None:
    """Refuse a checkpoint of another record, seed or setting: its chain would be returned
    as if it were this one's."""
    with backend.open() as f:
        stored = f[backend.name].attrs.get("fingerprint")
    if stored is None:
        raise ParameterError("checkpoint", f"the checkpoint '{checkpoint}' does not say which "
                             "record, seed and settings it was made with; delete it to start "
                             "afresh")
    old, new = json.loads(stored), json.loads(_fingerprint(fingerprint, seed))
    differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if differ:
        detail = ", ".join(f"{k} {old.get(k)}" for k in differ)[:200]
        raise ParameterError("checkpoint", f"the checkpoint '{checkpoint}' was made with "
                             f"another {' and '.join(differ)} ({detail}); delete it, or give "
                             "the same ones to resume it")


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
    backend = None
    done = 0
    if checkpoint is not None:
        backend = emcee.backends.HDFBackend(str(checkpoint))
        if Path(checkpoint).is_file():
            try:
                done = backend.iteration
                if backend.shape != (walkers, dim):
                    raise ParameterError("checkpoint", f"the checkpoint '{checkpoint}' is for "
                                         f"{backend.shape[0]} walkers × {backend.shape[1]} "
                                         "parameters; delete it or give the same number of "
                                         "walkers")
            except (OSError, KeyError):
                done = 0
            if done:
                _check_fingerprint(backend, checkpoint, fingerprint, seed)
    moves = [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]
    sampler = emcee.EnsembleSampler(walkers, dim, logpost, vectorize=True, backend=backend,
                                    moves=moves)
    if done == 0:
        rng = np.random.default_rng(seed)
        u_map, scale = find_map(logpost, dim)
        p0 = u_map + 0.1 * scale * rng.standard_normal((walkers, dim))
        if backend is not None:
            backend.reset(walkers, dim)
            with backend.open("a") as f:
                f[backend.name].attrs["map_u"] = u_map
                f[backend.name].attrs["fingerprint"] = _fingerprint(fingerprint, seed)
        sampler.random_state = np.random.RandomState(seed).get_state()
        sampler.run_mcmc(p0, steps, progress=show_progress)
    else:
        with backend.open() as f:
            u_map = np.asarray(f[backend.name].attrs["map_u"])
        if done < steps:
            sampler.run_mcmc(None, steps - done, progress=show_progress)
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
    if np.any(steps - burn < 50 * tau):
        notes.append(f"the chain ({steps - burn} steps after burn-in) is shorter than 50 τ "
                     f"(τ up to {np.max(tau):.0f} steps): run longer for reliable estimates")
    theta = prior.from_standard(chain[burn:])    # (draw, walker, dim)
    return Chains(np.transpose(theta, (1, 0, 2)), lp[burn:].T, accepted[burn:].T.astype(np.int8),
                  sampler.acceptance_fraction, np.asarray(tau), burn, steps,
                  prior.from_standard(u_map), prior.names, notes)
