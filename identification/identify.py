"""One entry point: a run record and a problem in, a posterior out."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem

from .data import load_data
from .likelihood import Ambient, MeasuredExcitation
from .posterior import posterior_datasets, summary
from .sampler import Chains, sample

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

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc identify``."""
        return {"problem": self.problem, "likelihood": self.likelihood,
                "parameters": summary(self.posterior),
                "acceptance_fraction": float(np.mean(self.chains.acceptance_fraction)),
                "warnings": self.chains.warnings, "seconds": self.seconds}


def identify(problem: Problem, run_path, *, likelihood: str = "measured", walkers: int = 32,
             steps: int = 2000, burn: int | None = None, seed: int = 0, checkpoint=None,
             case: str = "controlled", group: str | None = None,
             show_progress: bool = False) -> Identification:
    """Sample p(θ|D) for the problem's uncertain parameters from the record at ``run_path``
    (emcee's progress bar where ``show_progress``)."""
    t0 = time.perf_counter()
    if likelihood not in LIKELIHOODS:
        raise ParameterError("likelihood", f"the likelihood must be one of "
                             f"{', '.join(LIKELIHOODS)}, got '{likelihood}'")
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters to identify")
    data = load_data(run_path, problem, case=case, group=group,
                     excitation=likelihood == "measured")
    try:
        lik = LIKELIHOODS[likelihood](problem, data)
    except ValueError as e:
        raise ProblemError(str(e)) from None
    prior = PriorSet(problem)
    fingerprint = {"record": data.checksum, "likelihood": likelihood, "case": case,
                   "problem": problem.name, "parameters": list(problem.uncertain)}
    chains = sample(lik, prior, walkers=walkers, steps=steps, burn=burn, seed=seed,
                    checkpoint=checkpoint, fingerprint=fingerprint,
                    show_progress=show_progress)
    post, stats = posterior_datasets(chains, problem, data_checksum=data.checksum, seed=seed,
                                     likelihood=likelihood, source=str(run_path))
    return Identification(problem.name, likelihood, post, stats, chains,
                          time.perf_counter() - t0)
