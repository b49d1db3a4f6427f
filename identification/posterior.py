"""The posterior as an xarray dataset laid out like ArviZ's posterior / sample_stats
groups: dims (chain, draw) for every parameter; saved atomically as netCDF groups."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from rbrc_cosim.io.records import provenance, save_dataset
from rbrc_cosim.model.parameters import parameter_units
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import (check_posterior, load_posterior,  # noqa: F401
                                          posterior_draws)

from .sampler import Chains


def posterior_datasets(chains: Chains, problem: Problem, *, data_checksum: str, seed: int,
                       likelihood: str, source: str) -> tuple[xr.Dataset, xr.Dataset]:
    coords = {"chain": np.arange(chains.theta.shape[0]), "draw": np.arange(chains.theta.shape[1])}
    prior_spec = {n: problem.parameters[n].prior.model_dump(exclude_none=True)
                  | {"nominal": problem.parameters[n].nominal} for n in chains.names}
    attrs = provenance(kind="posterior", problem=problem.name, likelihood=likelihood,
                       data=source, data_sha256=data_checksum, seed=int(seed),
                       prior=prior_spec, burn_in=int(chains.burn), steps=int(chains.steps),
                       tau=dict(zip(chains.names, chains.tau.tolist())),
                       map=chains.map,
                       map_log_posterior=chains.map_log_posterior,
                       warnings=chains.warnings, sampler=chains.sampler,
                       **({"log_evidence": chains.log_evidence,
                           "log_evidence_se": chains.log_evidence_se,
                           "stages": int(chains.stages)} if chains.sampler == "tmcmc" else {}))
    units = parameter_units(problem)
    post = xr.Dataset({n: (("chain", "draw"), chains.theta[..., i],
                           {"long_name": f"posterior draws of {n}",
                            **({"units": units[n]} if n in units else {})})
                       for i, n in enumerate(chains.names)}, coords=coords, attrs=attrs)
    stats = xr.Dataset({
        "lp": (("chain", "draw"), chains.log_prob, {"long_name": "log posterior (standard coordinates)"}),
        "accepted": (("chain", "draw"), chains.accepted, {"long_name": "1 where the move was accepted"}),
        "acceptance_fraction": (("chain",), chains.acceptance_fraction),
    }, coords=coords, attrs=attrs)
    return post, stats


def save_posterior(path, post: xr.Dataset, stats: xr.Dataset):
    save_dataset(post, path, group="posterior")
    save_dataset(stats, path, group="sample_stats", mode="a")


def summary(post: xr.Dataset) -> dict:
    """mean, sd, 2.5 % and 97.5 % quantiles, τ and effective sample size per parameter."""
    tau = json.loads(post.attrs.get("tau", "{}"))
    out = {}
    for n in post.data_vars:
        x = post[n].values
        t = tau.get(n, np.nan)
        out[n] = {"mean": float(x.mean()), "sd": float(x.std(ddof=1)),
                  "q025": float(np.quantile(x, 0.025)), "q975": float(np.quantile(x, 0.975)),
                  "tau": float(t), "ess": float(x.size / t) if t and np.isfinite(t) else float("nan")}
    return out


def modal_frequencies(problem: Problem, post: xr.Dataset, modes: int = 3,
                      n: int = 200) -> np.ndarray:
    """The identified structure's first ``modes`` undamped frequencies (Hz), those of
    M⁻¹K(θ) at ``n`` thinned posterior draws: (n, modes). What a record's response peaks
    are compared with (their damping shifts a peak by a factor √(1 − 2ζ²), under 0.1 % at
    ζ = 2 %)."""
    from rbrc_cosim.model.parameters import parameter_values, with_theta
    from rbrc_cosim.model.plant import structure_mck
    known = parameter_values(problem)
    out = []
    for theta in posterior_draws(post, list(problem.uncertain), n):
        M, _, K, _ = structure_mck(problem, with_theta(problem, known, theta),
                                   with_amd=False)
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
        out.append(np.sqrt(np.maximum(w2[:modes], 0.0)) / (2 * np.pi))
    return np.array(out)
