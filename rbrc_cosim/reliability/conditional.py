"""Conditional failure probability P(F|θ) and its exact gradient, eqs. (22)-(24).

For each performance quantity, Rice's mean out-crossing rate of the double barrier ±β_i

    ν_i = σ_q̇ / (π σ_q) exp(-β_i² / (2σ_q²))                               (eq. 23)

and P(F|θ) ≈ 1 - exp(-Σ_i ν_i T) (eq. 24), computed as log P in a way that does not
underflow.

The share of a group S of failure modes (quantities), P_S(F|θ) = P(F|θ) Σ_{q∈S} ν_q / Σ_i ν_i,
splits P(F|θ) exactly into one term per group (Σ_S P_S = P); for small P it is T Σ_S ν_q.
The robust integral expands each group's term about its own design point (:mod:`robust`),
since the modes' failure regions in θ can lie far apart.

The gradient of log P with respect to θ and the gains costs one extra Lyapunov solve
(the adjoint of eq. 20): with Λ = Φᵀ Λ Φ + W, W = ∂ log P / ∂Σ_u,

    d log P / dz = tr(Λ ∂Q/∂z) + 2 ⟨Λ Φ Σ_u, ∂Φ/∂z⟩ + (explicit terms at fixed Σ_u),

where the partial derivatives of the cheap closed-loop assembly are taken by the complex
step (exact to rounding; the assembly, including the matrix exponential, is analytic):
:mod:`adjoint`.

``criterion="vanmarcke"`` puts Vanmarcke's clumping correction (:mod:`clumping`) in place
of eq. (24): the same adjoint, with the spectral moments' weights in W and Φ added, and
the gradients along complex steps (gains and θ alike).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from rbrc_cosim.model.family import PlantFamily
from rbrc_cosim.model.plant import Plant
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.parallel import parallel, split_rows
from rbrc_cosim.reliability import clumping
from rbrc_cosim.reliability.adjoint import _H, Adjoint, gain_gradient, perturbation
from rbrc_cosim.reliability.discrete import ClosedLoop, Layout, close_loop, zoh, zoh_complex_step
from rbrc_cosim.reliability.response import LyapunovPair, Moments, moment_weights, moments
from rbrc_cosim.reliability.sensitivity import theta_gradient



class Gradient(enum.Flag):
    """Which gradients of ln P(F|θ) an evaluation also computes."""

    NONE = 0
    GAINS = enum.auto()
    THETA = enum.auto()
    BOTH = GAINS | THETA


GainMethod = Literal["analytic", "complex"]
Criterion = Literal["rice", "vanmarcke"]     # the first passage ln P(F|θ) is taken by
CRITERIA = ("rice", "vanmarcke")
ThetaRoute = Literal["adjoint", "complex"]   # the θ gradient: one reverse pass, or N_θ steps
_CHUNK = 256  # rows assembled together by evaluate_many
_DIRECTIONS = 256  # complex-step closed loops (rows × parameters) assembled together
_SPLIT_WORK = 4e5  # rows × (plant order)³ above which evaluate_many shares its rows with the
                   # worker processes (:mod:`parallel`): about 15 ms of work, where the
                   # transfer costs about 1 ms


class LogPf(NamedTuple):
    """ln P(F|θ) (or a share's) with its partials in σ_i² and σ̇_i², and ln ν_i."""

    log_pf: float
    d_var: np.ndarray
    d_rate: np.ndarray
    log_nu: np.ndarray


def log_pf_from_moments(m: Moments, thresholds: np.ndarray, T: float,
                        share: tuple[int, ...] | np.ndarray | None = None) -> LogPf:
    """log P(F|θ) (eq. 24), or with ``share`` = S (quantity indices) the log of the group's
    share log P_S = log P + log Σ_{q∈S} ν_q - log Σ_i ν_i, and its partials with respect to
    σ_i² and σ̇_i². ``share`` may also be a boolean mask, a group per row of the moments
    (:func:`log_pf_shares`).

    Returns a :class:`LogPf`: log P or log P_S, ∂/∂var, ∂/∂var_rate, and log ν (per
    quantity, -inf where σ = 0). The moments may carry a leading batch axis (several θ);
    then so does every field.
    """
    var, var_rate = np.real(m.var), np.real(m.var_rate)
    one = var.ndim == 1
    var, var_rate = np.atleast_2d(var), np.atleast_2d(var_rate)
    live = (var > 0) & (var_rate > 0)
    logT = np.log(T)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        log_nu = np.where(live, 0.5 * np.log(var_rate / var) - np.log(np.pi)
                          - thresholds**2 / (2 * var), -np.inf)
        any_live = live.any(-1)
        top = np.where(any_live, np.max(log_nu, -1), 0.0)
        lx = top + np.log(np.sum(np.exp(log_nu - top[:, None]), -1)) + logT   # log(νT)
        x = np.exp(lx)
        small = x < 1e-8
        logp = np.where(small, lx - 0.5 * x, np.log(-np.expm1(-x)))
        # x e^{-x} beyond 700: nothing, not inf
        dlogp_dlx = np.where(small, 1.0 - 0.5 * x,
                             np.where(x < 700.0, x / np.expm1(np.minimum(x, 700.0)), 0.0))
        w = np.where(live, np.exp(log_nu + logT - lx[:, None]), 0.0)   # ∂ log(νT)/∂ log ν_i
        g = dlogp_dlx[:, None] * w                                     # ∂ log P / ∂ log ν_i
        if share is not None:
            if isinstance(share, np.ndarray) and share.dtype == bool:
                S = share & live                      # a group per row (log_pf_shares)
            else:
                S = np.zeros(var.shape[-1], bool)
                S[list(share)] = True
                S = S & live
            any_live = any_live & S.any(-1)
            nu_S = np.where(S, log_nu, -np.inf)
            top_S = np.where(S.any(-1), np.max(nu_S, -1), 0.0)
            log_nu_S = top_S + np.log(np.sum(np.exp(nu_S - top_S[:, None]), -1))
            logp = logp + log_nu_S + logT - lx
            g = g - w + np.where(S, np.exp(nu_S - log_nu_S[:, None]), 0.0)
        d_var = np.where(live, g * (-0.5 / var + thresholds**2 / (2 * var**2)), 0.0)
        d_rate = np.where(live, g * 0.5 / var_rate, 0.0)
    logp = np.where(any_live, logp, -np.inf)
    d_var = np.where(any_live[:, None], d_var, 0.0)
    d_rate = np.where(any_live[:, None], d_rate, 0.0)
    if one:
        return LogPf(float(logp[0]), d_var[0], d_rate[0], log_nu[0])
    return LogPf(logp, d_var, d_rate, log_nu)


def log_pf_shares(m: Moments, thresholds: np.ndarray, T: float,
                  groups: list[tuple[int, ...]]) -> list[LogPf]:
    """:func:`log_pf_from_moments` of each group's share at one θ, the groups taken
    together as the rows of one call (the same numbers)."""
    mask = np.zeros((len(groups), len(thresholds)), bool)
    for i, S in enumerate(groups):
        mask[i, list(S)] = True
    rows = Moments(np.broadcast_to(np.real(m.var), mask.shape),
                   np.broadcast_to(np.real(m.var_rate), mask.shape))
    lp = log_pf_from_moments(rows, thresholds, T, mask)
    return [LogPf(float(lp.log_pf[i]), lp.d_var[i], lp.d_rate[i], lp.log_nu[i])
            for i in range(len(groups))]


@dataclass
class Evaluation:
    """P(F|θ) for one θ and one set of gains."""

    stable: bool
    spectral_radius: float
    log_pf: float
    sigma: np.ndarray
    sigma_rate: np.ndarray
    log_nu: np.ndarray
    grad_theta: np.ndarray | None = None
    grad_gains: np.ndarray | None = None

    @property
    def pf(self) -> float:
        return float(np.exp(self.log_pf))

    @property
    def crossing_rate(self) -> np.ndarray:
        return np.exp(self.log_nu)


class ConditionalModel:
    """P(F|θ, G) of one problem and controller layout, as a function of the uncertain
    parameters θ (the problem's ``uncertain`` list, in order) and the free gains: eqs.
    (22)-(24), their gradients and caches, on the plants of a
    :class:`~rbrc_cosim.model.family.PlantFamily` (given, or made from a problem with the
    layout's sensors: the design model holds the controller's sensors only)."""

    def __init__(self, family: PlantFamily | Problem, layout: Layout,
                 criterion: Criterion = "rice"):
        if criterion not in CRITERIA:
            raise ValueError(f"criterion {criterion!r}: not one of {', '.join(CRITERIA)}")
        self.criterion = criterion   # rice: eqs. (22)-(24); vanmarcke: :mod:`clumping`
        if not isinstance(family, PlantFamily):
            family = PlantFamily(family, sensors=layout.sensors)
        self.family = family
        self.problem = problem = family.problem
        self.layout = layout
        self.names = family.names
        self.thresholds = np.array([q.threshold for q in problem.quantities])
        self.quantities = [q.name for q in problem.quantities]
        self.T = problem.duration
        self._recent: dict = {}   # θ → (plant, ZOH) of the last few θ: see _discrete
        self._first = None        # the last batch's first row: see _keep_first
        self._rows = None         # what _solve_rows last solved, for _keep_first
        self.theta_route: ThetaRoute = "adjoint"
        self._affine = family.affine
        self._order = family.at(family.nominal_theta()).A.shape[-1]

    def _discrete(self, theta):
        """The plant and its ZOH at θ, remembered for the last few θ: a design point's
        search visits its point, then the prior mean, then the point again."""
        key = np.asarray(theta, dtype=complex).tobytes()
        hit = self._recent.get(key)
        if hit is None:
            plant = self.family.at(theta)
            hit = self._remember(key, (plant, zoh(plant, self.problem.dt)))
        return hit

    def _remember(self, key: bytes, plant_and_zoh):
        if len(self._recent) >= 4:
            del self._recent[next(iter(self._recent))]
        self._recent[key] = plant_and_zoh
        return plant_and_zoh

    def _keep_first(self, thetas, gains, plant, disc, cl: ClosedLoop) -> None:
        """Remember the first row of a batch just solved: its stationary solution
        (:meth:`_stationary`) and its plant and ZOH (:meth:`_discrete`). A design-point
        Hessian's batch has its centre first, where the failure-mode check
        (:meth:`share_gradients`) asks for both next."""
        pair, stable, Sigma, m = self._rows
        self._first = None
        if Sigma is None or stable[0] != 0:          # no row stable, or not the first
            return
        theta = thetas[0]
        self._remember(np.asarray(theta, dtype=complex).tobytes(),
                       (_plant_row(plant, 0), _disc_row(disc, 0)))
        self._first = (_key(theta, gains),
                       (cl.row(0), pair.rows(np.zeros(1, int)), Sigma[0],
                        Moments(m.var[0], m.var_rate[0])))

    def closed_loop(self, theta, gains) -> ClosedLoop:
        plant, disc = self._discrete(theta)
        return close_loop(self.problem, plant, disc, self.layout, gains, self.quantities)

    def evaluate(self, theta, gains, gradient: Gradient = Gradient.NONE,
                 gain_method: GainMethod = "analytic",
                 share: tuple[int, ...] | None = None) -> Evaluation:
        """P(F|θ, G), and the ``gradient`` asked for. The gain gradient is analytic
        (``gain_method='analytic'``) or by the complex step ('complex').
        With ``share`` = S (quantity indices), ``log_pf`` and the gradients are those of
        the group's share P_S(F|θ) (see the module's docstring)."""
        cl = self.closed_loop(theta, gains)
        ev, adj = self._solve(cl, gradient, share)
        if adj is None:
            return ev
        gains = np.asarray(gains, dtype=float)
        if Gradient.GAINS in gradient and gain_method == "analytic" and adj.series is None:
            ev.grad_gains = gain_gradient(self.layout, cl, adj)
        elif Gradient.GAINS in gradient:
            plant, disc = self._discrete(theta)
            g = np.zeros(self.layout.n_free)
            for j in range(self.layout.n_free):
                gc = gains.astype(complex)
                gc[j] += 1j * _H
                g[j] = float(adj.directional(close_loop(
                    self.problem, plant, disc, self.layout, gc, self.quantities)))
            ev.grad_gains = g
        if Gradient.THETA in gradient:
            ev.grad_theta = self._theta_gradient(theta, gains, cl, adj)
        return ev

    def evaluate_many(self, thetas, gains, gradient: Gradient = Gradient.NONE,
                      share: tuple[int, ...] | None = None) -> list[Evaluation]:
        """:meth:`evaluate` (analytic gain gradient) at each row of ``thetas``, the same
        numbers: the plants, their ZOH and the closed loops are assembled for all rows at
        once, the Lyapunov equations and the θ gradient solved row by row: what a finite-difference Hessian's points and a sampler's draws
        cost less by. Rows are taken in chunks of ``_CHUNK``."""
        thetas = np.asarray(thetas, dtype=float)
        if len(thetas) > _CHUNK:          # bounded memory for many draws
            return [ev for k in range(0, len(thetas), _CHUNK)
                    for ev in self.evaluate_many(thetas[k:k + _CHUNK], gains, gradient, share)]
        if self._worth_splitting(len(thetas)):
            return split_rows(self, "_evaluate_rows", thetas, gains, gradient, share)
        return self._evaluate_rows(thetas, gains, gradient, share)

    def _evaluate_rows(self, thetas, gains, gradient: Gradient, share) -> list[Evaluation]:
        """:meth:`evaluate_many` on one chunk of rows, in this process: the Lyapunov pairs
        row by row, everything else (moments, adjoint weights, both gradients) for the
        chunk at once."""
        plant = self.family.at(thetas)
        disc = zoh(plant, self.problem.dt)
        cl = close_loop(self.problem, plant, disc, self.layout, gains, self.quantities)
        evs, live, adj = self._solve_rows(cl, gradient, share)
        self._keep_first(thetas, gains, plant, disc, cl)
        if adj is None:
            return evs
        if Gradient.GAINS in gradient:
            for r, g in zip(live, self._gain_rows(plant, disc, gains, cl, live, adj)):
                evs[r].grad_gains = g
        if Gradient.THETA in gradient and self._one_pass:
            grads = theta_gradient(_plant_row(plant, live), _disc_row(disc, live),
                                   cl.row(live), adj, self.layout, gains,
                                   self._affine.jacobian, self._affine.keys)
            for r, g in zip(live, grads):
                evs[r].grad_theta = g
        elif Gradient.THETA in gradient:
            # the θ gradient's complex-step loops: rows × N_θ matrices, assembled a block of
            # rows at a time so that memory stays bounded as N_θ grows
            block = max(1, _DIRECTIONS // max(1, len(self.names)))
            for k in range(0, len(live), block):
                part = live[k:k + block]
                cl_theta = self._theta_directions(thetas[part], gains)
                for i, r in enumerate(part):
                    adj_r = adj.row(k + i)
                    evs[r].grad_theta = adj_r.directional(cl_theta.row(i))
        return evs

    def _gain_rows(self, plant, disc, gains, cl: ClosedLoop, live, adj: Adjoint):
        """d ln P/dg for the rows ``live`` of a batch (a row each): analytic for Rice's
        criterion (:func:`gain_gradient`), by the complex step along each gain for
        Vanmarcke's (its λ's explicit terms have no hand-made route)."""
        if adj.series is None:
            return gain_gradient(self.layout, cl.row(live), adj)
        plant, disc = _plant_row(plant, live), _disc_row(disc, live)
        grads = np.zeros((len(live), self.layout.n_free))
        for j in range(self.layout.n_free):
            gc = np.asarray(gains, dtype=float).astype(complex)
            gc[j] += 1j * _H
            grads[:, j] = adj.directional(close_loop(self.problem, plant, disc, self.layout,
                                                     gc, self.quantities))
        return grads

    def _worth_splitting(self, rows: int) -> bool:
        """Whether ``rows`` closed loops are worth sharing with the worker processes."""
        return parallel() > 1 and rows * self._order**3 >= _SPLIT_WORK

    @property
    def _one_pass(self) -> bool:
        """Whether the θ gradient is taken in one reverse pass (the plant affine in θ)."""
        return (self.theta_route == "adjoint" and self._affine is not None
                and not self.layout.dynamic and self.criterion == "rice")

    def _theta_gradient(self, theta, gains, cl: ClosedLoop, adj: Adjoint) -> np.ndarray:
        """d ln P/dθ at one θ: in one reverse pass where the plant is affine in θ
        (:mod:`sensitivity`), else by the complex step along every θ_j."""
        if self._one_pass:
            plant, disc = self._discrete(theta)
            return theta_gradient(plant, disc, cl, adj, self.layout, gains,
                                  self._affine.jacobian, self._affine.keys)
        return adj.directional(self._theta_directions(theta, gains))

    def _solve(self, cl: ClosedLoop, gradient: Gradient,
               share) -> tuple[Evaluation, Adjoint | None]:
        """The stationary response of one closed loop and log P (eqs. 20-24); for a
        gradient also the :class:`Adjoint`, else None."""
        evs, live, adj = self._solve_rows(cl.as_batch(), gradient, share)
        return evs[0], (adj.row(0) if adj is not None else None)

    def _solve_rows(self, cl: ClosedLoop, gradient: Gradient,
                    share) -> tuple[list[Evaluation], np.ndarray, Adjoint | None]:
        """:meth:`_solve` for every row of a batched closed loop: the evaluations, the rows
        ``live`` whose gradient is wanted and not flat, and their :class:`Adjoint`
        (batched, a row per live row; None where there is none)."""
        pair, stable, radii = LyapunovPair.stack(cl.Phi)
        self._rows = (pair, stable, None, None)
        evs: list[Evaluation] = [None] * len(radii)          # type: ignore[list-item]
        if len(stable) < len(radii):
            for r in np.setdiff1d(np.arange(len(radii)), stable):
                evs[r] = self._unstable(radii[r], gradient)
        if not len(stable):
            return evs, stable, None
        Sigma = pair.forward(cl.Q[stable])
        m = moments(Sigma, cl.row(stable))
        self._rows = (pair, stable, Sigma, m)
        lp, series = self._log_pf(m, cl.row(stable), Sigma, share)
        sigma, sigma_rate = np.sqrt(np.maximum(m.var, 0)), np.sqrt(np.maximum(m.var_rate, 0))
        live = []
        for i, r in enumerate(stable):
            ev = Evaluation(True, radii[r], float(lp.log_pf[i]), sigma[i], sigma_rate[i],
                            lp.log_nu[i])
            if gradient and not np.isfinite(lp.log_pf[i]):   # P underflows to 0: flat
                ev = self._flat(ev, gradient)
            elif gradient:
                live.append(i)
            evs[r] = ev
        if not live:
            return evs, np.zeros(0, int), None
        live = np.array(live)
        lp_live = type(lp)(*(x[live] for x in lp))
        return evs, stable[live], self._adjoint(
            pair.rows(live), cl.row(stable[live]), Sigma[live], lp_live,
            None if series is None else series.row(live))

    def _log_pf(self, m: Moments, cl: ClosedLoop, Sigma, share, series=None):
        """ln P(F|θ) (or a share's) with its partials by the criterion, and for
        Vanmarcke's the :class:`~clumping.Series` of Φ (``series``, if at hand; else
        None)."""
        if self.criterion == "rice":
            return log_pf_from_moments(m, self.thresholds, self.T, share), None
        series = series or clumping.Series.of(cl.Phi)
        sp = clumping.spectral(cl, Sigma, np.real(m.var), series)
        return clumping.log_pf(m.var, m.var_rate, sp.l1, sp.l2, self.thresholds, self.T,
                               share), series

    @staticmethod
    def _adjoint(solver: LyapunovPair, cl: ClosedLoop, Sigma, lp, series) -> Adjoint:
        """The :class:`Adjoint` of one solved closed loop (or a stack) for the partials
        ``lp`` of :meth:`_log_pf`: Λ of W = ∂ln P/∂Σ_u, and for Vanmarcke's criterion the
        λ's weights in Σ_u and Φ (:func:`clumping.weights`)."""
        if series is None:
            Lam = solver.adjoint(moment_weights(cl, lp.d_var, lp.d_rate))
            return Adjoint(Sigma, Lam, 2.0 * Lam @ cl.Phi @ Sigma, lp.d_var, lp.d_rate)
        dt = cl.dt
        d_var = lp.d_var + lp.d_l1 * (np.pi / (2 * dt)) + lp.d_l2 * (np.pi**2 / (3 * dt**2))
        Ws, G = clumping.weights(cl, Sigma, series, lp.d_l1, lp.d_l2)
        Lam = solver.adjoint(moment_weights(cl, d_var, lp.d_rate) + Ws)
        return Adjoint(Sigma, Lam, 2.0 * Lam @ cl.Phi @ Sigma + G, d_var, lp.d_rate,
                       series, lp.d_l1, lp.d_l2)

    def _unstable(self, rho: float, gradient: Gradient) -> Evaluation:
        """No stationary response (Φ's spectral radius ``rho`` ≥ 1): P(F) = 1, flat."""
        inf = np.full(len(self.quantities), np.inf)
        return self._flat(Evaluation(False, rho, 0.0, inf, inf, inf), gradient)

    def _flat(self, ev: Evaluation, gradient: Gradient) -> Evaluation:
        """``ev`` with a zero gradient in every direction asked for."""
        ev.grad_theta = np.zeros(len(self.names)) if Gradient.THETA in gradient else None
        ev.grad_gains = (np.zeros(self.layout.n_free) if Gradient.GAINS in gradient
                         else None)
        return ev

    def _theta_directions(self, theta, gains, columns=None) -> ClosedLoop:
        """The closed loop at θ + i h e_j for every parameter j (or those in ``columns``)
        (batched, one per row; for several θ (rows), batched over both)."""
        theta = np.asarray(theta, dtype=float)
        E = np.eye(len(self.names))
        if columns is not None:
            E = E[np.asarray(columns, dtype=int)]
        tc = theta[..., None, :].astype(complex) + 1j * _H * E
        plant = self.family.at(tc)
        return close_loop(self.problem, plant, zoh_complex_step(plant, self.problem.dt),
                          self.layout, gains, self.quantities)

    def share_gradients(self, theta, gains, groups):
        """ln P_S(F|θ) and ∇_θ ln P_S for several groups S of failure modes at one θ, the
        forward Lyapunov solve and the complex-step closed loop shared, one adjoint solve
        per group; the parameters' directions shared with the worker processes where
        there are any (:mod:`parallel`). Returns (values (n_groups,), gradients
        (n_groups, N_θ)), or None where the loop is unstable."""
        solved = self._stationary(theta, gains)
        if solved is None:
            return None
        cl, _, Sigma, m = solved
        if self.criterion == "rice":
            logs = log_pf_shares(m, self.thresholds, self.T, groups)
        else:
            series = clumping.Series.of(cl.Phi)
            logs = [self._log_pf(m, cl, Sigma, S, series)[0] for S in groups]
        values = np.array([lp.log_pf for lp in logs])
        if self._one_pass:
            return values, self._share_one_pass(theta, gains, solved, logs)
        columns = np.arange(len(self.names))
        if self._worth_splitting(len(columns)):
            cols = split_rows(self, "_share_columns", columns, theta, gains, groups)
        else:
            cols = self._share_columns(columns, theta, gains, groups, solved)
        grads = np.array(cols).T if len(cols) else np.zeros((len(groups), 0))
        return values, grads.reshape(len(groups), len(self.names))

    def _share_one_pass(self, theta, gains, solved, logs) -> np.ndarray:
        """∇_θ ln P_S of every group (rows) in one reverse pass each, all groups at once:
        the adjoint of each share's weights, then :func:`theta_gradient` on the closed
        loop repeated once per group."""
        cl, solver, Sigma, _ = solved
        grads = np.zeros((len(logs), len(self.names)))
        live = [i for i, lp in enumerate(logs) if np.isfinite(lp.log_pf)]
        if not live:
            return grads
        once = np.zeros(len(live), int)
        cl_g = cl.as_batch().row(once)
        d_var = np.array([logs[i].d_var for i in live])
        d_rate = np.array([logs[i].d_rate for i in live])
        Lam = solver.adjoint(moment_weights(cl_g, d_var, d_rate))
        Sig = np.broadcast_to(Sigma, Lam.shape)
        adj = Adjoint(Sig, Lam, 2.0 * Lam @ cl.Phi @ Sigma, d_var, d_rate)
        plant, disc = self._discrete(theta)
        grads[live] = theta_gradient(_plant_row(_batch(plant), once),
                                     _disc_row(_batch(disc), once), cl_g, adj, self.layout,
                                     gains, self._affine.jacobian, self._affine.keys)
        return grads

    def _stationary(self, theta, gains):
        """(closed loop, Lyapunov pair, Σ_u, moments) at one θ, or None where unstable
        (the last batch's first row's where that was θ: :meth:`_keep_first`)."""
        if self._first is not None and self._first[0] == _key(theta, gains):
            return self._first[1]
        cl = self.closed_loop(theta, gains)
        solver, _ = LyapunovPair.if_stable(cl.Phi)
        if solver is None:
            return None
        Sigma = solver.forward(cl.Q)
        return cl, solver, Sigma, moments(Sigma, cl)

    def _share_columns(self, columns, theta, gains, groups, solved=None) -> list[np.ndarray]:
        """d ln P_S/dθ_j of every group S for the parameters j in ``columns``: one array
        (n_groups,) per parameter. ``solved``: :meth:`_stationary` at θ, if at hand."""
        solved = solved or self._stationary(theta, gains)
        grads = np.zeros((len(groups), len(columns)))
        if solved is None or len(columns) == 0:
            return list(grads.T)
        cl, solver, Sigma, m = solved
        cl_dirs = self._theta_directions(theta, gains, columns)
        pert = perturbation(Sigma, cl_dirs)
        series = None
        for i, S in enumerate(groups):
            lp, series = self._log_pf(m, cl, Sigma, S, series)
            if not np.isfinite(lp.log_pf):
                continue
            grads[i] = self._adjoint(solver, cl, Sigma, lp, series).directional(cl_dirs, pert)
        return list(grads.T)


def _key(theta, gains) -> tuple[bytes, bytes]:
    return np.asarray(theta, dtype=float).tobytes(), np.asarray(gains, dtype=float).tobytes()


def _batch(x):
    """A plant or its ZOH as a batch of one (a leading axis of length 1)."""
    if isinstance(x, Plant):
        return Plant(x.A[None], x.B[None], x.Bc[None], x.n_dof, x.n_wf, x.has_amd,
                     {k: (P[None], D[None]) for k, (P, D) in x.rows.items()})
    return type(x)(x.Ad[None], x.Bd[None], x.Bcd[None], x.dt)


def _plant_row(plant: Plant, r: int) -> Plant:
    return Plant(plant.A[r], plant.B[r], plant.Bc[r], plant.n_dof, plant.n_wf, plant.has_amd,
                 {k: (P[r], D[r]) for k, (P, D) in plant.rows.items()})


def _disc_row(disc, r: int):
    return type(disc)(disc.Ad[r], disc.Bd[r], disc.Bcd[r], disc.dt)
