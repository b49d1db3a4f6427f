"""Prior PDFs p(θ|Θ) of the uncertain parameters and their standard coordinates.

Each parameter is mapped one to one onto a standard normal coordinate u (θ = T(u), the
Rosenblatt transform of independent marginals). The design point of eq. (28) is searched
for in u, where p(θ|Θ)dθ = φ(u)du.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import special

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.problem import Prior, Problem


@dataclass(frozen=True)
class Marginal:
    """One parameter's prior in a form that maps u ↔ θ."""

    kind: str
    loc: float          # normal: mean; lognormal: ln median; uniform: lower
    scale: float        # normal: sd; lognormal: sd of ln θ; uniform: width
    lower: float = -math.inf   # truncation, normal only
    upper: float = math.inf

    @functools.cached_property
    def _cdf_bounds(self) -> tuple[float, float]:
        return (special.ndtr((self.lower - self.loc) / self.scale),
                special.ndtr((self.upper - self.loc) / self.scale))

    def from_standard(self, u: np.ndarray) -> np.ndarray:
        """θ = T(u)."""
        u = np.asarray(u, dtype=float)
        if self.kind == "truncated-normal":
            a, b = self._cdf_bounds
            if a == 0.0 and b == 1.0:
                return self.loc + self.scale * u
            p = a + special.ndtr(u) * (b - a)
            return self.loc + self.scale * special.ndtri(p)
        if self.kind == "lognormal":
            return np.exp(self.loc + self.scale * u)
        return self.loc + self.scale * special.ndtr(u)

    def dtheta_du(self, u: np.ndarray) -> np.ndarray:
        """dT/du, for the chain rule from θ-gradients to u-gradients."""
        u = np.asarray(u, dtype=float)
        if self.kind == "truncated-normal":
            a, b = self._cdf_bounds
            if a == 0.0 and b == 1.0:
                return np.full_like(u, self.scale)
            z = (self.from_standard(u) - self.loc) / self.scale
            return self.scale * (b - a) * np.exp(-0.5 * (u**2 - z**2))
        if self.kind == "lognormal":
            return self.scale * self.from_standard(u)
        return self.scale * np.exp(-0.5 * u**2) / math.sqrt(2 * math.pi)

    def to_standard(self, theta: np.ndarray) -> np.ndarray:
        """u = T⁻¹(θ)."""
        theta = np.asarray(theta, dtype=float)
        if self.kind == "truncated-normal":
            a, b = self._cdf_bounds
            z = (theta - self.loc) / self.scale
            if a == 0.0 and b == 1.0:
                return z
            return special.ndtri((special.ndtr(z) - a) / (b - a))
        if self.kind == "lognormal":
            return (np.log(theta) - self.loc) / self.scale
        return special.ndtri((theta - self.loc) / self.scale)

    def logpdf(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.kind == "truncated-normal":
                a, b = self._cdf_bounds
                z = (theta - self.loc) / self.scale
                out = -0.5 * z**2 - math.log(self.scale * math.sqrt(2 * math.pi) * (b - a))
                return np.where((theta >= self.lower) & (theta <= self.upper), out, -np.inf)
            if self.kind == "lognormal":
                lt = np.log(theta)
                out = (-0.5 * ((lt - self.loc) / self.scale) ** 2 - lt
                       - math.log(self.scale * math.sqrt(2 * math.pi)))
                return np.where(theta > 0, out, -np.inf)
            inside = (theta >= self.loc) & (theta <= self.loc + self.scale)
            return np.where(inside, -math.log(self.scale), -np.inf)


def marginal(prior: Prior, nominal: float) -> Marginal:
    """The prior's marginal, centred on the parameter's nominal value (its mean for the
    truncated Gaussian, its median for the lognormal)."""
    if prior.kind == "truncated-normal":
        sd = prior.sd if prior.sd is not None else prior.cov * abs(nominal)
        lo = -math.inf if prior.lower is None else prior.lower
        hi = math.inf if prior.upper is None else prior.upper
        return Marginal("truncated-normal", nominal, sd, lo, hi)
    if prior.kind == "lognormal":
        s = prior.log_sd if prior.log_sd is not None else math.sqrt(math.log1p(prior.cov**2))
        return Marginal("lognormal", math.log(nominal), s)
    return Marginal("uniform", prior.lower, prior.upper - prior.lower)


class PriorSet:
    """The joint prior of the problem's uncertain parameters (independent marginals)."""

    def __init__(self, problem: Problem):
        self.names = problem.uncertain
        self.marginals = [marginal(problem.parameters[n].prior, problem.parameters[n].nominal)
                          for n in self.names]
        self._group()

    def _group(self) -> None:
        """The marginals by kind, mapped a kind at once (the formulas of
        :class:`Marginal`): a design point's search maps u every step."""
        ms = self.marginals
        kinds = ["lognormal" if m.kind == "lognormal" else "uniform" if m.kind == "uniform"
                 else "affine" if m._cdf_bounds == (0.0, 1.0) else "truncated" for m in ms]
        self._cols = {k: np.array([i for i, c in enumerate(kinds) if c == k], int)
                      for k in ("lognormal", "affine", "truncated", "uniform")}
        self._loc = np.array([m.loc for m in ms], float)
        self._scale = np.array([m.scale for m in ms], float)
        bounds = np.array([m._cdf_bounds for m in ms], float).reshape(-1, 2)
        self._a, self._b = bounds[:, 0], bounds[:, 1]

    def __len__(self) -> int:
        return len(self.names)

    def from_standard(self, u: np.ndarray) -> np.ndarray:
        """θ = T(u) (each column by its marginal's :meth:`Marginal.from_standard`)."""
        u = np.asarray(u, dtype=float)
        theta = np.empty(np.broadcast_shapes(u.shape, self._loc.shape))
        loc, scale, cols = self._loc, self._scale, self._cols
        for kind, c in cols.items():
            if not len(c):
                continue
            x = u[..., c]
            if kind == "lognormal":
                theta[..., c] = np.exp(loc[c] + scale[c] * x)
            elif kind == "affine":
                theta[..., c] = loc[c] + scale[c] * x
            elif kind == "truncated":
                a, b = self._a[c], self._b[c]
                theta[..., c] = loc[c] + scale[c] * special.ndtri(a + special.ndtr(x) * (b - a))
            else:
                theta[..., c] = loc[c] + scale[c] * special.ndtr(x)
        return theta

    def to_standard(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        return np.stack([m.to_standard(theta[..., i]) for i, m in enumerate(self.marginals)], -1)

    def dtheta_du(self, u: np.ndarray) -> np.ndarray:
        """dT/du (each column by its marginal's :meth:`Marginal.dtheta_du`)."""
        u = np.asarray(u, dtype=float)
        d = np.empty(np.broadcast_shapes(u.shape, self._loc.shape))
        loc, scale, cols = self._loc, self._scale, self._cols
        theta = None
        for kind, c in cols.items():
            if not len(c):
                continue
            x = u[..., c]
            if kind in ("lognormal", "truncated") and theta is None:
                theta = self.from_standard(u)
            if kind == "lognormal":
                d[..., c] = scale[c] * theta[..., c]
            elif kind == "affine":
                d[..., c] = scale[c]
            elif kind == "truncated":
                z = (theta[..., c] - loc[c]) / scale[c]
                d[..., c] = scale[c] * (self._b[c] - self._a[c]) * np.exp(-0.5 * (x**2 - z**2))
            else:
                d[..., c] = scale[c] * np.exp(-0.5 * x**2) / math.sqrt(2 * math.pi)
        return d

    def logpdf(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        return sum(m.logpdf(theta[..., i]) for i, m in enumerate(self.marginals))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.from_standard(rng.standard_normal((n, len(self))))

    def grad_standard(self, u: np.ndarray, grad_theta: np.ndarray) -> np.ndarray:
        """∇_u of a function from its θ-gradient at u (the chain rule through T)."""
        return grad_theta * self.dtheta_du(u)


class FittedGaussian:
    """A Gaussian N(m, C) in the prior's standard coordinates u, in place of the prior:
    the redesign from a posterior by eq. (28) (§3.2 of the paper), with m and C the mean
    and covariance of the posterior draws' u = T⁻¹(θ).

    Its own standard coordinates are v with u = m + R v (C = R Rᵀ, Cholesky), so that
    p(θ|D) dθ ≈ φ(v) dv and :class:`~rbrc_cosim.reliability.robust.RobustModel` expands
    in v exactly as it does in u for the prior."""

    label = "a Gaussian fitted to posterior draws"

    def __init__(self, prior: PriorSet, mean: np.ndarray, cov: np.ndarray):
        self.prior = prior
        self.names = prior.names
        self.mean = np.asarray(mean, dtype=float)
        self.cov = np.asarray(cov, dtype=float)
        self.R = np.linalg.cholesky(self.cov)

    @classmethod
    def fit(cls, prior: PriorSet, thetas: np.ndarray) -> "FittedGaussian":
        """The Gaussian of the draws' standard coordinates (rows of ``thetas``)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        n = len(prior)
        if len(thetas) < 2 * n + 2:
            raise ProblemError(f"a Gaussian fitted to {len(thetas)} posterior draws of {n} "
                               f"parameters is not determined; give at least {2 * n + 2}")
        u = prior.to_standard(thetas)
        if not np.all(np.isfinite(u)):
            raise ProblemError("some posterior draws lie outside the prior's support")
        cov = np.atleast_2d(np.cov(u, rowvar=False))
        if not np.all(np.linalg.eigvalsh(cov) > 1e-12 * max(1.0, float(np.trace(cov)))):
            raise ProblemError("the posterior draws' covariance is singular (a parameter "
                               "that never moved, or two that move together)")
        return cls(prior, u.mean(0), cov)

    def __len__(self) -> int:
        return len(self.prior)

    def to_prior_standard(self, v: np.ndarray) -> np.ndarray:
        return self.mean + np.asarray(v, dtype=float) @ self.R.T

    def from_standard(self, v: np.ndarray) -> np.ndarray:
        return self.prior.from_standard(self.to_prior_standard(v))

    def to_standard(self, theta: np.ndarray) -> np.ndarray:
        u = self.prior.to_standard(theta)
        return np.linalg.solve(self.R, (u - self.mean).T).T

    def grad_standard(self, v: np.ndarray, grad_theta: np.ndarray) -> np.ndarray:
        """∇_v from the θ-gradient: Rᵀ (∇_θ ∘ dT/du) (rows: one per point)."""
        return self.prior.grad_standard(self.to_prior_standard(v), grad_theta) @ self.R

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.from_standard(rng.standard_normal((n, len(self))))
