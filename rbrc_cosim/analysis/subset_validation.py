"""``rbrc validate --method subset``: the first-passage P(F) of the co-simulated closed loop
by subset simulation (:mod:`rbrc_cosim.reliability.subset`), for failure probabilities
that direct Monte Carlo cannot reach.

The random inputs, all standard normal: θ in the prior's standard coordinates (none with
the actual structure), the excitation's white-noise sequence over the warm-up and the
counted interval, and each sensor's noise sequence. The response ratio is
Y = max_q max_{t in T} |q(t)| / b_q over the counted interval T (a diverged run: +inf), so
that F = {Y ≥ 1} is the first-passage failure of ``rbrc validate``'s Monte Carlo.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import xarray as xr

from rbrc_cosim.reliability.failure import peak_ratio
from rbrc_cosim.cosim.excitation import shaped
from rbrc_cosim.cosim.run import run_plant
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.io.records import provenance
from rbrc_cosim.model.parameters import parameter_values, uncertain_vector
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.problem import KanaiTajimi, Problem
from rbrc_cosim.model.uncertainty import Actual, Prior, theta_of
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.subset import subset_simulation


@dataclass(frozen=True)
class CosimRatio:
    """Y(u) of the closed-loop co-simulation (module docstring); picklable."""

    problem: Problem
    controller: Controller
    theta: str                 # "prior" or "actual"
    duration: float
    warmup: float

    @cached_property
    def cond(self) -> ConditionalModel:
        return ConditionalModel(self.problem, self.controller.layout)

    @cached_property
    def prior(self) -> PriorSet:
        return PriorSet(self.problem)

    @cached_property
    def actual(self) -> np.ndarray:
        return uncertain_vector(self.problem, parameter_values(self.problem, "actual"))

    @property
    def n_theta(self) -> int:
        return len(self.problem.uncertain) if self.theta == "prior" else 0

    @property
    def steps(self) -> tuple[int, int]:
        dt = self.problem.dt
        return int(round(self.warmup / dt)), int(round((self.warmup + self.duration) / dt))

    @property
    def dim(self) -> int:
        return self.n_theta + self.steps[1] * (len(self.problem.directions)
                                               + len(self.problem.sensors))

    def __call__(self, u: np.ndarray) -> float:
        p = self.problem
        n_warm, n = self.steps
        nt = self.n_theta
        theta = self.prior.from_standard(u[None, :nt])[0] if nt else self.actual
        values = self.cond.family.values_at(theta)
        nd = len(p.directions)        # a block of u per shaking direction, then per sensor
        ag = np.column_stack([
            shaped(p, values, "kanai-tajimi" if isinstance(p.excitation_for(d), KanaiTajimi)
                   else "white", u[nt + n * i:nt + n * (i + 1)], d)
            for i, d in enumerate(p.directions)])
        noise = {s.name: s.noise_std * u[nt + n * (j + nd):nt + n * (j + nd + 1)]
                 for j, s in enumerate(p.sensors)}
        run, plant = run_plant(p, values, "controlled",
                               self.controller if self.controller.feeds_back else None,
                               ag, noise)
        if run.diverged:
            return float("inf")
        q = run.quantities
        return max(peak_ratio(q[qq.name][n_warm:], qq.threshold) for qq in p.quantities
                   if qq.name in q)


def validate_subset(problem: Problem, controller: Controller, *, per_level: int = 500,
                    level_probability: float = 0.1, theta: Prior | Actual | str = "prior",
                    duration: float | None = None, warmup: float = 20.0, seed: int = 0,
                    workers: int = 0, scheduler: str | None = None,
                    progress: Progress | None = None) -> xr.Dataset:
    """Subset simulation of the co-simulated first passage, beside the designer's P(F)
    (the controller's design values applied to the problem first).

    Parameters
    ----------
    problem : Problem
    controller : Controller
    per_level : int
        Samples per level.
    level_probability : float
        p₀, each level's conditional probability.
    theta : Prior or Actual (or "prior", "actual")
        θ drawn from the prior as part of each sample, or the actual structure.

    Returns
    -------
    xarray.Dataset
        The levels' thresholds and probabilities; attributes ``pf``, ``cov``,
        ``evaluations`` and the designer's ``designer_pf``.

    Raises
    ------
    ParameterError
        θ from a source other than the prior or the actual structure.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> ds = r.validate_subset(p, r.Controller.of(p, "C3"))            # doctest: +SKIP
    >>> ds.attrs["pf"], ds.attrs["cov"]                                  # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    from rbrc_cosim.analysis.validation import Executor
    from rbrc_cosim.designer.optimiser import robust_model
    theta = theta_of(theta, problem, (Prior, Actual)).label
    from rbrc_cosim.cost import check_span, check_work
    from rbrc_cosim.analysis.validation import MAX_SAMPLE_STEPS
    duration = problem.duration if duration is None else float(duration)
    steps = check_span(problem.dt, duration, float(warmup), MAX_SAMPLE_STEPS)
    # the first level alone: the number of levels is not known before the run
    check_work("per_level", per_level, steps, "one level of the subset simulation")
    g = CosimRatio(problem, controller, theta, duration, warmup)
    with Executor(workers, scheduler) as ex:
        res = subset_simulation(g, g.dim, per_level=per_level,
                                level_probability=level_probability, seed=seed,
                                map_fn=lambda fn, args: ex.map(fn, args), progress=progress)
    over_t = problem.model_copy(update={"duration": duration})   # the designer's T
    cond = ConditionalModel(over_t, controller.layout)
    if theta == "actual":
        designer = cond.evaluate(cond.family.actual_theta(), controller.gains).pf
    else:
        designer = robust_model(over_t, controller.layout).laplace(controller.gains).pf
    lv = ("level",)
    return xr.Dataset(
        {"threshold": (lv, res.thresholds, {"long_name": "intermediate threshold b_j of Y"}),
         "level_probability": (lv, res.level_probabilities),
         "level_cov": (lv, res.level_covs),
         "max_ratio": (lv, res.max_ratio, {"long_name": "largest Y among the level's "
                                                         "samples"}),
         "acceptance": (("conditional_level",), res.acceptance,
                        {"long_name": "accepted candidates / proposals per chain step"})},
        coords={"level": np.arange(len(res.thresholds)),
                "conditional_level": np.arange(1, len(res.acceptance) + 1)},
        attrs=provenance(kind="subset-validation", problem=problem.name,
                         controller=controller.name, gains=controller.gains.tolist(),
                         theta=theta, seed=int(seed), duration=duration, warmup=warmup,
                         per_level=per_level, level_probability_p0=level_probability,
                         pf=res.pf, cov=res.cov, evaluations=res.evaluations,
                         dimension=g.dim, designer_pf=float(designer)))


def subset_report(ds: xr.Dataset) -> dict:
    a = ds.attrs
    return {"method": "subset", "problem": a["problem"], "controller": a["controller"],
            "theta": a["theta"], "pf": float(a["pf"]), "cov": float(a["cov"]),
            "designer_pf": float(a["designer_pf"]), "evaluations": int(a["evaluations"]),
            "dimension": int(a["dimension"]), "per_level": int(a["per_level"]),
            "thresholds": ds["threshold"].values.tolist(),
            "acceptance": ds["acceptance"].values.tolist()}
