"""Designs whose P(F|Θ) holds by sampling (issue 41): the sampling route of eq. (25) with
common random numbers, its gradient, the check of the final gains on fresh draws, and the
continuation in the number of lags that lets eq. (12) use a long memory."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from rbrc_cosim.designer import continuation
from rbrc_cosim.designer.integral import routed
from rbrc_cosim.designer.optimiser import optimise_gains
from rbrc_cosim.designer.sampling_check import SamplingCheck, checked
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.reliability.robust import average, average_gradient


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def test_the_stages_of_a_long_memory_start_from_c3_and_double(ex1):
    got = [s.lags for s in continuation.stages(Layout.of(ex1, "L32"))]
    assert got == [tuple(range(3)), tuple(range(8)), tuple(range(16)), tuple(range(32))]
    assert [len(s.lags) for s in continuation.stages(Layout.of(ex1, "L16"))] == [3, 8, 16]
    c3 = Layout.of(ex1, "C3")
    assert continuation.stages(c3) == [c3]
    padded = continuation.padded(np.array([1.0, 2.0, 3.0]), Layout.of(ex1, "L8"))
    assert padded.tolist() == [1.0, 2.0, 3.0] + [0.0] * 5


def test_a_padded_shorter_controller_is_the_same_controller(ex1):
    """The new lags' zero gains leave P(F|θ) as it was: each stage starts where the last
    ended (a different route: the 3-lag and the 8-lag closed loops)."""
    theta = PriorSet(ex1).sample(5, np.random.default_rng(4))
    g3 = np.array(ex1.controllers["C3"].paper_gains)
    p3 = [e.pf for e in ConditionalModel(ex1, Layout.of(ex1, "C3")).evaluate_many(theta, g3)]
    l8 = Layout.of(ex1, "L8")
    p8 = [e.pf for e in ConditionalModel(ex1, l8).evaluate_many(
        theta, continuation.padded(g3, l8))]
    assert np.allclose(p3, p8, rtol=1e-9, atol=0)


def test_the_sampling_route_gradient_against_central_differences(ex1):
    lay = Layout.of(ex1, "L8")
    cond = ConditionalModel(ex1, lay)
    draws = PriorSet(ex1).sample(40, np.random.default_rng(2))
    g = continuation.padded(np.array([120.0, -20.0, -15.0]), lay)
    g[3:] = [5.0, -3.0, 2.0, 1.0, -1.0]
    res = average_gradient(cond, g, draws)
    for i in (0, 3, 7):
        h = 1e-4 * max(1.0, abs(g[i]))
        up, down = g.copy(), g.copy()
        up[i] += h
        down[i] -= h
        fd = (average(cond, up, draws).log_pf - average(cond, down, draws).log_pf) / (2 * h)
        assert res.grad_gains[i] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_c3_by_the_sampling_route_agrees_with_plain_monte_carlo(ex1):
    """C3 designed on 300 prior draws (common random numbers): its claim against 4000
    fresh draws, within 3 s.e.; and eq. (28)'s C3 against the same, within 3 s.e."""
    d = r.design(ex1, "C3", integral="sampling", n_draws=300, starts=1)
    assert d.over == "prior draws" and d.robust.n == 300
    assert d.check.n == 4000 and d.check.unstable == 0
    assert abs(d.check.z) <= 3, d.check
    e = r.design(ex1, "C3", starts=1)
    assert e.check.agrees and abs(e.check.z) <= 3, e.check


def test_the_check_flags_a_design_point_blind_to_an_unstable_region(ex1):
    """The 16-lag layout optimised by eq. (28) from zero and two random gains without
    continuation (as the designer did before): a small region of the prior gives an unstable loop, which
    the expansion about the design point cannot see; the check finds it and says so."""
    d = optimise_gains(ex1, "L16", starts=3, support=False)
    d = checked(d, routed(ex1, "prior"), 4000, 0)
    assert d.check.unstable > 0 and not d.check.agrees
    assert "unstable loop" in d.check.message()
    assert d.support.unstable > 0          # what the penalty watches, had it been on


def test_stability_over_the_support_keeps_the_same_search_stable(ex1):
    """The same search with the support's penalty on (the designer's default): it ends
    stable at every support point and on all 4000 fresh draws, and its claim holds."""
    d = checked(optimise_gains(ex1, "L16", starts=3), routed(ex1, "prior"), 4000, 0)
    assert d.support.unstable == 0 and d.support.slowest_decay > 0.01
    assert d.check.unstable == 0 and d.check.agrees, d.check
    assert d.to_dict()["stability"] == d.support.to_dict()


@pytest.mark.slow
def test_a_16_lag_design_holds_by_sampling(ex1):
    """Issue 41's first check: eq. (12) on the roof displacement, lags 0-15, designed by
    the sampling route (with continuation): P(F|Θ) ≤ 1e-4 on 4000 fresh prior draws, none
    of them unstable, and the claim within 3 s.e. of them."""
    d = r.design(ex1, "L16", integral="sampling", starts=1)
    assert d.check.pf <= 1e-4 and d.check.unstable == 0, d.check
    assert abs(d.check.z) <= 3, d.check


def test_a_check_says_what_disagrees():
    c = SamplingCheck(1e-3, 5e-3, 1e-3, 4000, 3)
    assert not c.agrees and c.z == pytest.approx(-4.0)
    msg = c.message()
    assert "4.0 combined s.e. below" in msg and "3 of 4000 prior draws" in msg
    assert SamplingCheck(1e-3, 1.1e-3, 1e-4, 4000, 0).message() is None
    assert SamplingCheck(0.0, 0.0, 0.0, 10, 0).agrees
    # eq. (28)'s own error allowed beside the s.e. (a 40-storey C3: 2.8 % high, 4.7 s.e.)
    big = SamplingCheck(0.0737, 0.0717, 0.00043, 4000, 0)
    assert not big.agrees and "4.7 combined s.e. above" in big.message()
    assert SamplingCheck(0.0737, 0.0717, 0.00043, 4000, 0, tolerance=0.1).agrees
    assert not SamplingCheck(0.0737, 0.0717, 0.00043, 4000, 1, tolerance=0.1).agrees
    assert SamplingCheck(2e-3, 1e-3, 3e-4, 4000, 0, claimed_se=3e-4).z == pytest.approx(
        1e-3 / np.hypot(3e-4, 3e-4))


def test_the_route_and_its_draws_are_checked(ex1):
    with pytest.raises(ParameterError, match="not a route of P"):
        r.design(ex1, "C2", integral="simulation")
    with pytest.raises(ParameterError, match="at least 10 draws"):
        r.design(ex1, "C2", integral="sampling", n_draws=3)


def test_rbrc_design_by_sampling_records_its_route_and_check(tmp_path, ex1):
    out = tmp_path / "c2.nc"
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--integral",
                                   "sampling", "--draws", "200", "--check-draws", "500",
                                   "--starts", "1", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)
    assert got["over"] == "prior draws" and got["draws"] == 200
    assert got["check"]["n"] == 500 and got["check"]["agrees"] is True
    import xarray as xr
    with xr.open_dataset(out) as ds:
        assert ds.attrs["over"] == "prior draws"
        assert float(ds["pf_sampled"]) == pytest.approx(got["check"]["pf"])
        assert ds["pf_sampled"].attrs["draws"] == 500
    text = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--starts", "1",
                                    "--check-draws", "300"])
    assert text.exit_code == 0 and "sampling check:" in text.output and "agrees" in text.output
    bad = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--integral", "mc"])
    assert bad.exit_code == 2 and "laplace" in bad.output


def test_a_design_on_thinned_posterior_draws_is_checked_on_the_rest(ex1):
    """Thinning keeps what it leaves out; the redesign's check uses those draws, not the
    prior's (the golden redesign: 200 of 672 draws designed on, 472 checked)."""
    from rbrc_cosim.model.uncertainty import Draws
    values = PriorSet(ex1).sample(50, np.random.default_rng(5))
    thin = Draws(values).thinned(20)
    assert len(thin) == 20 and len(thin.unused) == 30
    together = np.vstack([thin.values, thin.unused])
    assert sorted(map(tuple, together)) == sorted(map(tuple, values))
    d = r.design(ex1, "C2", theta=thin, starts=1, check_draws=1000)
    assert d.check.over == "posterior" and d.check.n == 30
    assert d.check.claimed_se > 0 and d.check.tolerance == 0.0
    assert r.design(ex1, "C2", theta=Draws(values), starts=1).check is None   # all used


def test_counts_are_checked_before_the_work(ex1):
    c3 = r.Controller.of(ex1, "C3")
    for kw in (dict(check_draws=-3), dict(check_draws=2.5),
               dict(chains=0, first_passage=("discrete",))):
        with pytest.raises(ParameterError, match="whole number"):
            r.evaluate(ex1, c3, **kw)
    with pytest.raises(ParameterError, match="whole number ≥ 0, got -1"):
        r.design(ex1, "C2", check_draws=-1)
