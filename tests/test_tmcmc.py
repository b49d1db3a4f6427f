"""Transitional MCMC (issue 24) against closed forms:

- a linear-Gaussian model, whose evidence and posterior are known exactly;
- a bimodal likelihood with separated modes (6 prior sd apart, 20 of their own sd), whose
  mode masses and evidence are known: both modes found, each with its mass;
- the same numbers whatever the batching of the likelihood (what Dask workers change).
"""
import numpy as np
import pytest
from scipy.stats import multivariate_normal as mvn

from identification.tmcmc import tmcmc
from rbrc_cosim.errors import ParameterError
from identification.settings import Emcee, Tmcmc


def linear_gaussian(d=4, m=12, s=0.2, seed=0):
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((m, d))
    y = H @ rng.standard_normal(d) + s * rng.standard_normal(m)

    def ll(u):
        r = y[None] - u @ H.T
        return -0.5 * np.sum(r**2, 1) / s**2 - m * np.log(np.sqrt(2 * np.pi) * s)

    log_z = mvn(np.zeros(m), H @ H.T + s**2 * np.eye(m)).logpdf(y)
    cov = np.linalg.inv(np.eye(d) + H.T @ H / s**2)
    return ll, log_z, cov @ H.T @ y / s**2, cov


@pytest.mark.parametrize("seed", [1, 2])
def test_the_evidence_and_posterior_of_a_linear_gaussian_model(seed):
    ll, log_z, mean, cov = linear_gaussian()
    r = tmcmc(ll, 4, samples=1000, seed=seed)
    assert abs(r.log_evidence - log_z) < 3 * r.log_evidence_se, (r.log_evidence, log_z)
    assert 0.02 < r.log_evidence_se < 0.3
    sd = np.sqrt(np.diag(cov))
    # 1000 correlated samples: the mean within 0.15 sd, the sd within 15 %
    assert np.all(np.abs(r.u.mean(0) - mean) < 0.15 * sd)
    assert np.all(np.abs(r.u.std(0) / sd - 1) < 0.15)
    assert r.betas[-1] == 1.0 and np.all(np.diff(r.betas) > 0)


def test_separated_modes_are_both_found_with_their_mass():
    """L(u) = 0.3 N(u; (3, 0), 0.3²I) + 0.7 N(u; (-3, 0), 0.3²I): each mode's posterior mass
    is ∝ w_k N(μ_k; 0, (1 + 0.3²)I), 0.3 and 0.7 here (equal distances)."""
    mu, sd, wts = np.array([[3.0, 0.0], [-3.0, 0.0]]), 0.3, (0.3, 0.7)

    def ll(u):
        return np.logaddexp(*[np.log(w) + mvn(m, sd**2 * np.eye(2)).logpdf(u)
                              for w, m in zip(wts, mu)])

    log_z = np.log(sum(w * mvn(np.zeros(2), (1 + sd**2) * np.eye(2)).pdf(m)
                       for w, m in zip(wts, mu)))
    r = tmcmc(ll, 2, samples=2000, seed=4)
    right = r.u[:, 0] > 0
    assert abs(right.mean() - 0.3) < 0.05
    for side, m in ((right, mu[0]), (~right, mu[1])):   # each mode: N(μ/(1+s²), s²/(1+s²))
        assert np.all(np.abs(r.u[side].mean(0) - m / (1 + sd**2)) < 0.05)
        assert np.all(np.abs(r.u[side].std(0) / (sd / np.sqrt(1 + sd**2)) - 1) < 0.15)
    assert abs(r.log_evidence - log_z) < 3 * r.log_evidence_se


def _variance_ratio(dim, steps, reps, s=0.05):
    """Mean over ``reps`` runs of TMCMC's sample variance / the exact posterior variance,
    with its standard error: the prior N(0, I) and a likelihood N(u; m, s² I), 300
    samples per stage."""
    v = 1.0 / (1.0 + 1.0 / s**2)
    ratios = []
    for r in range(reps):
        m = 0.5 * np.random.default_rng(1000 + r).standard_normal(dim)
        res = tmcmc(lambda u: -0.5 * np.sum((u - m) ** 2, 1) / s**2, dim, samples=300,
                    chain_steps=steps, seed=r)
        ratios.append(res.u.var(0).mean() / v)
    return np.mean(ratios), np.std(ratios, ddof=1) / np.sqrt(reps)


@pytest.mark.slow
def test_short_chains_leave_twenty_dimensions_narrow_and_longer_ones_do_not():
    """The resampling between stages thins the population; each chain's Metropolis steps
    restore its spread. At 20 dimensions 20 steps leave the posterior's variance about
    4 % low (the SBC's TMCMC runs at the quick settings came out a little narrow); 80
    steps restore it (docs/findings/identification.md)."""
    short, se_short = _variance_ratio(20, 20, 16)
    long, se_long = _variance_ratio(20, 80, 16)
    assert short < 1 - 5 * se_short and short < 0.98, (short, se_short)
    assert abs(long - 1) < max(4 * se_long, 0.015), (long, se_long)


def test_short_chains_in_many_dimensions_are_warned_of():
    """Fewer Metropolis steps than twice the parameters: the posterior's note says the
    widths come out a few % narrow and what to give instead."""
    from identification.identify import tmcmc_chains
    from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
    from rbrc_cosim.model.priors import PriorSet
    from rbrc_cosim.model.loading import parse_problem
    prior = PriorSet(parse_problem(shear_building_toml(ShearBuildingSpec(6)), "b6"))
    assert len(prior) == 12

    def flat(theta):
        return np.zeros(len(theta))
    short = tmcmc_chains(flat, prior, samples=20, seed=0, chain_steps=20)
    assert any("--chain-steps 48" in w for w in short.warnings), short.warnings
    long = tmcmc_chains(flat, prior, samples=20, seed=0, chain_steps=24)
    assert not any("chain-steps" in w for w in long.warnings), long.warnings


def test_the_same_numbers_whatever_the_batching():
    ll, *_ = linear_gaussian()

    def reversed_map(fn, parts):     # another order of evaluation, as workers would
        return [fn(p) for p in parts[::-1]][::-1]

    a = tmcmc(ll, 4, samples=200, chain_steps=3, seed=7)
    b = tmcmc(ll, 4, samples=200, chain_steps=3, seed=7, batch=17, map_fn=reversed_map)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.log_evidence == b.log_evidence
    c = tmcmc(ll, 4, samples=200, chain_steps=3, seed=8)
    assert not np.array_equal(a.u, c.u)


def test_bad_settings_and_an_impossible_likelihood():
    ll, *_ = linear_gaussian()
    with pytest.raises(ParameterError, match="at least 10 samples"):
        tmcmc(ll, 4, samples=5)
    with pytest.raises(ParameterError, match="must be ≥ 1"):
        tmcmc(ll, 4, chain_steps=0)
    with pytest.raises(ParameterError, match="do not overlap"):
        tmcmc(lambda u: np.full(len(u), -np.inf), 2, samples=20)


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    path = tmp_path_factory.mktemp("tmcmc") / "run.nc"
    r = CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                 "--seed", "2", "--duration", "20", "--out", str(path)])
    assert r.exit_code == 0, r.output
    return path


def test_rbrc_identify_by_tmcmc_writes_the_evidence(record, tmp_path):
    import json

    from click.testing import CliRunner

    from identification import load_posterior
    from rbrc_cosim.cli import cli
    out = tmp_path / "post.nc"
    r = CliRunner().invoke(cli, ["identify", str(record), "--problem", "four-storey",
                                 "--sampler", "tmcmc", "--samples", "60", "--out", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["sampler"] == "tmcmc" and np.isfinite(d["log_evidence"]) and d["stages"] > 1
    post = load_posterior(out)
    assert post.attrs["sampler"] == "tmcmc"
    assert float(post.attrs["log_evidence"]) == d["log_evidence"]
    assert post["k_1"].shape == (1, 60)
    bad = CliRunner().invoke(cli, ["identify", str(record), "--problem", "four-storey",
                                   "--sampler", "tmcmc", "--checkpoint", str(tmp_path / "c.h5"),
                                   "--out", str(out)])
    assert bad.exit_code == 2 and "not checkpointed" in bad.output
    fewer = CliRunner().invoke(cli, ["identify", str(record), "--problem", "four-storey",
                                     "--sampler", "tmcmc", "--samples", "60",
                                     "--chain-steps", "3", "--out", str(out), "--json"])
    assert fewer.exit_code == 0, fewer.output       # the chains' length reaches TMCMC
    assert json.loads(fewer.stdout)["log_evidence"] != d["log_evidence"]
    none = CliRunner().invoke(cli, ["identify", str(record), "--problem", "four-storey",
                                    "--sampler", "tmcmc", "--chain-steps", "0",
                                    "--out", str(out)])
    assert none.exit_code == 2 and "--chain-steps" in none.output


@pytest.mark.slow
def test_tmcmc_and_emcee_agree_on_example_1(record):
    """The same record's posterior by both samplers: means within 0.5 of the combined sd,
    sds within 20 %."""
    from identification import identify
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    t = identify(p, record, sampler=Tmcmc(samples=500), seed=1)
    e = identify(p, record, sampler=Emcee(steps=1000), seed=1)
    for n in p.uncertain:
        a, b = t.posterior[n].values.ravel(), e.posterior[n].values.ravel()
        assert abs(a.mean() - b.mean()) < 0.5 * np.hypot(a.std(), b.std()), n
        assert abs(a.std() / b.std() - 1) < 0.2, n


@pytest.mark.slow
def test_the_same_posterior_on_two_dask_workers(record):
    from identification import identify
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    a = identify(p, record, sampler=Tmcmc(samples=40), seed=3)
    b = identify(p, record, sampler=Tmcmc(samples=40, workers=2), seed=3)
    assert a.chains.log_evidence == b.chains.log_evidence
    np.testing.assert_array_equal(a.chains.theta, b.chains.theta)
