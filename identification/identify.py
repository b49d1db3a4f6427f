"""One entry point: a run record and a problem in, a posterior out."""

from __future__ import annotations

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem

from .data import load_data
from .likelihood import Ambient, MeasuredExcitation
from .posterior import posterior_datasets
from .sampler import sample

LIKELIHOODS = {"measured": MeasuredExcitation, "ambient": Ambient}


def identify(problem: Problem, run_path, *, likelihood: str = "measured", walkers: int = 32,
             steps: int = 2000, burn: int | None = None, seed: int = 0, checkpoint=None,
             case: str = "controlled", group: str | None = None, progress: bool = False):
    """Sample p(θ|D) for the problem's uncertain parameters from the record at ``run_path``.

    Returns (posterior, sample_stats, chains) datasets in the ArviZ layout.
    """
    if likelihood not in LIKELIHOODS:
        raise ProblemError(f"--likelihood must be one of {', '.join(LIKELIHOODS)}, "
                           f"got '{likelihood}'")
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters to identify")
    data = load_data(run_path, problem, case=case, group=group,
                     excitation=likelihood == "measured")
    try:
        lik = LIKELIHOODS[likelihood](problem, data)
    except ValueError as e:
        raise ProblemError(str(e)) from None
    prior = PriorSet(problem)
    chains = sample(lik, prior, walkers=walkers, steps=steps, burn=burn, seed=seed,
                    checkpoint=checkpoint, progress=progress)
    post, stats = posterior_datasets(chains, problem, data_checksum=data.checksum, seed=seed,
                                     likelihood=likelihood, source=str(run_path))
    return post, stats, chains
