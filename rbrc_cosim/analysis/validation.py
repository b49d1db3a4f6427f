"""Brute-force checks of the designer's failure probabilities by Monte Carlo ensembles of
closed-loop co-simulations, run serially or on a Dask cluster.

The designer rests on two approximations: Rice's out-crossing rate with a Poisson
assumption for the first passage (eqs. 22–24), and the asymptotic expansion of the integral
over θ (eq. 28). Here each sample draws θ (from the prior, from posterior draws, or the
actual structure) and its own excitation and noise, co-simulates the controlled case (FMUs),
and records the first time each quantity crossed its threshold. A warm-up before the
counted interval makes the response stationary, as Rice's formula assumes.

Every sample is seeded by (seed, index) alone, so results do not depend on the number of
workers or the chunking.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import xarray as xr

from rbrc_cosim.reliability.failure import first_crossing
from rbrc_cosim.cost import check_span, check_work
from rbrc_cosim.cosim.excitation import ground_motion
from rbrc_cosim.cosim.run import run_plant
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.executor import Executor
from rbrc_cosim.io.records import provenance
from rbrc_cosim.model.parameters import Theta, parameter_values, uncertain_vector
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Actual, Draws, Posterior, Prior, theta_of
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.first_passage import discrete_first_passage, vanmarcke_pf

MAX_SAMPLE_STEPS = 1e7   # control steps of one ensemble sample (its record is kept in memory)
ThetaSource = Literal["prior", "actual", "draws"]   # where each sample's θ comes from


@dataclass(frozen=True)
class EnsembleSpec:
    """Everything a worker needs for its samples (picklable)."""

    problem: Problem
    controller: Controller
    theta: ThetaSource
    draws: np.ndarray | None
    seed: int
    duration: float
    warmup: float
    vanmarcke: bool = True


def _theta(spec: EnsembleSpec, rng: np.random.Generator) -> Theta:
    if spec.theta == "prior":
        return PriorSet(spec.problem).sample(1, rng)[0]
    if spec.theta == "draws":
        return spec.draws[rng.integers(len(spec.draws))]
    return uncertain_vector(spec.problem, parameter_values(spec.problem, "actual"))


def run_sample(spec: EnsembleSpec, index: int, cond: ConditionalModel | None = None) -> dict:
    """One co-simulation: θ, first-passage times per quantity, and the designer's P(F|θ)."""
    problem = spec.problem
    rng = np.random.default_rng([spec.seed, index])
    theta = _theta(spec, rng)
    controller = spec.controller
    cond = cond or ConditionalModel(problem, controller.layout)
    full = cond.family.values_at(theta)
    dt = problem.dt
    n_warm = int(round(spec.warmup / dt))
    n_steps = n_warm + int(round(spec.duration / dt))
    gm = ground_motion(problem, full, "white", n_steps, rng)
    noise = {s.name: s.noise_std * rng.standard_normal(n_steps) for s in problem.sensors}
    gains = controller.gains
    run, plant = run_plant(problem, full, "controlled",
                           controller if controller.feeds_back else None, gm.all_directions,
                           noise)
    q = run.quantities
    first = np.full(len(problem.quantities), np.nan)
    peak = np.full(len(problem.quantities), np.nan)
    u = np.asarray(run.command)[n_warm:]
    for j, qq in enumerate(problem.quantities):
        x = q[qq.name][n_warm:]
        peak[j] = np.max(np.abs(x)) if x.size else np.nan
        first[j] = first_crossing(x, qq.threshold, dt)
    failed = bool(run.diverged or np.isfinite(first).any())
    ev = cond.evaluate(theta, gains)
    pf_vm = (vanmarcke_pf(cond.closed_loop(theta, gains), cond.thresholds, spec.duration)
             if spec.vanmarcke else float("nan"))
    return {"index": index, "theta": theta, "first_passage": first, "failed": failed,
            "diverged": bool(run.diverged), "pf_rice": ev.pf if ev.stable else 1.0,
            "peak": peak, "command_rms": float(np.sqrt(np.mean(u**2))) if u.size else np.nan,
            "command_peak": float(np.max(np.abs(u))) if u.size else np.nan,
            "pf_vanmarcke": pf_vm}


def run_chunk(spec: EnsembleSpec, indices: list[int]) -> list[dict]:
    cond = ConditionalModel(spec.problem, spec.controller.layout)
    return [run_sample(spec, i, cond) for i in indices]


def conditional_chunk(problem: Problem, controller: Controller, thetas: np.ndarray):
    """P(F|θ) (eq. 24) for a block of θ: the sampling estimator of eq. (25) in parallel."""
    cond = ConditionalModel(problem, controller.layout)
    return np.array([ev.pf for ev in cond.evaluate_many(thetas, controller.gains)])


def _chunks(n: int, size: int) -> list[list[int]]:
    return [list(range(i, min(i + size, n))) for i in range(0, n, size)]


def validate(problem: Problem, controller: Controller, *, samples: int = 1000,
             duration: float | None = None, warmup: float = 20.0,
             theta: Prior | Actual | Draws | Posterior | str = "prior", seed: int = 0,
             workers: int = 0, scheduler: str | None = None, chunk: int | None = None,
             lyapunov_samples: int = 0, poisson_check: bool = True,
             progress: Progress | None = None,
             executor: Executor | None = None) -> xr.Dataset:
    """Monte Carlo first-passage P(F) beside the designer's estimates (one dataset);
    ``progress(1)`` after each chunk of samples. The controller's design values are
    applied to the problem first.

    Parameters
    ----------
    problem : Problem
    controller : Controller
    samples : int
        Co-simulations, each with its own θ, excitation and noise, seeded by (seed, i).
    theta : Prior, Actual, Draws or Posterior (or "prior", "actual", a posterior file)
        Where each sample's θ comes from (:mod:`rbrc_cosim.model.uncertainty`): drawn
        from the prior, the actual structure, or a row of the draws picked at random.
    workers : int
        Dask worker processes (0: serially here); the numbers do not depend on it.

    Returns
    -------
    xarray.Dataset
        Per sample the first-passage times, peaks and the designer's P(F|θ); the Monte
        Carlo P(F) with its s.e. beside Rice's, Vanmarcke's, eq. (28)'s and the exact
        discrete first passage.

    Raises
    ------
    ParameterError
        Fewer than one sample, or θ from a source other than the prior, the actual
        structure, given draws or a posterior.
    ProblemError
        An FMU that fails during a sample (named, with its call).

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> ds = r.validate(p, r.Controller.of(p, "C2"), samples=200)       # doctest: +SKIP
    >>> float(ds["pf_monte_carlo"]), float(ds["pf_asymptotic"])         # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    if samples < 1:
        raise ParameterError("samples", f"the number of samples must be ≥ 1, got {samples}")
    source = theta_of(theta, problem, (Prior, Actual, Draws, Posterior))
    if isinstance(source, Posterior):
        source = source.draws(problem)
    mode, draws = ((source.label, None) if not isinstance(source, Draws)
                   else ("draws", source.values))
    duration = problem.duration if duration is None else float(duration)
    steps = check_span(problem.dt, duration, float(warmup), MAX_SAMPLE_STEPS)
    check_work("samples", samples, steps, "the ensemble")
    layout, gains = controller.layout, controller.gains
    spec = EnsembleSpec(problem, controller, mode, draws, seed, duration, warmup,
                        vanmarcke=poisson_check)
    own = executor is None
    ex = executor or Executor(workers, scheduler)
    try:
        n_workers = max(1, len(ex.client.scheduler_info()["workers"])) if ex.client else 1
        size = chunk or max(1, min(50, math.ceil(samples / (8 * n_workers))))
        parts = ex.map(run_chunk, [(spec, c) for c in _chunks(samples, size)], progress)
        lyap = None
        if lyapunov_samples:
            rng = np.random.default_rng([seed, 2**31 - 1])
            thetas = PriorSet(problem).sample(lyapunov_samples, rng)
            blocks = [thetas[i:i + 200] for i in range(0, lyapunov_samples, 200)]
            lyap = np.concatenate(ex.map(conditional_chunk,
                                         [(problem, controller, b) for b in blocks]))
    except BaseException as e:
        if own:
            ex.close(abandon=isinstance(e, KeyboardInterrupt))
        raise
    if own:
        ex.close()
    results = sorted((r for part in parts for r in part), key=lambda r: r["index"])
    # the exact first passage of the designer's discrete model over the same θ draws:
    # what the Poisson assumption alone gets wrong
    discrete = None
    if poisson_check:
        cond = ConditionalModel(problem, layout)
        thetas = np.array([r["theta"] for r in results])
        per = max(1, math.ceil(5000 / len(thetas)))
        discrete = discrete_first_passage(cond, thetas, gains, duration,
                                          np.random.default_rng([seed, 2**31 - 2]), per)
    return _dataset(problem, controller, spec, results, lyap, discrete)


def _dataset(problem, controller, spec, results, lyap, discrete) -> xr.Dataset:
    gains = controller.gains
    names = [q.name for q in problem.quantities]
    n = len(results)
    first = np.array([r["first_passage"] for r in results])
    failed = np.array([r["failed"] for r in results], dtype=np.int8)
    diverged = np.array([r["diverged"] for r in results], dtype=np.int8)
    pf_rice_i = np.array([r["pf_rice"] for r in results])
    pf_vm_i = np.array([r["pf_vanmarcke"] for r in results])
    thetas = np.array([r["theta"] for r in results]).reshape(n, len(problem.uncertain))
    p = failed.mean()
    se = math.sqrt(max(p * (1 - p), 1.0 / n) / n) if n > 1 else float("nan")
    per_q = np.isfinite(first).mean(0)
    per_q_se = np.sqrt(np.maximum(per_q * (1 - per_q), 1.0 / n) / n)
    pf_rice = float(pf_rice_i.mean())
    pf_rice_se = float(pf_rice_i.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    pf_asym = None
    if spec.theta == "prior":
        pf_asym = robust_model(problem, controller.layout).laplace(gains).pf
    elif spec.theta == "actual":
        pf_asym = pf_rice           # a single θ: nothing to integrate
    data = {
        "first_passage_time": (("sample", "quantity"), first,
                               {"long_name": "first time |q| > threshold after the warm-up "
                                             "(NaN: none)", "units": "s"}),
        "failed": (("sample",), failed, {"long_name": "1 where any quantity crossed or the run "
                                                      "diverged"}),
        "diverged": (("sample",), diverged, {"long_name": "1 where the run diverged"}),
        "pf_rice_sample": (("sample",), pf_rice_i, {"long_name": "designer's P(F|θ_i), eq. 24"}),
        "pf_vanmarcke_sample": (("sample",), pf_vm_i,
                                {"long_name": "P(F|θ_i) with Vanmarcke's clumping correction"}),
        "theta": (("sample", "parameter"), thetas),
        "peak": (("sample", "quantity"), np.array([r["peak"] for r in results]),
                 {"long_name": "largest |q| after the warm-up"}),
        "command_rms": (("sample",), np.array([r["command_rms"] for r in results]),
                        {"long_name": "RMS of the command u after the warm-up"}),
        "command_peak": (("sample",), np.array([r["command_peak"] for r in results]),
                         {"long_name": "largest |u| after the warm-up"}),
        "pf_quantity": (("quantity",), per_q, {"long_name": "Monte Carlo P(F_i)"}),
        "pf_quantity_se": (("quantity",), per_q_se),
    }
    scalars = {"pf_monte_carlo": float(p), "pf_monte_carlo_se": se, "pf_rice": pf_rice,
               "pf_rice_se": pf_rice_se,
               "pf_vanmarcke": float(pf_vm_i.mean()) if spec.vanmarcke else float("nan"),
               "pf_asymptotic": float("nan") if pf_asym is None else float(pf_asym)}
    if discrete is not None:
        pd = float(discrete.mean())
        scalars["pf_discrete"] = pd
        scalars["pf_discrete_se"] = math.sqrt(max(pd * (1 - pd), 1.0 / len(discrete)) / len(discrete))
    if lyap is not None:
        scalars["pf_sampling"] = float(lyap.mean())
        scalars["pf_sampling_cov"] = float(lyap.std(ddof=1) / math.sqrt(len(lyap)) / lyap.mean())
    for k, v in scalars.items():
        data[k] = ((), v)
    return xr.Dataset(data, coords={"sample": np.arange(n), "quantity": names,
                                    "parameter": problem.uncertain},
                      attrs=provenance(kind="validation", problem=problem.name,
                                       controller=controller.name, gains=gains.tolist(),
                                       theta=spec.theta, seed=int(spec.seed),
                                       duration=float(spec.duration),
                                       warmup=float(spec.warmup), samples=n))


def report(ds: xr.Dataset) -> dict:
    """The figures of a validation dataset, for --json and the table."""
    get = lambda k: float(ds[k]) if k in ds else None  # noqa: E731
    out = {k: get(k) for k in ("pf_monte_carlo", "pf_monte_carlo_se", "pf_rice", "pf_rice_se",
                               "pf_vanmarcke", "pf_discrete", "pf_discrete_se", "pf_asymptotic",
                               "pf_sampling", "pf_sampling_cov")}
    for k in list(out):
        if out[k] is not None and not math.isfinite(out[k]):
            out[k] = None
    mc = out["pf_monte_carlo"]
    out["ratio_rice"] = out["pf_rice"] / mc if mc else None
    out["ratio_asymptotic"] = (out["pf_asymptotic"] / mc if mc and out["pf_asymptotic"]
                               else None)
    out["quantities"] = {q: {"pf_monte_carlo": float(ds["pf_quantity"].sel(quantity=q)),
                             "se": float(ds["pf_quantity_se"].sel(quantity=q))}
                         for q in ds["quantity"].values.tolist()}
    out["samples"] = int(ds.sizes["sample"])
    out["diverged"] = int(ds["diverged"].sum())
    return out


@dataclass
class ValidationReport:
    """The figures of a validation record (:func:`report`) for one controller, and the
    ratios of each estimate to the Monte Carlo first-passage probability."""

    problem: str
    controller: Controller
    theta: str                       # prior, actual, or the posterior file
    figures: dict

    @classmethod
    def of(cls, ds: xr.Dataset, problem: Problem, controller: Controller,
           theta: str) -> "ValidationReport":
        return cls(problem.name, controller, theta, report(ds))

    def ratio(self, key: str) -> float | None:
        """An estimate over the Monte Carlo P(F) (None where either is missing or 0)."""
        mc, x = self.figures["pf_monte_carlo"], self.figures.get(key)
        return x / mc if mc and x else None

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc validate`` (without the written file)."""
        return self.figures | {"problem": self.problem, "controller": self.controller.name,
                               "gains": self.controller.gains.tolist(), "theta": self.theta}
