"""A sampler and its settings as one value, the way emcee takes its moves: :class:`Emcee`
(the ensemble from the MAP point) or :class:`Tmcmc` (transitional MCMC from the prior),
passed to :func:`~identification.identify.identify`, :func:`~identification.selection.select`
and :func:`~rbrc_cosim.analysis.calibration.calibrate`. Each checks its numbers when it is
made; the identification asks it what it costs (:meth:`evaluations`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rbrc_cosim.errors import ParameterError


def _at_least(name: str, value, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ParameterError(name, f"`{name}` must be an integer ≥ {low}, got {value!r}")


@dataclass(frozen=True)
class Emcee:
    """emcee's affine-invariant ensemble in the prior's standard coordinates, started about
    the MAP point: ``walkers`` chains of ``steps`` steps, the first ``burn`` (default: a
    quarter) discarded; ``checkpoint``: an HDF5 file the chain is saved to and resumed
    from.

    Parameters
    ----------
    walkers, steps : int
        The ensemble: at least 2 walkers (and twice the parameters, checked when it runs),
        at least 10 steps.
    burn : int, optional
        Steps discarded at the start of each chain, fewer than ``steps``.
    checkpoint : path, optional
        The chain's HDF5 checkpoint; a run of the same record and settings resumes it.

    Raises
    ------
    ParameterError
        A count that is not an integer or below its least value.

    Examples
    --------
    >>> from identification.settings import Emcee
    >>> Emcee(walkers=16, steps=400).evaluations()
    6400
    """

    walkers: int = 32
    steps: int = 2000
    burn: int | None = None
    checkpoint: str | Path | None = None
    name: ClassVar[str] = "emcee"

    def __post_init__(self):
        _at_least("walkers", self.walkers, 2)
        _at_least("steps", self.steps, 10)
        if self.burn is not None:           # fewer than the steps: checked by the sampler
            _at_least("burn", self.burn, 0)

    def evaluations(self) -> int:
        """Likelihood evaluations of the chain (the MAP search's are not counted)."""
        return self.walkers * self.steps


@dataclass(frozen=True)
class Tmcmc:
    """Transitional MCMC from the prior (Ching & Chen 2007): ``samples`` per stage, each
    moved by ``chain_steps`` Metropolis steps per stage; the likelihood's batches on
    ``workers`` Dask processes (0: here; the numbers do not depend on it). Also gives the
    log evidence.

    Parameters
    ----------
    samples : int
        Samples per stage, at least 10.
    chain_steps : int
        Metropolis steps per sample and stage (more in many dimensions: with 20, 20
        parameters come out a few % narrow).
    workers : int
        Dask processes for the likelihood's batches.

    Raises
    ------
    ParameterError
        A count that is not an integer or below its least value.

    Examples
    --------
    >>> from identification.settings import Tmcmc
    >>> Tmcmc(samples=500, chain_steps=40).evaluations()
    20500
    """

    samples: int = 1000
    chain_steps: int = 20
    workers: int = 0
    name: ClassVar[str] = "tmcmc"

    def __post_init__(self):
        _at_least("samples", self.samples, 10)
        _at_least("chain_steps", self.chain_steps, 1)
        _at_least("workers", self.workers, 0)

    def evaluations(self) -> int:
        """Likelihood evaluations of one stage, the least a run costs (its number of
        stages is known only as it runs)."""
        return self.samples * (self.chain_steps + 1)


SAMPLERS = {"emcee": Emcee, "tmcmc": Tmcmc}


def sampler_named(name: str, **settings) -> Emcee | Tmcmc:
    """The sampler ``name`` (``emcee`` or ``tmcmc``) with those of ``settings`` it takes
    (the CLI's option group gives them all)."""
    if name not in SAMPLERS:
        raise ParameterError("sampler", f"the sampler must be one of {', '.join(SAMPLERS)}, "
                             f"got '{name}'")
    kind = SAMPLERS[name]
    fields = kind.__dataclass_fields__
    return kind(**{k: v for k, v in settings.items() if k in fields and v is not None})
