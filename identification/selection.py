"""Bayesian model class selection by the evidence (Beck & Yuen 2004), ``rbrc select``.

Each candidate class M_k (a problem file: its structure, its parameters and their priors)
is identified from the same records by transitional MCMC, which returns the log evidence
ln p(D|M_k) (:mod:`identification.tmcmc`). With equal prior probabilities of the classes,

    P(M_k|D) = p(D|M_k) / Σ_l p(D|M_l),

and the evidence splits into a data fit and an information gain (Muto & Beck 2008):

    ln p(D|M) = E[ln p(D|θ, M)] - E[ln(p(θ|D, M) / p(θ|M))],

the posterior mean of the log likelihood, less the relative entropy of the posterior to the
prior (what the class pays for its parameters learning from the data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.problem import Problem

from .settings import Tmcmc


@dataclass
class ClassEvidence:
    name: str
    log_evidence: float
    log_evidence_se: float
    data_fit: float            # E_post[ln p(D|θ)]
    information_gain: float    # E_post[ln p(θ|D)/p(θ)] = data fit - ln p(D)
    probability: float = float("nan")
    stages: int = 0
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return {"class": self.name, "log_evidence": self.log_evidence,
                "log_evidence_se": self.log_evidence_se, "data_fit": self.data_fit,
                "information_gain": self.information_gain, "probability": self.probability,
                "stages": self.stages, "seconds": self.seconds}


def select(problems: list[Problem], records, *, likelihood: str = "measured",
           sampler: Tmcmc | None = None, seed: int = 0, case: str = "controlled",
           columns=None, error_model: str = "white",
           progress=None) -> list[ClassEvidence]:
    """The evidence of every class from the same records, and the classes' posterior
    probabilities (equal prior probabilities).

    Parameters
    ----------
    problems : list of Problem
        Two or more candidate classes of the one structure.
    records : path or list of paths
    sampler : Tmcmc, optional
        The TMCMC settings for each class (default ``Tmcmc()``: 1000 samples per stage);
        its log evidence is what the classes are compared by.
    error_model : str
        ``white``, ``ar:P`` or ``fft:LOW-HIGH`` (:mod:`identification.error_models`), one
        for every class: with the frequency-domain model the evidences are those of the
        same in-band Fourier coefficients.

    Returns
    -------
    list of ClassEvidence
        ln p(D|M) ± s.e., P(M|D), the data fit and the information gain of each class.

    Raises
    ------
    ProblemError
        Fewer than two classes, or records that do not fit a class's sensors.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> a, b = r.load_problem("a.toml"), r.load_problem("b.toml")     # doctest: +SKIP
    >>> res = r.select([a, b], ["run.nc"])                              # doctest: +SKIP
    """
    from .error_models import parse_error_model
    from .identify import identify
    parse_error_model(error_model)
    sampler = Tmcmc() if sampler is None else sampler
    if not isinstance(sampler, Tmcmc):
        raise ParameterError("sampler", f"the evidence comes from TMCMC: give Tmcmc(...), got "
                             f"{sampler!r}")
    if len(problems) < 2:
        raise ParameterError("problem", f"model class selection compares at least two "
                             f"classes, got {len(problems)}")
    names = [p.name for p in problems]
    if len(set(names)) != len(names):
        raise ParameterError("problem", f"the classes must have distinct names, got {names}")
    out = []
    for p in problems:
        if not p.uncertain:
            raise ProblemError(f"class '{p.name}' has no uncertain parameters: its evidence "
                               "is its likelihood at fixed θ; give at least one a prior")
        try:
            r = identify(p, records, likelihood=likelihood, sampler=sampler, seed=seed,
                         case=case, columns=columns, same_name=False,
                         error_model=error_model)
        except ProblemError as e:
            raise ProblemError(f"class '{p.name}': {e}") from None
        fit, z = float(r.chains.mean_log_likelihood), float(r.chains.log_evidence)
        out.append(ClassEvidence(p.name, z, float(r.chains.log_evidence_se), fit, fit - z,
                                 stages=int(r.chains.stages), seconds=r.seconds))
        if progress:
            progress(1)
    logs = np.array([c.log_evidence for c in out])
    probs = np.exp(logs - logsumexp(logs))
    for c, q in zip(out, probs):
        c.probability = float(q)
    return out
