"""One entry point: a run record and a problem in, a posterior out."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem

from .data import Data, load_data
from .lab import load_lab
from .likelihood import Ambient, MeasuredExcitation, Product
from .posterior import modal_frequencies, posterior_datasets, summary
from .sampler import Chains, sample
from .settings import Emcee, Tmcmc

LIKELIHOODS = {"measured": MeasuredExcitation, "ambient": Ambient}


@dataclass
class Identification:
    """The posterior of one identification (ArviZ layout: ``posterior``,
    ``sample_stats``), the chains it came from, and how long it took."""

    problem: str
    likelihood: str
    posterior: xr.Dataset
    sample_stats: xr.Dataset
    chains: Chains
    seconds: float
    predictive: list = field(default_factory=list)   # one check per record (measured)
    frequencies: dict = field(default_factory=dict)  # the structure's, over the posterior

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc identify``."""
        c = self.chains
        evidence = ({"log_evidence": c.log_evidence, "log_evidence_se": c.log_evidence_se,
                     "stages": c.stages} if c.sampler == "tmcmc" else {})
        return evidence | {
            "problem": self.problem, "likelihood": self.likelihood, "sampler": c.sampler,
            "parameters": summary(self.posterior),
            "map": {"theta": c.map, "log_posterior": c.map_log_posterior},
            "acceptance_fraction": float(np.mean(c.acceptance_fraction)),
            "warnings": c.warnings, "seconds": self.seconds,
            "predictive_check": self.predictive, "frequencies": self.frequencies}


def read_record(path, problem: Problem, *, likelihood: str = "measured",
                case: str = "controlled", group: str | None = None, columns=None,
                transient: float = 0.0, same_name: bool = True) -> Data:
    """One record: a run record of ours (netCDF with `measurement`), or a lab's own CSV or
    netCDF file with a column mapping (:mod:`identification.lab`)."""
    if isinstance(path, xr.Dataset):          # a run record in memory
        return load_data(path, problem, case=case, excitation=likelihood == "measured",
                         same_name=same_name)
    path = Path(path)
    ours = False
    if path.suffix.lower() in (".nc", ".nc4", ".netcdf", ".h5") and columns is None:
        from rbrc_cosim.io.records import open_dataset
        ds = open_dataset(path, group=group)
        ours = "measurement" in ds or "kind" in ds.attrs     # one of our records
    if ours:
        if transient:
            raise ProblemError("--transient applies to a lab's own files; a run record "
                               "starts at rest")
        return load_data(path, problem, case=case, group=group,
                         excitation=likelihood == "measured", same_name=same_name)
    return load_lab(path, problem, columns=columns, transient=transient,
                    likelihood=likelihood)


def tmcmc_chains(likelihood, prior: PriorSet, *, samples: int, seed: int,
                 chain_steps: int = 20, workers: int = 0, progress=None) -> Chains:
    """The posterior by transitional MCMC (:mod:`identification.tmcmc`) as one chain of
    its final stage's samples, with the log evidence."""
    from .tmcmc import tmcmc

    def loglik(u):
        theta = prior.from_standard(np.atleast_2d(u))
        ok = np.all(np.isfinite(theta), 1) & np.isfinite(prior.logpdf(theta))
        out = np.full(len(theta), -np.inf)
        if ok.any():
            out[ok] = likelihood(theta[ok])
        return out

    from rbrc_cosim.executor import Executor
    with Executor(workers) as ex:          # serial here without workers
        r = tmcmc(loglik, len(prior), samples=samples, chain_steps=chain_steps, seed=seed,
                  map_fn=lambda fn, parts: ex.map(fn, [(p,) for p in parts]),
                  progress=progress)
    lp = r.log_likelihood - 0.5 * np.sum(r.u**2, 1)
    best = int(np.argmax(lp))
    theta = prior.from_standard(r.u)
    last = r.stages[-1]
    notes = []
    if last.acceptance < 0.05:
        notes.append(f"TMCMC's last stage accepted {100 * last.acceptance:.1f} % of its moves: "
                     "the samples are few distinct points; give more --samples")
    d = len(prior)
    if chain_steps < 2 * d:
        notes.append(f"TMCMC with {d} parameters and {chain_steps} Metropolis steps per "
                     "sample and stage: chains this short leave the posterior a few % too "
                     "narrow (on a known 20-parameter Gaussian, 20 steps gave 4 % too little "
                     f"variance, 80 none); give --chain-steps {4 * d} for calibrated widths")
    return Chains(theta[None], lp[None], np.ones((1, len(lp)), np.int8),
                  np.array([last.acceptance]), np.full(d, np.nan), 0, len(lp),
                  theta[best], float(lp[best]), prior.names, notes, "tmcmc",
                  r.log_evidence, r.log_evidence_se, len(r.stages),
                  float(np.mean(r.log_likelihood)))


def _check_cost(sampler: Emcee | Tmcmc, record_steps: int) -> None:
    """Refuse a sampler run whose likelihood evaluations, each a replay of the records'
    steps, pass the study bound (:mod:`rbrc_cosim.cost`). TMCMC's stages are not known
    before it runs; one stage (``samples`` × ``chain_steps`` evaluations) is the least it
    costs."""
    from rbrc_cosim.cost import check_work
    if isinstance(sampler, Tmcmc):
        parameter = "chain_steps" if sampler.chain_steps > sampler.samples else "samples"
        check_work(parameter, sampler.evaluations(), record_steps,
                   f"one TMCMC stage ({sampler.samples} samples × {sampler.chain_steps} "
                   "chain steps; a run takes several)", unit="likelihood evaluations")
    else:
        check_work("steps", sampler.evaluations(), record_steps,
                   "the emcee run (walkers × steps)", unit="likelihood evaluations")


def identify(problem: Problem, run_path, *, sampler: Emcee | Tmcmc | None = None,
             likelihood: str = "measured", error_model: str = "white", seed: int = 0,
             case: str = "controlled", group: str | None = None, columns=None,
             transient: float = 0.0, show_progress: bool = False, progress=None,
             same_name: bool = True) -> Identification:
    """Sample p(θ|D) for the problem's uncertain parameters from the record at ``run_path``
    (or several records of the one structure, a list: their likelihoods multiply; a lab's
    own files with the column mapping ``columns``) (emcee's progress bar where
    ``show_progress``).

    Parameters
    ----------
    problem : Problem
    run_path : path, xarray.Dataset, or a list of them
        Run records of ours (netCDF files, or ``simulate``'s Datasets), or a lab's
        CSV/netCDF files with ``columns``.
    sampler : Emcee or Tmcmc, optional
        emcee's ensemble from the MAP point (default ``Emcee()``: 32 walkers × 2000
        steps), or transitional MCMC from the prior (also the log evidence); the settings
        of either are its fields (:mod:`identification.settings`).
    likelihood : {"measured", "ambient"}
        Output error with the measured excitation, or the Kalman innovations without it.
    error_model : str
        ``white``, ``ar:P`` or ``fft:LOW-HIGH`` (:mod:`identification.error_models`).
    seed : int

    Returns
    -------
    Identification
        The posterior and sample statistics (ArviZ layout), the chains, the predictive
        check; ``.to_dict()`` is ``rbrc identify --json``.

    Raises
    ------
    ProblemError, ParameterError
        A record that does not fit the problem, bad sampler settings.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> post = r.identify(r.load_problem("four-storey"), "run.nc")    # doctest: +SKIP
    >>> from identification.settings import Tmcmc
    >>> post = r.identify(r.load_problem("four-storey"), "run.nc",
    ...                   sampler=Tmcmc(samples=500))                  # doctest: +SKIP
    """
    t0 = time.perf_counter()
    sampler = Emcee() if sampler is None else sampler
    if not isinstance(sampler, (Emcee, Tmcmc)):
        raise ParameterError("sampler", f"the sampler must be Emcee(...) or Tmcmc(...) "
                             f"(identification.settings), got {sampler!r}")
    if likelihood not in LIKELIHOODS:
        raise ParameterError("likelihood", f"the likelihood must be one of "
                             f"{', '.join(LIKELIHOODS)}, got '{likelihood}'")
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters to identify")
    paths = ([run_path] if isinstance(run_path, (str, Path, xr.Dataset))
             else list(run_path))
    if not paths:
        raise ProblemError("no record to identify from")
    datas = [read_record(p, problem, likelihood=likelihood, case=case, group=group,
                         columns=columns, transient=transient, same_name=same_name)
             for p in paths]
    from .error_models import parse_error_model
    error = parse_error_model(error_model)
    _check_cost(sampler, sum(d.n for d in datas))
    try:
        parts = [LIKELIHOODS[likelihood](problem, d, error) for d in datas]
    except ValueError as e:
        raise ProblemError(str(e)) from None
    lik = parts[0] if len(parts) == 1 else Product(parts)
    checksum = (datas[0].checksum if len(datas) == 1 else
                hashlib.sha256("".join(d.checksum for d in datas).encode()).hexdigest())
    source = ";".join("<dataset>" if isinstance(p, xr.Dataset) else str(p) for p in paths)
    prior = PriorSet(problem)
    fingerprint = {"record": checksum, "likelihood": likelihood, "case": case,
                   **({"error_model": str(error)} if not error.white else {}),
                   "problem": problem.name, "parameters": list(problem.uncertain)}
    if isinstance(sampler, Tmcmc):
        chains = tmcmc_chains(lik, prior, samples=sampler.samples, seed=seed,
                              workers=sampler.workers, progress=progress,
                              chain_steps=sampler.chain_steps)
    else:
        chains = sample(lik, prior, walkers=sampler.walkers, steps=sampler.steps,
                        burn=sampler.burn, seed=seed, checkpoint=sampler.checkpoint,
                        fingerprint=fingerprint, show_progress=show_progress)
    checks = []
    if likelihood == "measured":
        from .predictive import predictive_check
        flat = chains.theta.reshape(-1, chains.theta.shape[-1])
        checks = [predictive_check(part, flat) for part in parts]
        for c in checks:
            chains.warnings.extend(c["warnings"])
    post, stats = posterior_datasets(chains, problem, data_checksum=checksum, seed=seed,
                                     likelihood=likelihood, source=source)
    post.attrs["error_model"] = error_model
    post.attrs["predictive_check"] = json.dumps(checks)
    return Identification(problem.name, likelihood, post, stats, chains,
                          time.perf_counter() - t0, checks, identified_frequencies(problem, post))


FREQUENCY_DRAWS = 100     # posterior draws the identified frequencies are summarised over


def identified_frequencies(problem: Problem, post: xr.Dataset) -> dict:
    """The structure's first three undamped frequencies (Hz) over the posterior: their
    means and sds over :data:`FREQUENCY_DRAWS` thinned draws (:func:`modal_frequencies`),
    what a record's response peaks are compared with."""
    f = modal_frequencies(problem, post, modes=3, n=FREQUENCY_DRAWS)
    return {"hz_mean": f.mean(0).tolist(), "hz_sd": f.std(0).tolist(),
            "draws": int(f.shape[0])}
