"""The θ to use: one value type for every verb that takes the uncertain parameters.

A verb is given its θ as one of

    Nominal()          every uncertain parameter at its `nominal` value
    Actual()           at its `actual` value (the "real building" of a co-simulation)
    Prior()            the problem's prior PDF p(θ) (eq. 25's integral over it)
    Draws(values)      given rows of θ, shape (n, N_θ), e.g. thinned posterior draws
    Posterior(record)  a posterior record's draws (``rbrc identify --out``)
    FittedGaussian     a Gaussian fitted to posterior draws (:mod:`rbrc_cosim.model.priors`)

and :func:`theta_of` turns what a user gives (one of these, a word ``nominal``,
``actual`` or ``prior``, a posterior file, an xarray posterior group or an array) into
one of them, with one error naming what the verb allows. In this package ``draws`` means
θ draws, always; a number of them is ``n_draws``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Union

import numpy as np

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.parameters import parameter_values, uncertain_vector
from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.model.problem import Problem

if TYPE_CHECKING:        # xarray loads when a posterior is read (a design need not)
    import xarray as xr


@dataclass(frozen=True)
class Nominal:
    """Every uncertain parameter at its nominal value."""
    label: ClassVar[str] = "nominal"

    def vector(self, problem: Problem) -> np.ndarray:
        return uncertain_vector(problem, parameter_values(problem, "nominal"))


@dataclass(frozen=True)
class Actual:
    """Every uncertain parameter at its actual value (the co-simulated structure)."""
    label: ClassVar[str] = "actual"

    def vector(self, problem: Problem) -> np.ndarray:
        return uncertain_vector(problem, parameter_values(problem, "actual"))


@dataclass(frozen=True)
class Prior:
    """The problem's prior PDF of θ."""
    label: ClassVar[str] = "prior"


@dataclass(frozen=True, eq=False)
class Draws:
    """Given θ draws, one per row (n, N_θ), in ``problem.uncertain`` order; ``unused``:
    the draws they were thinned from and do not hold (what a design on them can be
    checked on), if any."""
    values: np.ndarray
    label: str = "draws"
    unused: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "values", np.atleast_2d(np.asarray(self.values, float)))

    def __len__(self) -> int:
        return len(self.values)

    def thinned(self, n_draws: int | None) -> "Draws":
        """``n_draws`` rows evenly spaced over all of them (all when None or more)."""
        if n_draws is None or n_draws >= len(self):
            return self
        idx = np.linspace(0, len(self) - 1, n_draws).round().astype(int)
        rest = np.ones(len(self), bool)
        rest[idx] = False
        return Draws(self.values[idx], self.label, self.values[rest])


@dataclass(frozen=True, eq=False)
class Posterior:
    """A posterior record: dims (chain, draw) per uncertain parameter, as
    ``rbrc identify`` writes its ``posterior`` group."""
    dataset: xr.Dataset
    label: str = "posterior"

    @classmethod
    def read(cls, path, problem: Problem | None = None) -> "Posterior":
        return cls(load_posterior(path, problem), str(path))

    def draws(self, problem: Problem, n_draws: int | None = None) -> Draws:
        """Its draws flattened over the chains, thinned to ``n_draws`` evenly spaced."""
        return Draws(posterior_draws(self.dataset, problem.uncertain), self.label
                     ).thinned(n_draws)

    def fitted(self, problem: Problem) -> FittedGaussian:
        """The Gaussian of all its draws in the prior's standard coordinates."""
        return FittedGaussian.fit(PriorSet(problem), self.draws(problem).values)


Theta = Union[Nominal, Actual, Prior, Draws, Posterior, FittedGaussian]
WORDS = {"nominal": Nominal, "actual": Actual, "prior": Prior}
_SAYS = {Nominal: "'nominal'", Actual: "'actual'", Prior: "'prior'",
         Draws: "an array of θ draws", Posterior: "a posterior record (.nc)",
         FittedGaussian: "a FittedGaussian"}


def theta_of(value, problem: Problem, allowed: tuple[type, ...],
             field: str = "theta") -> Theta:
    """The θ that ``value`` names, if it is one of ``allowed``: a value of this module
    as it is, a word of :data:`WORDS`, a posterior file or dataset (checked against
    ``problem``), or an array of draws (n, N_θ). A ParameterError on ``field`` otherwise,
    naming what is allowed."""
    theta = _convert(value, problem, allowed, field)
    if not isinstance(theta, allowed):
        raise ParameterError(field, f"θ {_shown(value)} is not one this takes; give "
                             f"{_choices(allowed)}")
    if isinstance(theta, Prior) and not problem.uncertain:
        raise ParameterError(field, "θ from the prior needs uncertain parameters in the "
                             "problem")
    if isinstance(theta, Draws):
        n = len(problem.uncertain)
        if theta.values.ndim != 2 or theta.values.shape[1] != n or not len(theta):
            raise ParameterError(field, f"θ draws must be an array (n ≥ 1, {n}), got shape "
                                 f"{theta.values.shape}")
        if not np.all(np.isfinite(theta.values)):
            raise ParameterError(field, "θ draws must be finite numbers")
    return theta


def _convert(value, problem: Problem, allowed, field: str):
    if isinstance(value, (Nominal, Actual, Prior, Draws, Posterior, FittedGaussian)):
        return value
    if isinstance(value, str) and value in WORDS:
        return WORDS[value]()
    xr = sys.modules.get("xarray")      # not loaded: the value cannot be a dataset
    if xr is not None and isinstance(value, xr.Dataset):
        check_posterior(value, problem, "the posterior dataset")
        return Posterior(value, "the posterior dataset")
    if isinstance(value, (str, Path)):
        if Posterior not in allowed:
            raise ParameterError(field, f"θ {_shown(value)} is not one this takes; give "
                                 f"{_choices(allowed)}")
        if not str(value).strip():
            raise ParameterError(field, f"θ must be {_choices(allowed)}, got an empty "
                                 "string")
        return Posterior.read(value, problem)
    if isinstance(value, (np.ndarray, list, tuple)):
        try:
            return Draws(value)
        except (TypeError, ValueError):
            raise ParameterError(field, "θ draws must be an array of numbers (n, N_θ)") from None
    raise ParameterError(field, f"θ must be {_choices(allowed)}, got a "
                         f"{type(value).__name__}")


def _shown(value) -> str:
    return f"'{value}'" if isinstance(value, (str, Path)) else getattr(
        value, "label", type(value).__name__)


def _choices(allowed) -> str:
    says = [_SAYS[t] for t in allowed]
    return ", ".join(says[:-1]) + " or " + says[-1] if len(says) > 1 else says[0]


def load_posterior(path, problem: Problem | None = None) -> xr.Dataset:
    """The ``posterior`` group of a record, checked against ``problem`` when given."""
    from rbrc_cosim.io.records import open_dataset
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


def posterior_draws(post: xr.Dataset, names: list[str], n_draws: int | None = None
                    ) -> np.ndarray:
    """Thinned draws (n, N_θ), evenly spaced over the flattened chains."""
    missing = [k for k in names if k not in post]
    if missing:
        raise ProblemError(f"the posterior has no draws of {missing}")
    flat = np.stack([post[k].values.ravel() for k in names], axis=1)
    return Draws(flat).thinned(n_draws).values
