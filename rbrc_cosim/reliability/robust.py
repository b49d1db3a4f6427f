"""Robust failure probability P(F|Θ) = ∫ P(F|θ) p(θ|Θ) dθ, eqs. (25)-(28).

Three routes:

- :meth:`RobustModel.laplace`: the asymptotic expansion of eq. (28), in standard
  coordinates u (θ = T(u), p(θ)dθ = φ(u)du). With l(u) = ln P(F|θ(u)) - |u|²/2 and
  L = -∇²l at the design point u*,

      P(F|Θ) ≈ (2π)^{N_θ/2} P(F|θ*) φ(u*) / √det L = P(F|θ*) e^{-|u*|²/2} / √det L,

  N_θ being the number of uncertain parameters (the paper prints N_q: a typo).

  Failure modes with design points of their own. P(F|θ) is a sum of the failure modes'
  shares (:mod:`conditional`). Where a mode fails in another region of θ than the rest
  (Example 2 with its AMD locked by the actuator: the first drift where ω_g meets the
  first mode, the actuator stroke at larger ζ_g), l(u) has several peaks and the single
  expansion sees only the highest: it is biased low. So, after finding u*, each failure
  mode q is checked. Its own peak u_q* (height ratio w to the peak at u*) is where the
  expansion about u* must represent its mass; if that expansion's quadratic misses l(u_q*)
  by Δ, the mode's mass is off by about w |1 - e^{-Δ}|. A mode for which this exceeds 1 %
  (:data:`MERGE_ERROR`, below the expansion's own error) is expanded about its own design
  point, the remaining modes' share about theirs, and the terms are summed. The search
  for u_q* is skipped where the Newton step δ from u* predicts the mode to matter less:
  where even a missed peak would bias the result by less than 1 % (w (1 - e^{-d²/2}
  (1 + d²/2)), the bias of leaving a unit Gaussian of weight w at distance d, d² = δᵀLδ,
  inside the expansion), or where the mode's height found at u* or u* + δ, times the
  expansion's miss of l at u* + δ, is below 1 %.
  Where every mode peaks near u* (Example 1) this is eq. (28), at the cost of one extra
  gradient per mode. ``by_mode=False`` skips the check.
- :func:`monte_carlo` over the prior and :func:`importance_sampling` around the design
  points, each with the estimator's coefficient of variation.
- :func:`average`: the mean of P(F|θ) over given draws (e.g. from a posterior).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.reliability.conditional import ConditionalModel, Evaluation, Gradient

U_MAX = 8.0          # the design point search's box in standard coordinates
SHARED_POINTS = 0    # above this many uncertain parameters, the design gradient's Hessian
                     # comes from the points of its third derivatives (laplace_gradient):
                     # every problem. First above 16 only (it halved a 20-storey design's
                     # points); with Example 1's 8 it cut C1-C4 by a quarter as well.
                     # A larger value takes them apart (a test, bench/scaling's baseline)
RECENT = 8           # integrand values remembered (RobustModel.integrand)
MERGE_ERROR = 0.01   # a mode whose mass the expansion about u* would miss by more than this
                     # fraction of the result gets a term of its own (module docstring)


def merge_error(w: float, d2: float) -> float:
    """The relative bias of expanding a unit Gaussian peak, plus a second one of weight
    w ≪ 1 at squared distance d², about the first: -(w(e^{-d²/2}(1 + d²/2) - 1))."""
    return float(w * (1.0 - np.exp(-0.5 * d2) * (1.0 + 0.5 * d2)))


@dataclass
class DesignPoint:
    """The maximum u* of l(u) (eq. 27) and -∇²l there (L of eq. 28); ``modes`` are the
    failure modes (quantity indices) whose share it maximises, None for P(F|θ) itself."""

    u: np.ndarray
    theta: np.ndarray
    log_pf: float          # ln P(F|θ*), or ln of the modes' share at θ*
    l: float               # log_pf - |u*|²/2
    L: np.ndarray
    hessian_asymmetry: float
    stable: bool
    modes: tuple[int, ...] | None = None

    @property
    def hessian_ok(self) -> bool:
        return bool(self.hessian_asymmetry < 1e-3 and np.all(np.linalg.eigvalsh(self.L) > 0))


@dataclass
class RobustResult:
    pf: float
    log_pf: float
    method: str
    design_point: DesignPoint | None = None    # the largest term's
    cov: float | None = None      # coefficient of variation of a sampling estimator
    n: int | None = None
    grad_gains: np.ndarray | None = None
    design_points: list[DesignPoint] = field(default_factory=list)  # every term's
    contributions: np.ndarray | None = None    # each term of the asymptotic sum
    searched: dict = field(default_factory=dict)   # every maximum found, modes → (u, L):
                                                   # warm starts for nearby gains


class Curvature(NamedTuple):
    """∇²l at a point u (-L of eq. 28) by central differences of the exact gradient, with
    M = ∂²l/∂u∂G where asked; ``points``: where H came from differences along the columns
    of an orthonormal basis V, (V, ∇_u l, ∇_G l) at u, u + hV and u - hV, which the
    third derivatives of :meth:`RobustModel.laplace_gradient` reuse."""

    H: np.ndarray
    M: np.ndarray | None
    asymmetry: float               # |H - Hᵀ| / |H|: the differences' noise
    points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


class Integrand(NamedTuple):
    """l(u) (eq. 27), ∇_u l and ∇_G l where asked (else None), and the evaluation(s)."""

    l: float | np.ndarray
    grad_u: np.ndarray | None
    grad_gains: np.ndarray | None
    evaluation: Evaluation | list[Evaluation]


class RobustModel:
    """l(u) = ln P(F|θ(u), G) - |u|²/2 (or with a group of failure modes' share in place of
    P) for one problem and controller layout. ``prior``: the prior p(θ|Θ) (eq. 25), or a
    :class:`~rbrc_cosim.model.priors.FittedGaussian` to a posterior, whose own standard
    coordinates u then are (§3.2: the redesign by eq. 28)."""

    def __init__(self, conditional: ConditionalModel, prior: PriorSet | FittedGaussian,
                 step: float = 1e-3,
                 by_mode: bool = True, curvature_step: float = 1e-2):
        self.cond = conditional
        self.prior = prior
        self.n = len(prior)
        self.step = step                      # first differences of the gradient (∇²l)
        # second differences (the third derivatives of the design gradient): their
        # rounding grows as 1/h², so a larger step. At 20 storeys h = 1e-3 put the
        # gradient of ln det L 60 % off finite differences of ln det L itself; with 1e-2
        # and 3e-2 the second differences agree within 0.5 %
        self.curvature_step = curvature_step
        self.by_mode = by_mode
        self._recent: dict = {}     # (u, gains, modes) → (gradient, Integrand): integrand's

    def theta(self, u) -> np.ndarray:
        return self.prior.from_standard(u)

    def integrand(self, u, gains, gradient: Gradient = Gradient.THETA,
                  modes=None, anew: bool = False) -> Integrand:
        """l(u), ∇_u l and (if asked) ∇_G l, of P(F|θ) or of the share of ``modes``. The
        last few are remembered: a design point's search, its term and its mode check
        ask for l at the same u (an evaluation with more gradients serves one with
        fewer). ``anew``: evaluated here even where remembered, for a cold search, whose
        result must not depend on what was evaluated before (a row of a batch, the same
        number to rounding, would move where its L-BFGS-B stops)."""
        u = np.asarray(u, dtype=float)
        hit = None if anew else self._recent.get(self._key(u, gains, modes))
        if hit is not None and gradient in hit[0]:
            return hit[1]
        ev = self.cond.evaluate(self.theta(u), gains, gradient, share=modes)
        l = ev.log_pf - 0.5 * u @ u
        gu = (self.prior.grad_standard(u, ev.grad_theta) - u if ev.grad_theta is not None
              else None)
        return self._remember(u, gains, modes, gradient, Integrand(l, gu, ev.grad_gains, ev))

    @staticmethod
    def _key(u, gains, modes) -> tuple:
        return (np.asarray(u, dtype=float).tobytes(), np.asarray(gains, dtype=float).tobytes(),
                modes)

    def _remember(self, u, gains, modes, gradient: Gradient, result: Integrand) -> Integrand:
        """Keep ``result`` (l and the ``gradient`` at u) among the last :data:`RECENT`."""
        if len(self._recent) >= RECENT:
            del self._recent[next(iter(self._recent))]
        self._recent[self._key(u, gains, modes)] = (gradient, result)
        return result

    def integrand_rows(self, us, gains, gradient: Gradient = Gradient.THETA,
                       modes=None) -> list[Integrand]:
        """:meth:`integrand` at each row of ``us``, evaluated together and remembered:
        several points one search will need (a row costs a fraction of a point alone)."""
        l, gu, gg, evs = self.integrand_many(us, gains, gradient, modes)
        return [self._remember(u, gains, modes, gradient, Integrand(
                    l[i], None if gu is None else gu[i], None if gg is None else gg[i], evs[i]))
                for i, u in enumerate(np.asarray(us, dtype=float))]

    def integrand_many(self, us, gains, gradient: Gradient = Gradient.THETA,
                       modes=None) -> Integrand:
        """:meth:`integrand` at each row of ``us``, assembled together
        (:meth:`ConditionalModel.evaluate_many`): (l, ∇_u l, ∇_G l, evaluations), arrays
        with one row per point."""
        us = np.asarray(us, dtype=float)
        evs = self.cond.evaluate_many(self.theta(us), gains, gradient, modes)
        l = np.array([ev.log_pf for ev in evs]) - 0.5 * np.sum(us**2, -1)
        gu = (self.prior.grad_standard(us, np.array([ev.grad_theta for ev in evs])) - us
              if Gradient.THETA in gradient else None)
        gg = np.array([ev.grad_gains for ev in evs]) if Gradient.GAINS in gradient else None
        return Integrand(l, gu, gg, evs)

    def design_point(self, gains, u0=None, L0=None, modes=None) -> DesignPoint:
        """The design point u* (:meth:`locate`) with L = -∇²l there."""
        return self._point(*self._locate(gains, u0, L0, modes), gains=gains, modes=modes)

    def locate(self, gains, u0=None, L0=None, modes=None) -> np.ndarray:
        """u*: the maximum of l(u) (eq. 27), without its Hessian.

        Maximise l(u). Given a start u0 and a Hessian L0 from a nearby problem (the
        previous gains of an optimiser), by Newton steps from L0, updated by BFGS from
        each step's change of the gradient, until the error left after a step (its size
        times the last two steps' contraction) is below 1e-7: that step is taken without
        another gradient, and l there is the quadratic's; otherwise (or where those steps fail) by L-BFGS-B with the exact gradient to
        |∇l| < 1e-6, then one Newton step with the finite-difference Hessian of the
        gradient (which leaves |δu| of about 1e-12: L-BFGS-B's own last digits cost
        tens of gradients).

        A warm start can follow a local maximum that is no longer the highest (and an
        optimiser then exploits the too-small P it gives); so where the prior mean u = 0
        is higher than the point found, the search is repeated from there."""
        return self._locate(gains, u0, L0, modes)[0]

    def _locate(self, gains, u0, L0, modes) -> tuple[np.ndarray, Curvature | None]:
        """u* and the curvature there where the search computed it (else None)."""
        warm = u0 is not None
        u0 = np.zeros(self.n) if u0 is None else np.clip(np.asarray(u0, float), -U_MAX, U_MAX)
        u, c, l_u = None, None, None
        if L0 is not None:
            v, L, previous = u0.copy(), np.array(L0, dtype=float), None
            if warm and np.any(v != 0):   # the first point and the prior mean (the check
                self.integrand_rows(       # below) as two rows of one evaluation
                    np.stack([v, np.zeros(self.n)]), gains, modes=modes)
            for _ in range(12):
                l_v, gu, _, ev = self.integrand(v, gains, modes=modes)
                if not ev.stable or gu is None:
                    break
                if previous is not None:
                    L = _bfgs_update(L, previous[1], previous[0] - gu)
                step = np.linalg.solve(L, gu)
                size = float(np.linalg.norm(step))
                # the error left after this step: its size times the steps' contraction
                # (that of the last two; 0.1 for a first step, where they contract by 1e-2
                # and less in Example 1's designs)
                rate = min(1.0, size / previous[2]) if previous is not None else 0.1
                if size * rate < 1e-7:           # rate ≤ 1: a step below 1e-7 as well
                    u = v if size < 1e-7 else np.clip(v + step, -U_MAX, U_MAX)
                    l_u = l_v + 0.5 * float(gu @ step)    # the quadratic's: l at v + step
                    break
                previous = (gu, step, size)
                v = v + step
                if np.max(np.abs(v)) > U_MAX:
                    break
        if u is None:
            u, c = self._search(u0, gains, modes)
        if warm:
            if l_u is None:
                l_u = self.integrand(u, gains, Gradient.NONE, modes)[0]
            zero = np.zeros(self.n)
            if self.integrand(zero, gains, Gradient.NONE, modes)[0] > l_u:
                u_cold, c_cold = self._search(zero, gains, modes)
                if self.integrand(u_cold, gains, Gradient.NONE, modes)[0] > l_u:
                    u, c = u_cold, c_cold
        return u, c

    def _search(self, u0, gains, modes=None) -> tuple[np.ndarray, Curvature]:

        def f(u):
            l, gu, _, _ = self.integrand(u, gains, modes=modes, anew=True)
            if gu is None or not np.isfinite(l):    # P underflows to 0: far from the peak
                return 1e300, np.zeros_like(u)
            return -l, -gu

        # bounded to |u_i| ≤ 8: beyond, the prior mass (φ(8) ≈ 5e-15) is nothing, and an
        # unbounded line search could map u to an infinite θ (a lognormal's exp)
        bounds = [(-U_MAX, U_MAX)] * self.n
        res = minimize(f, np.clip(u0, -U_MAX, U_MAX), jac=True, method="L-BFGS-B",
                       bounds=bounds, options={"gtol": 1e-6, "ftol": 1e-15, "maxiter": 300})
        u = res.x
        # one Newton step with the finite-difference Hessian polishes what BFGS left
        c = self.curvature(u, gains, modes=modes)
        try:
            step = np.linalg.solve(-c.H, -res.jac)
        except np.linalg.LinAlgError:
            step = np.zeros_like(u)
        if np.all(np.isfinite(step)) and np.linalg.norm(step) < 0.1:
            u = np.clip(u + step, -U_MAX, U_MAX)
        return u, c

    def _point(self, u, c: Curvature | None = None, *, gains, modes=None) -> DesignPoint:
        if c is None:
            c = self.curvature(u, gains, modes=modes)
        l, _, _, ev = self.integrand(u, gains, Gradient.NONE, modes)
        L = -0.5 * (c.H + c.H.T)
        return DesignPoint(u, self.theta(u), ev.log_pf, l, L, c.asymmetry, ev.stable, modes)

    def hessian(self, u, gains, with_gains: bool = False, modes=None):
        """(∇²_u l, ∂²l/∂u∂G or None): :meth:`curvature`'s H and M."""
        c = self.curvature(u, gains, with_gains, modes)
        return c.H, c.M

    def curvature(self, u, gains, with_gains: bool = False, modes=None,
                  basis: np.ndarray | None = None) -> Curvature:
        """∇²_u l by central differences of the exact gradient along every coordinate
        (and ∂²l/∂u∂G if asked); or, given an orthonormal ``basis`` V, along its columns
        with the curvature step, H = (∇²l V) Vᵀ and M = V (∂²l/∂u∂G in V), the points kept
        for the third derivatives (:meth:`_term_gradient`)."""
        u = np.asarray(u, dtype=float)
        if basis is not None:
            h, k = self.curvature_step, basis.shape[1]
            pts = np.concatenate([u[None], u + h * basis.T, u - h * basis.T])
            l, gu, gg, evs = self.integrand_many(pts, gains, Gradient.BOTH, modes)
            # the centre is u itself: its value serves the term (_point) without another
            self._remember(u, gains, modes, Gradient.BOTH, Integrand(l[0], gu[0], gg[0], evs[0]))
            H = basis @ ((gu[1:k + 1] - gu[k + 1:]) / (2 * h))
            M = basis @ ((gg[1:k + 1] - gg[k + 1:]) / (2 * h))
            return Curvature(H, M, _asymmetry(H), (basis, gu, gg))
        h, n = self.step, self.n
        steps = h * np.eye(n)
        kind = Gradient.BOTH if with_gains else Gradient.THETA
        _, gu, gg, _ = self.integrand_many(np.concatenate([u + steps, u - steps]), gains,
                                           kind, modes)
        H = (gu[:n] - gu[n:]) / (2 * h)
        return Curvature(H, (gg[:n] - gg[n:]) / (2 * h) if with_gains else None, _asymmetry(H))

    def _basis(self, L_previous) -> np.ndarray | None:
        """The eigenvectors of a nearby L, along which the design gradient takes H and the
        third derivatives from one set of points; None where it takes them apart (no
        nearby L, or no more parameters than :data:`SHARED_POINTS`)."""
        if L_previous is None or self.n <= SHARED_POINTS:
            return None
        return np.linalg.eigh(L_previous)[1]

    def _groups(self, gains, start: dict | None, with_gains: bool):
        """The terms of the expansion, [(modes, u*, curvature)] with the curvature (and M,
        ∂²l/∂u∂G, if asked) where already computed, and every maximum found (see the module's
        docstring). ``start``: modes → (u, L) of nearby gains, or (u, L, G, du*/dG) (the
        search then starts at u + du*/dG (gains - G))."""
        start = start or {}
        found: dict = {}

        def search(modes, u_guess, L_guess):
            u, L, *moved = start.get(modes, (u_guess, L_guess))
            if moved:        # first order in the gains' change: u* + du*/dG ΔG
                g_prev, du_dg = moved
                u = u + du_dg @ (gains - g_prev)
            if L is None:
                L = L_guess
            return self._locate(gains, u, L, modes)

        u0, c0 = search(None, None, None)
        basis = self._basis(start.get(None, (None, None))[1]) if with_gains else None
        if c0 is None or with_gains:      # else the search's own
            c0 = self.curvature(u0, gains, with_gains, basis=basis)
        L0 = -0.5 * (c0.H + c0.H.T)
        _, _, _, ev = self.integrand(u0, gains, Gradient.NONE)
        definite = bool(np.all(np.linalg.eigvalsh(L0) > 0))
        found[None] = (u0, L0 if definite else None)
        live = [q for q in range(len(ev.log_nu)) if np.isfinite(ev.log_nu[q])]
        if not self.by_mode or not ev.stable or len(live) < 2 or not definite:
            return [(None, u0, c0)], found
        l0 = ev.log_pf - 0.5 * u0 @ u0

        def bias(lq, d):
            return merge_error(np.exp(min(lq - l0, 0.0)), float(d @ L0 @ d))

        def missed(u, q, lq_floor=-np.inf):
            """The mass of mode q the expansion about u* misses, judged at u: the mode's
            height there (or lq_floor, if higher) times the quadratic's miss of l at u.
            None where the loop is unstable at u."""
            evu = self.cond.evaluate(self.theta(u), gains)
            if not (evu.stable and np.isfinite(evu.log_pf)):
                return None
            d = u - u0
            lu = evu.log_pf - 0.5 * u @ u
            nu = evu.log_nu[np.isfinite(evu.log_nu)]
            lq = max(lu + evu.log_nu[q] - logsumexp(nu), lq_floor)   # P_q = P ν_q / Σ ν
            return np.exp(min(lq - l0, 0.0)) * abs(np.expm1(-(lu - (l0 - 0.5 * d @ L0 @ d))))

        apart = {}
        values, grads = self.cond.share_gradients(self.theta(u0), gains, [(q,) for q in live])
        for q, lq, gq in zip(live, values - 0.5 * u0 @ u0,
                             self.prior.grad_standard(u0, grads) - u0):
            if not np.isfinite(lq):
                continue
            step = np.linalg.solve(L0, gq)
            if bias(lq + 0.5 * step @ gq, step) <= MERGE_ERROR:      # the Newton prediction
                continue
            # where the Newton step lands (the mode's peak is at least as high as the
            # mode there and at u*)
            m1 = missed(np.clip(u0 + step, -U_MAX, U_MAX), q, lq)
            if m1 is not None and m1 <= MERGE_ERROR:
                continue
            uq = search((q,), u0 + step, L0)[0]
            found[(q,)] = (uq, L0)
            mq = missed(uq, q)                                       # at the mode's peak
            if mq is None or mq > MERGE_ERROR:         # unstable there: a term (P = 1)
                apart[q] = uq
        if not apart:
            return [(None, u0, c0)], found
        rest = tuple(q for q in live if q not in apart)
        groups = [((q,), u, None) for q, u in apart.items()]
        if rest:
            ur = search(rest, u0, L0)[0]
            found[rest] = (ur, L0)
            groups.insert(0, (rest, ur, None))
        return groups, found

    def laplace(self, gains, start: dict | None = None) -> RobustResult:
        """Eq. (28), with a term for each failure mode that peaks apart (module docstring).
        ``start``: the ``searched`` maxima of a result for nearby gains, to warm-start the
        searches."""
        groups, found = self._groups(gains, start, False)
        r = _combine([self._point(u, c, gains=gains, modes=m) for m, u, c in groups])
        r.searched = found
        return r

    def laplace_gradient(self, gains, start: dict | None = None) -> RobustResult:
        """Eq. (28) and its exact total derivative with respect to the gains.

        For each term, d/dG [l(u*) - ½ ln det L(u*)] = ∂_G l - ½(∂_G ln det L + ∇_u ln det L
        · du*/dG), with du*/dG = L⁻¹ ∂²l/∂u∂G (implicit function theorem) and
        ∂_z ln det L = -Σ_m λ_m⁻¹ ∂²/∂s² ∂_z l(u* + s v_m), (λ_m, v_m) the eigenpairs of L;
        the sum's gradient weighs the terms' by their shares of it.
        """
        gains = np.asarray(gains, dtype=float)
        dps, grads = [], []
        groups, found = self._groups(gains, start, True)
        start = start or {}
        for modes, u, c in groups:
            dp, grad, du_dg = self._term_gradient(
                gains, u, modes, c, self._basis(start.get(modes, (None, None))[1]))
            dps.append(dp)
            grads.append(grad)
            if du_dg is not None and modes in found:     # the next search's predictor
                found[modes] = found[modes][:2] + (gains.copy(), du_dg)
        r = _combine(dps)
        r.searched = found
        if r.contributions is None:          # unstable: P = 1, flat
            r.grad_gains = np.zeros_like(gains)
        else:
            w = r.contributions / r.contributions.sum()
            r.grad_gains = w @ np.array(grads)
        return r

    def _term_gradient(self, gains, u, modes, c: Curvature | None = None, basis=None):
        """One term's design point, the gradient of its log (see
        :meth:`laplace_gradient`) and du*/dG (None where the loop is unstable).

        The third derivatives are second differences of ∇_u l and ∇_G l along an
        orthonormal basis V (the curvature step), with tr(L⁻¹ ∂L) taken as
        Σ_m (VᵀL⁻¹V)_mm v_mᵀ ∂L v_m: exact where V holds L's eigenvectors. Given the
        eigenvectors of the previous gains' L (above :data:`SHARED_POINTS` parameters),
        H comes from the same points (2 N_θ + 1 gradients): L moves little between the
        optimiser's steps, and at 20 storeys the gradient so taken with the previous
        evaluation's basis agreed with the exact one within 0.3 %. Without one, V is L's
        own eigenvectors, after H in full (4 N_θ + 1 gradients)."""
        if c is None or c.M is None:
            c = self.curvature(u, gains, with_gains=True, modes=modes, basis=basis)
        dp = self._point(u, c, gains=gains, modes=modes)
        if not dp.stable:
            return dp, np.zeros_like(gains), None
        lam = np.linalg.eigvalsh(dp.L)
        if np.any(lam <= 0):
            warnings.warn("the Hessian at the design point is not positive definite; "
                          "the asymptotic formula does not apply", RuntimeWarning)
        h = self.curvature_step
        if c.points is not None:
            V, gu, gg = c.points
        else:
            V = np.linalg.eigh(dp.L)[1]
            pts = np.concatenate([dp.u[None], dp.u + h * V.T, dp.u - h * V.T])
            _, gu, gg, _ = self.integrand_many(pts, gains, Gradient.BOTH, modes)
        k = V.shape[1]
        w = np.einsum("im,im->m", V, np.linalg.solve(dp.L, V))[:, None]   # (VᵀL⁻¹V)_mm
        # second differences along each basis vector, weighted by (VᵀL⁻¹V)_mm
        t_u = -np.sum(w * (gu[1:k + 1] - 2 * gu[0] + gu[k + 1:]) / h**2, 0)
        t_g = -np.sum(w * (gg[1:k + 1] - 2 * gg[0] + gg[k + 1:]) / h**2, 0)
        du_dg = np.linalg.solve(dp.L, c.M)
        return dp, gg[0] - 0.5 * (t_g + t_u @ du_dg), du_dg


def _bfgs_update(L: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """L (≈ -∇²l) updated by BFGS from a step s and the change y of -∇l along it; L
    unchanged where yᵀs ≤ 0 (the update would not stay positive definite)."""
    ys = float(y @ s)
    Ls = L @ s
    sLs = float(s @ Ls)
    if ys <= 1e-12 * np.sqrt(float(y @ y) * float(s @ s)) or sLs <= 0:
        return L
    return L - np.outer(Ls, Ls) / sLs + np.outer(y, y) / ys


def _asymmetry(H: np.ndarray) -> float:
    """|H - Hᵀ| / |H|: the finite-difference Hessian's noise."""
    return float(np.linalg.norm(H - H.T) / max(np.linalg.norm(H), 1e-300))


def _term_log_value(dp: DesignPoint) -> float | None:
    """ln of one term of eq. (28); None where the formula does not apply (unstable at the
    design point, or L not positive definite)."""
    sign, logdet = np.linalg.slogdet(dp.L)
    if not dp.stable or sign <= 0:
        return None
    return dp.l - 0.5 * logdet


def _combine(dps: list[DesignPoint]) -> RobustResult:
    logs = [_term_log_value(dp) for dp in dps]
    if any(v is None for v in logs):
        bad = next(dp for dp, v in zip(dps, logs) if v is None)
        return RobustResult(1.0, 0.0, "laplace", design_point=bad, design_points=dps)
    logs = np.array(logs)
    log_pf = min(float(logsumexp(logs)), 0.0)
    return RobustResult(float(np.exp(log_pf)), log_pf, "laplace",
                        design_point=dps[int(np.argmax(logs))], design_points=dps,
                        contributions=np.exp(logs))


def average(cond: ConditionalModel, gains, thetas: np.ndarray) -> RobustResult:
    """P(F|Θ) ≈ mean of P(F|θ_j) over the given draws θ_j (rows), with the estimator's
    coefficient of variation (independent draws assumed)."""
    thetas = np.atleast_2d(thetas)
    p = np.array([ev.pf for ev in cond.evaluate_many(thetas, gains)])
    mean = float(p.mean())
    cov = float(p.std(ddof=1) / np.sqrt(len(p)) / mean) if len(p) > 1 and mean > 0 else np.inf
    return RobustResult(mean, float(np.log(mean)) if mean > 0 else -np.inf, "average",
                        cov=cov, n=len(p))


def average_gradient(cond: ConditionalModel, gains, thetas: np.ndarray) -> RobustResult:
    """:func:`average` with the exact gain gradient of its logarithm,
    ∇ ln mean P_j = Σ_j P_j ∇ln P_j / Σ_j P_j (the draws are fixed, so it is smooth)."""
    thetas = np.atleast_2d(thetas)
    gains = np.asarray(gains, dtype=float)
    evs = cond.evaluate_many(thetas, gains, Gradient.GAINS)
    logp = np.array([e.log_pf if e.stable else 0.0 for e in evs])
    grads = np.array([e.grad_gains if e.stable else np.zeros_like(gains) for e in evs])
    top = logp.max()
    w = np.exp(logp - top)
    log_mean = top + np.log(w.mean())
    grad = (w[:, None] * grads).sum(0) / w.sum()
    p = np.exp(logp)
    mean = float(np.exp(log_mean))
    cov = float(p.std(ddof=1) / np.sqrt(len(p)) / mean) if len(p) > 1 and mean > 0 else np.inf
    return RobustResult(mean, float(log_mean), "average", cov=cov, n=len(p), grad_gains=grad)


def monte_carlo(model: RobustModel, gains, n: int, rng: np.random.Generator) -> RobustResult:
    """Direct Monte Carlo over the prior."""
    r = average(model.cond, gains, model.prior.sample(n, rng))
    r.method = "monte-carlo"
    return r


def importance_sampling(model: RobustModel, gains, n: int, rng: np.random.Generator,
                        laplace: RobustResult | None = None,
                        defensive: float = 0.1) -> RobustResult:
    """Importance sampling from a mixture of the Gaussians N(u_q*, L_q⁻¹) fitted at the
    design points of ``laplace`` (computed if not given), weighted by their terms, and the
    prior itself with weight ``defensive`` (which bounds every weight by P/defensive)."""
    laplace = laplace or model.laplace(gains)
    all_terms = (laplace.contributions if laplace.contributions is not None
                 else np.ones(len(laplace.design_points)))
    keep = [k for k, dp in enumerate(laplace.design_points) if dp.stable and dp.hessian_ok]
    if not keep:
        raise ValueError("no design point with a positive definite Hessian to sample around")
    dps = [laplace.design_points[k] for k in keep]
    terms = np.asarray(all_terms)[keep]
    alpha = np.append((1.0 - defensive) * terms / terms.sum(), defensive)
    means = [dp.u for dp in dps] + [np.zeros(model.n)]
    chols = [np.linalg.cholesky(np.linalg.inv(dp.L)) for dp in dps] + [np.eye(model.n)]
    pick = rng.choice(len(alpha), size=n, p=alpha)
    z = rng.standard_normal((n, model.n))
    u = np.empty((n, model.n))
    for k in range(len(alpha)):
        u[pick == k] = means[k] + z[pick == k] @ chols[k].T
    log_qk = []
    for k in range(len(alpha)):
        r = np.linalg.solve(chols[k], (u - means[k]).T).T
        log_qk.append(np.log(alpha[k]) - 0.5 * np.sum(r**2, 1) - np.log(np.diag(chols[k])).sum())
    log_q = logsumexp(np.array(log_qk), axis=0)
    log_phi = -0.5 * np.sum(u**2, 1)
    p = np.array([ev.pf for ev in model.cond.evaluate_many(model.theta(u), gains)])
    w = p * np.exp(log_phi - log_q)
    mean = float(w.mean())
    cov = float(w.std(ddof=1) / np.sqrt(n) / mean) if mean > 0 else np.inf
    return RobustResult(mean, float(np.log(mean)) if mean > 0 else -np.inf, "importance",
                        design_point=laplace.design_point, cov=cov, n=n,
                        design_points=laplace.design_points)
