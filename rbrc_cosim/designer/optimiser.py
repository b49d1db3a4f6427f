"""Optimal robust controller design (§3): the gains G_p of eq. (12) minimising P(F|Θ).

The objective is ln P(F|Θ) by the asymptotic formula (eq. 28, expanded about each failure
mode's design point and summed: :mod:`robust`), minimised by BFGS with its
exact gradient (:meth:`RobustModel.laplace_gradient`). Robustness of the search:

- it works in ln(-ln(1 - P(F|Θ))), which is ln P for small P and the log of the
  expected number of out-crossings where P → 1: well scaled from 1 - 1e-10 to 1e-10;
- it starts from several points (all gains zero, which is the stable passive AMD, and
  random points shrunk until stable at the nominal θ), runs a few iterations from each and
  continues the best two (judged with fresh design-point searches) to convergence;
- an unstable closed loop at the design point counts as P(F) = 1, so the line search
  backs away from it; the returned gains are checked stable at the nominal θ and at
  the design point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.integral import Integral, over_label, routed
from rbrc_cosim.designer.gain_search import _Basin, Step, _curvature, _GainSearch
from rbrc_cosim.designer.stability import Support, SupportStability
from rbrc_cosim.designer.sampling_check import DRAWS, SamplingCheck, whole_number, checked
from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Draws, Posterior, Prior
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.conditional import CRITERIA, ConditionalModel, Criterion
from rbrc_cosim.reliability.discrete import Layout, controller_law
from rbrc_cosim.reliability.robust import RobustModel, RobustResult, average


@dataclass
class Design:
    """The result of :func:`design`: the controller, P(F|Θ), design point and history."""

    problem: Problem
    controller: Controller
    robust: RobustResult
    seconds: float
    history: list[Step] = field(default_factory=list)
    starts: int = 1
    over: str = "prior"     # what P(F|Θ) integrates over: "prior", "prior draws" (the
                            # sampling route), "posterior draws" or "posterior gaussian"
                            # (eq. 28 with a Gaussian fitted to them)
    check: "SamplingCheck | None" = None   # the final gains on fresh draws
    criterion: Criterion = "rice"          # the first passage of P(F|θ): eq. (24), or
                                           # Vanmarcke's correction (:mod:`clumping`)
    support: Support | None = None         # stability over the support (:mod:`stability`)
    sso: dict | None = None                # the subset search that found the start

    @property
    def gains(self) -> np.ndarray:
        return self.controller.gains

    @property
    def layout(self) -> Layout:
        return self.controller.layout

    @property
    def design_values(self) -> dict[str, float]:
        return self.controller.design_values

    @property
    def pf(self) -> float:
        return self.robust.pf

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc design`` (eq. 28, or the sampling route with
        its ``over``, ``cov`` and ``draws``; ``check``: the sampling check) or ``rbrc
        redesign`` (an average over posterior draws)."""
        G = self.layout.gain_matrices(self.gains)
        by_lag = [G[p, 0].tolist() for p in self.layout.lags]
        base = {"problem": self.problem.name, "controller": self.controller.name,
                "gains": by_lag, "criterion": self.criterion}
        check = {"check": self.check.to_dict()} if self.check is not None else {}
        if self.support is not None:
            check["stability"] = self.support.to_dict()
        if self.sso is not None:
            check["sso"] = self.sso
        if self.robust.method == "average" and self.over == "posterior draws":
            return base | {"pf_robust": self.pf, "cov": self.robust.cov, "draws": self.robust.n,
                           "seconds": self.seconds} | check
        dp = self.robust.design_point
        point = dict(zip(self.problem.uncertain, dp.theta.tolist())) if dp is not None else {}
        out = base | {"lags": list(self.layout.lags), "sensors": list(self.layout.sensors),
                      "pf_robust": self.pf, "design_point": point, "seconds": self.seconds,
                      "design_parameters": self.design_values}
        if self.robust.method == "average":       # the sampling route
            out |= {"over": self.over, "cov": self.robust.cov, "draws": self.robust.n}
        out |= check
        return out | ({"method": "asymptotic"} if self.over == "posterior gaussian" else {})


def gain_scale(problem: Problem, model: ConditionalModel) -> np.ndarray:
    """A typical magnitude of each free gain: the first modal ω² of the nominal structure,
    times 0.1 (a force per unit mass that is a tenth of the stiffness force per unit
    displacement). A brace's gains (an [[actuators]] entry's row of G_p) are that force on
    the mean shaken mass m̄ = rᵀMr / (DOFs the ground shakes) per unit of its command,
    0.1 ω₁² m̄ / κ_j: a frame of 40 t floors and κ = 1 kN needs gains a thousand times
    larger than Example 1's, and BFGS started at that scale finds them."""
    plant = model.family.at(model.family.nominal_theta())
    lam = np.linalg.eigvals(np.real(plant.A))
    w1 = np.min(np.abs(lam[np.abs(lam) > 1e-9]))
    layout = model.layout
    scale = np.full(layout.n_free, 0.1 * w1**2)
    if problem.actuators and not layout.dynamic:
        lin = problem.structure.model
        mbar = lin.shaken_mass / max(1, int(np.count_nonzero(lin.r)))
        kappa = {a.name: a.force_per_command for a in problem.actuators}
        rows = [layout.outputs[u] for _ in layout.lags for u, _ in layout.free_entries()]
        scale *= np.array([mbar / kappa[a] if a in kappa else 1.0 for a in rows])
    return scale


def robust_model(problem: Problem, layout: Layout, by_mode: bool = True,
                 density: FittedGaussian | None = None,
                 criterion: Criterion = "rice") -> RobustModel:
    """P(F|Θ) of a controller layout; ``by_mode=False``: eq. (28) as printed, one expansion
    of P(F|θ) about one design point; ``density``: a Gaussian fitted to a posterior in
    place of the prior (the asymptotic redesign); ``criterion``: the first passage of
    P(F|θ), Rice's (eq. 24) or Vanmarcke's (:mod:`~rbrc_cosim.reliability.clumping`)."""
    return RobustModel(ConditionalModel(problem, layout, criterion),
                       density or PriorSet(problem), by_mode=by_mode)


def _optimised(problem: Problem, controller: str, over: Integral, *, starts: int,
               initial, **options) -> Design:
    """:func:`optimise_gains`, by :mod:`continuation` where the memory is long: each
    stage from the previous stage's optimum (the first from ``initial``, with ``starts``
    starts), the configuration's own layout last."""
    from rbrc_cosim.designer import continuation
    layouts = continuation.stages(controller_law(problem, controller))
    d, history, seconds = None, [], 0.0
    for layout in layouts:
        start = initial if d is None else continuation.padded(d.gains, layout)
        d = optimise_gains(problem, controller, starts=starts if d is None else 1,
                           draws=over.draws, density=over.density, initial=start,
                           layout=layout, **options)
        history, seconds = history + d.history, seconds + d.seconds
    d.over, d.starts, d.seconds = over.over, starts, seconds
    # every stage's evaluations, a shorter stage's gains padded with the zeros they stand for
    d.history = [Step(h.start, h.log_pf, continuation.padded(h.gains, layouts[-1]))
                 for h in history]
    return d


def design(problem: Problem, controller: str, *, starts: int = 3, seed: int = 0,
           theta: Prior | Draws | Posterior | FittedGaussian | str = "prior",
           integral: str = "laplace", n_draws: int = 1000, check_draws: int = DRAWS,
           criterion: Criterion = "rice", box: float = 20.0, initial=None,
           progress: Progress | None = None, **options) -> Design:
    """Minimise ln P(F|Θ) over the free gains of the configuration ``controller`` and over
    the problem's design parameters (those with a `design` range, e.g. a filter cut-off).

    Design parameters are searched in an outer loop (bounded Brent for one, bounded
    Nelder–Mead for several), each trial value with the gains optimised by
    :func:`optimise_gains`, warm-started from the best gains so far. A configuration with
    more than four lags is designed by continuation in the number of lags
    (:mod:`rbrc_cosim.designer.continuation`).

    Parameters
    ----------
    problem : Problem
        The problem (:func:`rbrc_cosim.load_problem`).
    controller : str
        The name of one of its ``[controllers]`` configurations (eq. 12).
    starts : int
        Optimiser starts (the zero gains first, then random ones of ``seed``).
    seed : int
        Seed of the random starts and of the sampling route's draws.
    theta : Prior, Draws, Posterior or FittedGaussian (or "prior", a posterior file)
        The θ that P(F|Θ) integrates over (:mod:`rbrc_cosim.model.uncertainty`): eq. (28)
        over the prior; the average of P(F|θ) over given draws (n, N_θ) or over all of a
        posterior's (eq. 25 with the posterior; thin with ``Posterior.draws(problem, n)``);
        eq. (28) over a Gaussian fitted to posterior draws.
    integral : "laplace", "sampling" or "sso"
        The route of P(F|Θ) over the prior (or a fitted Gaussian): the asymptotic
        expansion of eq. (28), the paper's; or the average of P(F|θ) over ``n_draws``
        draws of it, the same draws for every gain (eq. 25 by sampling, which sees an
        unstable region of θ that the expansion cannot: an unstable loop at a draw counts
        as P(F|θ) = 1); or "sso", stochastic subset optimisation (Taflanidis & Beck 2008:
        :mod:`~rbrc_cosim.designer.subset_optimisation`) over the box |g_i| ≤ ``box``
        s_i of at most 6 free gains, neither eq. (28) nor a gradient, its final box's
        centre then polished by the sampling route (one start).
    n_draws : int
        Draws of the sampling route.
    criterion : "rice" or "vanmarcke"
        The first passage of P(F|θ): Rice's Poisson out-crossings (eq. 24), the paper's;
        or Vanmarcke's clumping correction on the discrete loop's spectral moments
        (:mod:`~rbrc_cosim.reliability.clumping`), lower where the response is narrow-band.
        Both have exact gradients. The exact discrete first passage has none (it is
        sampled): judge a design by it with ``rbrc evaluate --first-passage discrete``.
    check_draws : int
        Fresh draws of the same θ on which the final gains are checked
        (:mod:`rbrc_cosim.designer.sampling_check`); 0: no check. A disagreement beyond
        3 s.e. (and 10 % for eq. 28), or any unstable draw, is logged as a warning; the
        check is ``Design.check``.
    progress : callable, optional
        ``progress(n)`` after n objective evaluations.

    Returns
    -------
    Design
        The :class:`~rbrc_cosim.designer.controller.Controller` with its gains and design
        values, P(F|Θ) with its design point, its sampling check, and the optimiser's
        history.

    Raises
    ------
    ProblemError
        An unknown configuration, or a problem without uncertain parameters.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> d = r.design(r.load_problem("four-storey"), "C2")     # doctest: +SKIP
    >>> d.pf, d.gains                                        # doctest: +SKIP
    """
    t0 = time.perf_counter()
    whole_number("check_draws", check_draws)        # before the work, not after it
    if criterion not in CRITERIA:
        raise ParameterError("criterion", f"'{criterion}' is not a design criterion; give "
                             f"{' or '.join(CRITERIA)} (the discrete first passage is "
                             "sampled and has no gradient: check a design by it with "
                             "`rbrc evaluate --first-passage discrete`)")
    options["criterion"] = criterion
    if integral not in ROUTES:
        raise ParameterError("integral", f"'{integral}' is not a route of P(F|Θ); give "
                             f"{', '.join(ROUTES)}")
    over = routed(problem, theta, "sampling" if integral == "sso" else integral, n_draws,
                  seed)
    sso = None
    if integral == "sso":
        from rbrc_cosim.designer.subset_optimisation import sso_start
        cond = robust_model(problem, controller_law(problem, controller),
                            criterion=criterion).cond
        stages, initial = sso_start(cond, gain_scale(problem, cond), over, box, seed,
                                    progress)
        starts = 1
        sso = {"box": box, "centre": initial.tolist(),
               "stages": [st.to_dict() for st in stages]}
    names = problem.designed_for(controller)
    if not names:
        d = _optimised(problem, controller, over, starts=starts, seed=seed, initial=initial,
                       progress=progress, **options)
        d.sso = sso
        d.seconds = time.perf_counter() - t0        # the subset search's with it
        return checked(explained(d), over, check_draws, seed)
    lo = np.array([problem.parameters[n].design.lower for n in names])
    hi = np.array([problem.parameters[n].design.upper for n in names])
    best: dict = {}

    def inner(values) -> float:
        values = np.clip(np.asarray(values, dtype=float), lo, hi)
        prob = problem.with_values(dict(zip(names, values.tolist())))
        first = not best
        d = _optimised(prob, controller, over, starts=starts if first else 1, seed=seed,
                       initial=initial if first else best["d"].gains,
                       progress=progress, **options)
        if first or d.robust.log_pf < best["d"].robust.log_pf:
            best["d"], best["values"] = d, values
        return d.robust.log_pf

    # positive ranges (cut-offs, frequencies) are searched in ln d, to 0.5 % of d
    logs = lo > 0
    to_x = lambda d: np.where(logs, np.log(np.where(logs, d, 1.0)), d)  # noqa: E731
    to_d = lambda x: np.where(logs, np.exp(x), x)                       # noqa: E731
    xlo, xhi = to_x(lo), to_x(hi)
    tol = np.where(logs, 5e-3, 5e-3 * (hi - lo))
    if len(names) == 1:
        minimize_scalar(lambda x: inner(to_d(np.array([x]))), bounds=(xlo[0], xhi[0]),
                        method="bounded", options={"xatol": float(tol[0])})
    else:
        x0 = to_x(np.array([problem.parameters[n].nominal for n in names]))
        minimize(lambda x: inner(to_d(x)), x0, method="Nelder-Mead",
                 bounds=list(zip(xlo, xhi)), options={"xatol": float(tol.min()), "fatol": 1e-4})
    d = best["d"]
    d.problem = problem
    d.controller = d.controller.with_gains(d.gains, design_values=dict(
        zip(names, best["values"].tolist())))
    d.seconds = time.perf_counter() - t0
    d.sso = sso
    return checked(explained(d), over, check_draws, seed)


LIKELY = 0.5         # a P(F|Θ) at or above it is explained (a warning)
ROUTES = ("laplace", "sampling", "sso")   # of design(): integral.INTEGRALS and the subset search


def explained(d: Design) -> Design:
    """``d``, with a warning when its P(F|Θ) is ``LIKELY`` or more: the quantities that
    fail, each threshold against its σ at the start (zero gains, nominal θ), and the
    problem's placeholders. A failure that likely is a problem's, not an optimiser's."""
    if not d.pf >= LIKELY:
        return d
    import logging
    from rbrc_cosim.model.parameters import parameter_values, uncertain_vector
    problem = d.problem
    start = Controller.of(problem, d.controller.name)
    rm = robust_model(start.applied_to(problem), start.layout)
    ev = rm.cond.evaluate(uncertain_vector(problem, parameter_values(problem, "nominal")),
                          start.gains)
    T = problem.duration
    if ev.stable:
        rate = np.asarray(ev.crossing_rate, dtype=float)
        worst = np.argsort(-rate)[:3]
        parts = [f"{problem.quantities[i].name} has σ = {ev.sigma[i]:.4g} against its "
                 f"threshold {problem.quantities[i].threshold:.4g} "
                 f"({problem.quantities[i].threshold / max(ev.sigma[i], 1e-300):.2f} σ, "
                 f"ν T = {rate[i] * T:.3g})" for i in worst]
        why = "at the start (zero gains, nominal θ) " + "; ".join(parts)
    else:
        why = "the loop is unstable at the start (zero gains, nominal θ)"
    marked = problem.placeholders
    hint = (f"; {len(marked)} values are still marked ASSUMED ({', '.join(marked[:4])}"
            f"{', …' if len(marked) > 4 else ''})" if marked else "")
    logging.getLogger("rbrc_cosim").warning(
        f"P(F|Θ) = {d.pf:.3g} ≥ {LIKELY}: {why}: thresholds this close to σ fail whatever "
        f"the gains; check the thresholds, T = {T:g} s and the excitation{hint}")
    return d


def optimise_gains(problem: Problem, controller: str, *, starts: int = 3, seed: int = 0,
                   maxiter: int = 100, gtol: float = 3e-4, screen_iterations: int = 3,
                   draws: np.ndarray | None = None, density: FittedGaussian | None = None,
                   initial=None, progress: Progress | None = None,
                   layout: Layout | None = None, criterion: Criterion = "rice",
                   support: bool = True) -> Design:
    """Minimise ln P(F|Θ) over the free gains of ``controller`` (design parameters fixed
    at their nominal values).

    P(F|Θ) is the asymptotic formula of eq. (28) over the prior (or over ``density``, a
    Gaussian fitted to a posterior), or, given parameter ``draws`` (rows of θ, e.g. thinned
    posterior draws), the average of P(F|θ) over them (eq. 25 with p(θ|D, Θ) in place of
    the prior). ``initial`` gains, if given, are one of
    the starts; ``layout``, if given, replaces the configuration's (a stage of
    :mod:`continuation`); ``criterion``: the first passage of P(F|θ) (:func:`design`);
    ``support``: stability over the support as a penalty (:mod:`stability`), or (False)
    none, as the designer was before.

    A few BFGS iterations from every start, then the best two (judged afresh) to
    convergence, each restarted without warm starts while its value proves too
    optimistic; the better of the two wins (the gain landscape can have several basins,
    and three iterations do not always tell which start reaches the deepest). The second
    stops where it enters the first's optimum (:class:`_Basin`): the first then wins.
    """
    t0 = time.perf_counter()
    layout = layout or controller_law(problem, controller)
    model = robust_model(problem, layout, density=density, criterion=criterion)
    config = Controller(controller, layout, np.zeros(layout.n_free), source="designed")
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters; robust design needs "
                           "at least one parameter with a `prior`")
    over = over_label(draws, density)
    if layout.n_free == 0:
        r = model.laplace(np.zeros(0)) if draws is None else average(model.cond, np.zeros(0),
                                                                     draws)
        return Design(problem, config, r, time.perf_counter() - t0, over=over,
                      criterion=criterion)
    scale = gain_scale(problem, model.cond)
    rng = np.random.default_rng(seed)
    if draws is not None:
        theta0 = np.median(draws, axis=0)
    elif density is not None:                 # the fitted Gaussian's centre
        theta0 = density.from_standard(np.zeros(len(density)))
    else:
        theta0 = model.cond.family.nominal_theta()
    watch = SupportStability(model.cond, model.prior, np.random.default_rng([seed, 41]),
                             draws)
    search = _GainSearch(model, scale, theta0, draws, gtol, progress,
                         watch if support else None)
    x0s = [np.zeros(layout.n_free)]
    if initial is not None:       # one of the starts; with starts=1, the only one
        x0s = x0s[:max(0, starts - 1)] + [search.stable_start(np.asarray(initial, float) / scale)]
    while len(x0s) < starts:
        x0s.append(search.stable_start(rng.normal(0.0, 0.5, layout.n_free)))
    screened = []
    for start, x0 in enumerate(x0s):
        # warm starts from the previous start's last gains (a cold search costs several)
        state: dict = dict(screened[-1][2]) if screened else {}
        res = (search.run(start, x0, state, screen_iterations) if len(x0s) > 1 else
               search.converge(start, x0, state, maxiter))
        screened.append((search.cold(res.x) if len(x0s) > 1 else res.fun, res, state, start))
    finished = []
    for _, res, state, start in sorted(screened, key=lambda r: r[0])[:2]:
        metric = _curvature(finished[0][1]) if finished else None   # the first's, final
        basin = _Basin.of(finished[0][1], metric) if finished else None
        if len(x0s) > 1 and not res.success:
            res = search.converge(start, res.x, state, maxiter, _curvature(res),
                                  metric=metric, basin=basin)
        if basin is not None and basin.entered:   # the first's optimum, already judged
            break
        value = search.cold(res.x)
        for _ in range(2):
            if draws is not None or value <= res.fun + 1e-3:
                break
            res = search.converge(start, res.x, {}, maxiter)
            value = search.cold(res.x)
        finished.append((value, res))
    best = search.fresh(min(finished, key=lambda r: r[0])[1].x)   # needs no history
    if not best.stable:   # a given initial guess, stable at θ0, may be unstable elsewhere
        best = search.fresh(search.converge(len(x0s), np.zeros(layout.n_free), {}, maxiter).x)
    if not best.stable:
        raise RuntimeError("the optimiser ended on unstable gains; this is a bug")
    return Design(problem, config.with_gains(best.gains), best.robust,
                  time.perf_counter() - t0, search.history, len(x0s), over,
                  criterion=criterion, support=watch.verdict(best.gains))
