"""The sampler itself against posteriors known exactly: the real `identification.sampler`
(MAP search, Laplace start, emcee's moves, burn-in) on a likelihood whose posterior in the
prior's standard coordinates is Gaussian and known in closed form.

- The sd of the draws equals the exact posterior sd (emcee's DESnookerMove, which we used
  to mix in, gives 0.8–0.9 of it: the first test fails with it).
- A small simulation-based calibration with the real sampler passes, and the same with
  the likelihood tempered so that the posterior is 25 % too narrow fails.
"""
import numpy as np
import pytest

from identification.sampler import sample
from rbrc_cosim.analysis.calibration import RANK_DRAWS, ranks_of, uniformity
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.model.loading import load_problem


class GaussianInU:
    """ln L(θ) = -Σ (u_i(θ) - y_i)² / (2 σ² τ), u = T⁻¹(θ): with the prior N(0, I) in u the
    posterior is N(y / (1 + σ²), σ² / (1 + σ²)) per coordinate when τ = 1; a temperature
    τ < 1 makes the sampled posterior narrower than that by about √τ."""

    def __init__(self, prior: PriorSet, y: np.ndarray, sigma: float, tau: float = 1.0):
        self.prior, self.y, self.sigma, self.tau = prior, y, sigma, tau

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        u = self.prior.to_standard(np.atleast_2d(theta))
        return -np.sum((u - self.y) ** 2, axis=1) / (2 * self.sigma**2 * self.tau)


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    path = tmp_path_factory.mktemp("b2") / "b2.toml"
    path.write_text(shear_building_toml(ShearBuildingSpec(2)))
    return PriorSet(load_problem(str(path)))


def test_draws_have_the_exact_posterior_sd(prior):
    """Four parameters (k, c of two storeys), informative data (σ = 0.05 in u, as the
    stiffnesses of Example 1), a long run: sd and mean within their Monte Carlo error."""
    dim = len(prior)
    y = np.array([0.3, -0.8, 1.2, 0.1])[:dim]
    sigma = 0.05
    ch = sample(GaussianInU(prior, y, sigma), prior, walkers=16, steps=2000, burn=300, seed=1)
    u = prior.to_standard(ch.theta.reshape(-1, dim))
    s_exact = sigma / np.sqrt(1 + sigma**2)
    ratio = u.std(0) / s_exact
    assert np.all(np.abs(ratio - 1) < 0.05), ratio
    assert np.all(np.abs(u.mean(0) - y / (1 + sigma**2)) < 0.1 * s_exact)


def sbc_ranks(prior, replications, tau, seed=0, sigma=0.1):
    """Ranks of u_true ~ N(0, I) among 99 thinned draws of the real sampler's posterior
    given y = u_true + σ ε (8 walkers × 150 steps, 40 of them burn-in)."""
    rng = np.random.default_rng(seed)
    dim = len(prior)
    out = np.empty((replications, dim), dtype=int)
    for r in range(replications):
        u_true = rng.standard_normal(dim)
        y = u_true + sigma * rng.standard_normal(dim)
        ch = sample(GaussianInU(prior, y, sigma, tau), prior, walkers=8, steps=150, burn=40,
                    seed=r)
        flat = ch.theta.reshape(-1, dim)
        idx = np.linspace(0, len(flat) - 1, RANK_DRAWS).round().astype(int)
        out[r] = ranks_of(prior.from_standard(u_true[None])[0], flat[idx])
    return out


@pytest.mark.slow
def test_sbc_of_the_real_sampler_passes_and_fails_for_a_posterior_25_percent_too_narrow(prior):
    """100 replications; the four parameters are exchangeable here, so their ranks are
    pooled (400): one χ² on 10 bins and the 50 % interval's coverage. The thresholds hold
    for any realisation of the chains (another CPU's BLAS can flip an accept/reject
    decision, and the chains are then others) but about one in 120: a calibrated sampler
    fails p > 0.001 one time in a thousand and |coverage − 0.5| < 0.075 (3 sd of 400
    ranks) one in 370; the 25 % too narrow posterior covers 0.387 on average (sd 0.024),
    and 0.45 is 2.6 sd above that (one in 210). Measured with seed 0: p 0.56 and coverage
    0.46; too narrow, p 1e-10 and coverage 0.36."""
    reps = 100
    for tau, passes in ((1.0, True), (0.75**2, False)):
        ranks = sbc_ranks(prior, reps, tau=tau).reshape(-1, 1)
        _, p = uniformity(ranks, RANK_DRAWS, 10)
        inside50 = np.mean((ranks >= 25) & (ranks <= 74))
        if passes:
            assert p[0] > 1e-3 and abs(inside50 - 0.5) < 0.075, (p, inside50)
        else:
            assert p[0] < 1e-3 and inside50 < 0.45, (p, inside50)
