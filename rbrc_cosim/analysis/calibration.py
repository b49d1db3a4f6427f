"""Simulation-based calibration of the identification (Talts, Betancourt, Simpson, Vehtari &
Gelman 2018, "Validating Bayesian inference algorithms with simulation-based calibration").

Each replication r draws θ_r from the prior p(θ|Θ), co-simulates a record of the structure
with θ_r as its actual parameters (FMUs, white-noise shaking, sensor noise, the given
controller), identifies p(θ|D_r), and takes the rank of θ_r among L thinned posterior
draws: the number of draws below it, 0 … L. Where the posterior is calibrated, each
parameter's ranks are uniform on 0 … L over the replications (the data-averaged posterior
is the prior). A posterior too narrow puts too many ranks at both ends (a U); one biased
puts them to one side. Per parameter:

- a χ² test of uniformity on B equal bins of the ranks (B - 1 degrees of freedom), with
  its p-value;
- the coverage of the central 50 % and 95 % posterior intervals (fractions of the
  replications whose θ_r lies inside), which a calibrated posterior gives as 0.50, 0.95;
- the standardised error z_r = (posterior mean − θ_r) / posterior sd: its mean over the
  replications, with its standard error, says whether the posterior leans (0 if not), and
  its RMS whether it is too narrow (≈ 1 for a calibrated, nearly Gaussian posterior;
  larger: too narrow).

Replications run on Dask like ``rbrc validate``: replication r uses the random streams
seeded by (seed, r) alone, so the result is the same for any number of workers.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr
from scipy import stats

from identification.settings import Emcee, Tmcmc
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.io.records import provenance, save_dataset
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.progress import Progress

RANK_DRAWS = 99          # L: thinned posterior draws per replication (ranks 0 … 99)


@dataclass(frozen=True)
class CalibrationSpec:
    """Everything a worker needs for its replications (picklable)."""

    problem: Problem
    controller: Controller
    seed: int
    duration: float
    likelihood: str
    sampler: Emcee | Tmcmc
    rank_draws: int = RANK_DRAWS
    error_model: str = "white"


def with_actual(problem: Problem, theta: np.ndarray) -> Problem:
    """The problem whose actual structure has the uncertain parameters θ (the priors, and
    so the design model, unchanged)."""
    params = dict(problem.parameters)
    for name, v in zip(problem.uncertain, theta):
        params[name] = params[name].model_copy(update={"actual": float(v)})
    return problem.model_copy(update={"parameters": params})


def ranks_of(theta: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """The number of draws (rows) below θ, per parameter."""
    return np.sum(draws < theta[None, :], axis=0)


def replicate(spec: CalibrationSpec, r: int) -> dict:
    """One replication: θ_r from the prior, its record, its posterior, its ranks."""
    from identification import identify
    from rbrc_cosim.model.uncertainty import posterior_draws
    from rbrc_cosim.cosim.run import simulate

    rng = np.random.default_rng([spec.seed, r])
    theta = PriorSet(spec.problem).sample(1, rng)[0]
    actual = with_actual(spec.problem, theta)
    run_seed, id_seed = (int(x) for x in rng.integers(0, 2**31 - 1, 2))
    ds = simulate(actual, spec.controller, "white", duration=spec.duration, seed=run_seed,
                  cases=("controlled",))
    from rbrc_cosim.scratch import root
    # inside the command's scratch folder: a worker killed at Ctrl-C runs no clean-up,
    # and the command's exit removes the folder with it
    with tempfile.TemporaryDirectory(prefix="rbrc-sbc-", dir=root()) as tmp:
        path = save_dataset(ds, Path(tmp) / "run.nc")
        ident = identify(spec.problem, path, likelihood=spec.likelihood,
                         sampler=spec.sampler, seed=id_seed, error_model=spec.error_model)
    names = spec.problem.uncertain
    every = posterior_draws(ident.posterior, names)
    thinned = posterior_draws(ident.posterior, names, spec.rank_draws)
    q = np.quantile(every, [0.025, 0.25, 0.75, 0.975], axis=0)
    return {"replication": r, "theta": theta, "rank": ranks_of(theta, thinned),
            "in50": (q[1] <= theta) & (theta <= q[2]), "in95": (q[0] <= theta) & (theta <= q[3]),
            "mean": every.mean(0), "sd": every.std(0, ddof=1),
            "warnings": list(ident.chains.warnings)}


def run_replications(spec: CalibrationSpec, indices: list[int]) -> list[dict]:
    return [replicate(spec, r) for r in indices]


def uniformity(ranks: np.ndarray, draws: int, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """χ² statistic and p-value of ranks (replications × parameters) being uniform on
    0 … draws, on ``bins`` equal bins."""
    edges = np.linspace(0, draws + 1, bins + 1)
    chi2, p = [], []
    for j in range(ranks.shape[1]):
        counts, _ = np.histogram(ranks[:, j], bins=edges)
        expected = len(ranks) * np.diff(edges) / (draws + 1)
        c = float(np.sum((counts - expected) ** 2 / expected))
        chi2.append(c)
        p.append(float(stats.chi2.sf(c, bins - 1)))
    return np.array(chi2), np.array(p)


def calibrate(problem: Problem, controller: Controller, *, replications: int = 100,
              duration: float | None = None, likelihood: str = "measured",
              sampler: Emcee | Tmcmc | None = None, seed: int = 0,
              workers: int = 0, scheduler: str | None = None, bins: int | None = None,
              progress: Progress | None = None,
              error_model: str = "white") -> xr.Dataset:
    """Simulation-based calibration (module docstring) as a dataset: ranks, θ_r, coverage
    per replication and parameter; χ², p-value and coverages per parameter (the
    controller's design values applied to the problem first).

    Parameters
    ----------
    problem : Problem
    controller : Controller
        The controller running while each replication's record is made.
    replications : int
        Prior draws θ_r, each co-simulated and identified.
    sampler : Emcee or Tmcmc, optional
        How each replication is identified (default ``Emcee()``).
    workers : int
        Dask processes; the result does not depend on it.

    Returns
    -------
    xarray.Dataset
        Ranks and coverages per replication and parameter, χ² and p per parameter.

    Raises
    ------
    ParameterError
        Fewer than two replications, or an unknown sampler or error model.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> ds = r.calibrate(p, r.Controller.of(p, "C3"), replications=40)  # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    from rbrc_cosim.analysis.validation import Executor
    if replications < 2:
        raise ParameterError("replications", f"calibration needs at least 2 replications, "
                             f"got {replications}")
    if not problem.uncertain:
        raise ParameterError("problem", "the problem has no uncertain parameters to "
                             "calibrate the posterior of")
    duration = problem.duration if duration is None else float(duration)
    if not duration > 0:
        raise ParameterError("duration", f"the record's duration must be > 0, got {duration}")
    sampler = Emcee() if sampler is None else sampler
    if not isinstance(sampler, (Emcee, Tmcmc)):
        raise ParameterError("sampler", f"the sampler must be Emcee(...) or Tmcmc(...) "
                             f"(identification.settings), got {sampler!r}")
    if isinstance(sampler, Tmcmc) and sampler.samples < RANK_DRAWS:
        raise ParameterError("samples", f"a rank among {RANK_DRAWS} posterior draws needs at "
                             f"least {RANK_DRAWS} TMCMC samples, got {sampler.samples}")
    from identification.error_models import parse_error_model
    parse_error_model(error_model)
    spec = CalibrationSpec(problem, controller, seed, duration, likelihood, sampler,
                           error_model=error_model)
    # the record names both samplers' settings, the one not run at its defaults
    emcee = sampler if isinstance(sampler, Emcee) else Emcee()
    tmcmc = sampler if isinstance(sampler, Tmcmc) else Tmcmc()
    with Executor(workers, scheduler) as ex:
        parts = ex.map(run_replications, [(spec, [r]) for r in range(replications)],
                       progress)
    rows = sorted((x for part in parts for x in part), key=lambda x: x["replication"])
    ranks = np.array([x["rank"] for x in rows])
    in50 = np.array([x["in50"] for x in rows])
    in95 = np.array([x["in95"] for x in rows])
    bins = bins or int(min(20, max(2, replications // 5)))
    chi2, p = uniformity(ranks, spec.rank_draws, bins)
    means = np.array([x["mean"] for x in rows])
    sds = np.array([x["sd"] for x in rows])
    thetas = np.array([x["theta"] for x in rows])
    z = standardised_errors(means, thetas, sds)
    names = problem.uncertain
    pp = ("replication", "parameter")
    ds = xr.Dataset(
        {"rank": (pp, ranks, {"long_name": f"rank of θ_r among {spec.rank_draws} thinned "
                                            "posterior draws"}),
         "theta": (pp, thetas,
                   {"long_name": "θ_r drawn from the prior (the record's actual structure)"}),
         "posterior_mean": (pp, means),
         "posterior_sd": (pp, sds),
         "in50": (pp, in50.astype(np.int8),
                  {"long_name": "1 where θ_r lies in the central 50 % posterior interval"}),
         "in95": (pp, in95.astype(np.int8),
                  {"long_name": "1 where θ_r lies in the central 95 % posterior interval"}),
         "chi2": (("parameter",), chi2, {"long_name": f"χ² of the ranks on {bins} bins",
                                         "degrees_of_freedom": bins - 1}),
         "p_value": (("parameter",), p, {"long_name": "χ² test of uniform ranks"}),
         "coverage50": (("parameter",), in50.mean(0)),
         "coverage95": (("parameter",), in95.mean(0)),
         "z_mean": (("parameter",), z["z_mean"],
                    {"long_name": "mean standardised error (posterior mean − θ_r) / sd"}),
         "z_mean_se": (("parameter",), z["z_mean_se"],
                       {"long_name": "standard error of z_mean"}),
         "z_rms": (("parameter",), z["z_rms"],
                   {"long_name": "RMS standardised error (≈ 1 if calibrated)"})},
        coords={"replication": np.arange(replications), "parameter": names},
        attrs=provenance(kind="calibration", problem=problem.name,
                         controller=controller.name, seed=int(seed), duration=duration,
                         likelihood=likelihood, walkers=emcee.walkers, steps=emcee.steps,
                         sampler=sampler.name, samples=tmcmc.samples,
                         error_model=error_model, chain_steps=tmcmc.chain_steps,
                         burn=-1 if emcee.burn is None else emcee.burn, rank_draws=spec.rank_draws,
                         bins=bins,
                         warnings=sorted({w for x in rows for w in x["warnings"]})))
    return ds


def report(ds: xr.Dataset) -> dict:
    """The ``--json`` contract of ``rbrc calibrate`` (the standardised errors derived from
    the stored means, sds and θ_r, so records written before they were kept have them)."""
    z = standardised_errors(ds["posterior_mean"].values, ds["theta"].values,
                            ds["posterior_sd"].values)
    return {"problem": ds.attrs["problem"], "replications": int(ds.sizes["replication"]),
            "rank_draws": int(ds.attrs["rank_draws"]), "bins": int(ds.attrs["bins"]),
            "parameters": {str(n): {"chi2": float(ds["chi2"].sel(parameter=n)),
                                    "p_value": float(ds["p_value"].sel(parameter=n)),
                                    "coverage50": float(ds["coverage50"].sel(parameter=n)),
                                    "coverage95": float(ds["coverage95"].sel(parameter=n)),
                                    **{k: float(v[j]) for k, v in z.items()}}
                           for j, n in enumerate(ds["parameter"].values)}}


def standardised_errors(means: np.ndarray, thetas: np.ndarray, sds: np.ndarray) -> dict:
    """Per parameter (columns), z = (posterior mean − θ_r) / sd over the replications
    (rows): its mean, that mean's standard error, and its RMS."""
    z = (means - thetas) / sds
    return {"z_mean": z.mean(0), "z_mean_se": z.std(0, ddof=1) / np.sqrt(len(z)),
            "z_rms": np.sqrt((z**2).mean(0))}


def rank_histograms(ds: xr.Dataset, path) -> None:
    """The ranks' histograms, one panel per parameter, with the uniform band (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rbrc_cosim.io.atomic import atomic_path
    names = [str(n) for n in ds["parameter"].values]
    bins, L, R = int(ds.attrs["bins"]), int(ds.attrs["rank_draws"]), ds.sizes["replication"]
    cols = min(4, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    edges = np.linspace(0, L + 1, bins + 1)
    expected = R / bins
    lo, hi = stats.binom.ppf([0.005, 0.995], R, 1 / bins)
    for ax, n in zip(axes.flat, names):
        ax.axhspan(lo, hi, color="0.85")
        ax.axhline(expected, color="0.5", lw=0.8)
        ax.hist(ds["rank"].sel(parameter=n).values, bins=edges, color="C0")
        ax.set_title(f"{n}  p = {float(ds['p_value'].sel(parameter=n)):.2f}", fontsize=9)
        ax.set_xlim(0, L + 1)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(f"SBC ranks, {R} replications ({ds.attrs['problem']}); grey: 99 % band "
                 "of a uniform bin", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lower().lstrip(".") or "png", dpi=110)
    plt.close(fig)
