"""The posterior as an xarray dataset laid out like ArviZ's posterior / sample_stats
groups: dims (chain, draw) for every parameter; saved atomically as netCDF groups."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.records import open_dataset, provenance, save_dataset
from rbrc_cosim.model.problem import Problem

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
    post = xr.Dataset({n: (("chain", "draw"), chains.theta[..., i],
                           {"long_name": f"posterior draws of {n}"})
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


def load_posterior(path, problem: Problem | None = None) -> xr.Dataset:
    post = open_dataset(path, group="posterior")
    if post.attrs.get("kind") != "posterior":
        raise ProblemError(f"'{path}' is not a posterior record")
    if problem is not None:
        check_posterior(post, problem, path)
    return post


def check_posterior(post: xr.Dataset, problem: Problem, source) -> None:
    """A ProblemError unless ``post`` is a posterior of ``problem``: the same problem name,
    the same uncertain parameters in the same order, each a (chain, draw) array of
    finite numbers. A problem file edited since (a parameter added or renamed) is as
    foreign as another problem's."""
    if post.attrs.get("problem") != problem.name:
        raise ProblemError(f"'{source}' is a posterior for problem "
                           f"'{post.attrs.get('problem')}', not '{problem.name}'")
    names = [str(k) for k in post.data_vars]
    want = list(problem.uncertain)
    if names != want:
        missing = [n for n in want if n not in names]
        extra = [n for n in names if n not in want]
        what = "; ".join(x for x in (
            f"it lacks {', '.join(missing)}" if missing else "",
            f"the problem has no uncertain {', '.join(extra)}" if extra else "",
            "its parameters are in another order" if not (missing or extra) else "") if x)
        raise ProblemError(f"'{source}' holds the posterior of {len(names)} parameters, "
                           f"problem '{problem.name}' has {len(want)} uncertain: {what}")
    for n in names:
        v = post[n]
        if v.dims != ("chain", "draw") or v.size == 0:
            raise ProblemError(f"'{source}': parameter '{n}' has dims {v.dims} and "
                               f"{v.size} values; a posterior's are (chain, draw), not empty")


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


def draws(post: xr.Dataset, names: list[str], n: int | None = None) -> np.ndarray:
    """Thinned draws (n, N_θ), evenly spaced over the flattened chains."""
    missing = [k for k in names if k not in post]
    if missing:
        raise ProblemError(f"the posterior has no draws of {missing}")
    flat = np.stack([post[k].values.ravel() for k in names], axis=1)
    if n is None or n >= len(flat):
        return flat
    idx = np.linspace(0, len(flat) - 1, n).round().astype(int)
    return flat[idx]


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
    for theta in draws(post, list(problem.uncertain), n):
        M, _, K, _ = structure_mck(problem, with_theta(problem, known, theta),
                                   with_amd=False)
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
        out.append(np.sqrt(np.maximum(w2[:modes], 0.0)) / (2 * np.pi))
    return np.array(out)
