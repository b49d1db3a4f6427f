"""Vanmarcke's first passage as a design criterion (issue 41): the spectral moments by
series of the lag covariances against the frequency grid, ln P against the validation's
own Vanmarcke route, its exact gradient against central differences, and the criterion
carried from ``rbrc design`` through the record to ``rbrc evaluate``."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability import clumping
from rbrc_cosim.reliability.conditional import ConditionalModel, Gradient
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.reliability.first_passage import spectral_moments, vanmarcke_pf
from rbrc_cosim.reliability.response import moments, stationary_response


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def _l8_gains(ex1):
    return np.concatenate([ex1.controllers["C3"].paper_gains, [5.0, -3.0, 2.0, 1.0, -1.0]])


@pytest.mark.parametrize("mu", [0.999, -0.97, 0.3])
def test_the_series_quadrature_sums_one_over_k_squared(mu):
    """N_o and N_a of a 1×1 Φ = μ against the sums themselves (1/k² to k = 10⁶)."""
    s = clumping.Series.of(np.array([[mu]]))
    k = np.arange(1, 10**6 + 1, dtype=float)
    odd = np.sum(mu ** k[::2] / k[::2] ** 2)
    alt = np.sum((-mu) ** k / k**2)
    assert s.Phi[0, 0] * s.No[0, 0] == pytest.approx(odd, rel=1e-10)
    assert -s.Phi[0, 0] * s.Na[0, 0] == pytest.approx(alt, rel=1e-10)


def test_a_lightly_damped_mode_rotation_block():
    """A complex pair (a 2×2 rotation, |μ| = 0.9995, 3° a step) against the sums."""
    rho, phi = 0.9995, math.radians(3.0)
    P = rho * np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    s = clumping.Series.of(P)
    k = np.arange(1, 200001)
    powers = rho ** k * np.cos(k * phi)          # (Φᵏ)₀₀
    assert (P @ s.No)[0, 0] == pytest.approx(np.sum((powers / k**2)[::2]), rel=1e-9)
    assert (-P @ s.Na)[0, 0] == pytest.approx(np.sum((-1.0) ** k * powers / k**2), rel=1e-9)


@pytest.mark.parametrize("name", ["C3", "L8"])
def test_the_spectral_moments_agree_with_the_frequency_grid(ex1, name):
    """λ₁/λ₀ and λ₂/λ₀ of every quantity, the control force (measurement noise through b)
    included, by the series and by 65536 frequencies of the closed loop's response."""
    lay = Layout.of(ex1, name)
    gains = np.array(ex1.controllers["C3"].paper_gains) if name == "C3" else _l8_gains(ex1)
    cond = ConditionalModel(ex1, lay)
    cl = cond.closed_loop(PriorSet(ex1).sample(1, np.random.default_rng(3))[0], gains)
    resp = stationary_response(cl)
    m = moments(resp.Sigma, cl)
    sp = clumping.spectral(cl, resp.Sigma, m.var, clumping.Series.of(cl.Phi))
    grid = spectral_moments(cl, 65536)
    assert np.any(np.abs(cl.b) > 0)                       # the noise path is exercised
    assert np.allclose(sp.l1 / sp.l0, grid[:, 1] / grid[:, 0], rtol=1e-6, atol=0)
    assert np.allclose(sp.l2 / sp.l0, grid[:, 2] / grid[:, 0], rtol=1e-6, atol=0)


def test_log_pf_is_the_validations_vanmarcke(ex1):
    """The criterion against first_passage.vanmarcke_pf (its moments on a 4096-point grid)
    at five prior draws, and it is below Rice's wherever the modes clump."""
    lay = Layout.of(ex1, "C3")
    gains = ex1.controllers["C3"].paper_gains
    vm = ConditionalModel(ex1, lay, "vanmarcke")
    rice = ConditionalModel(ex1, lay)
    for th in PriorSet(ex1).sample(5, np.random.default_rng(8)):
        p = vm.evaluate(th, gains).pf
        assert p == pytest.approx(vanmarcke_pf(vm.closed_loop(th, gains), vm.thresholds,
                                               vm.T), rel=1e-5)
        assert p < rice.evaluate(th, gains).pf


@pytest.mark.parametrize("name", ["C3", "L8"])
def test_the_gradient_against_central_differences(ex1, name):
    lay = Layout.of(ex1, name)
    gains = np.array(ex1.controllers["C3"].paper_gains) if name == "C3" else _l8_gains(ex1)
    cond = ConditionalModel(ex1, lay, "vanmarcke")
    th = PriorSet(ex1).sample(2, np.random.default_rng(1))
    ev = cond.evaluate(th[0], gains, Gradient.BOTH)

    def central(f, x, i):
        h = 1e-5 * max(1.0, abs(x[i]))
        e = np.zeros_like(x)
        e[i] = h
        return (f(x + e) - f(x - e)) / (2 * h)

    gt = [central(lambda t: cond.evaluate(t, gains).log_pf, th[0], i) for i in range(len(th[0]))]
    gg = [central(lambda g: cond.evaluate(th[0], g).log_pf, gains, i) for i in range(len(gains))]
    assert np.allclose(ev.grad_theta, gt, rtol=2e-5, atol=2e-5 * np.max(np.abs(gt)))
    assert np.allclose(ev.grad_gains, gg, rtol=2e-5, atol=2e-5 * np.max(np.abs(gg)))
    # rows assembled together, and a failure mode's share, by their own routes
    many = cond.evaluate_many(th, gains, Gradient.BOTH)[0]
    assert np.allclose(many.grad_theta, ev.grad_theta, rtol=1e-9)
    assert np.allclose(many.grad_gains, ev.grad_gains, rtol=1e-9)
    values, grads = cond.share_gradients(th[1], gains, [(0,), (1, 2)])
    one = cond.evaluate(th[1], gains, Gradient.THETA, share=(1, 2))
    assert values[1] == pytest.approx(one.log_pf, rel=1e-12)
    assert np.allclose(grads[1], one.grad_theta, rtol=1e-9)
    share = [central(lambda t: cond.evaluate(t, gains, share=(0,)).log_pf, th[1], i)
             for i in range(len(th[1]))]
    assert np.allclose(grads[0], share, rtol=2e-5, atol=2e-5 * np.max(np.abs(share)))


def test_a_vanmarcke_design_is_optimal_for_its_own_criterion(ex1):
    """C2's gain designed for Vanmarcke's P(F|Θ) beats the Rice design judged by it, and
    each criterion's P(F|Θ) is checked on fresh draws by its own P(F|θ)."""
    vm = r.design(ex1, "C2", criterion="vanmarcke", check_draws=400)
    rice = r.design(ex1, "C2", check_draws=0)
    judged = r.evaluate(ex1, rice.controller, criterion="vanmarcke").robust.pf
    assert vm.pf <= judged * (1 + 1e-4)        # the two optima are 0.1 % apart in the gain
    assert vm.pf < rice.pf
    # a minimum of its own criterion: 2 % either side of the gain is worse by it
    for f in (0.98, 1.02):
        moved = r.Controller.of(ex1, "C2", vm.gains * f)
        assert r.evaluate(ex1, moved, criterion="vanmarcke").robust.pf > vm.pf
    assert vm.criterion == "vanmarcke" and vm.to_dict()["criterion"] == "vanmarcke"
    assert vm.check.agrees, vm.check.message()


def test_the_criterion_goes_from_design_through_the_record_to_evaluate(tmp_path):
    out = tmp_path / "c2.nc"
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--criterion",
                                   "vanmarcke", "--check-draws", "0", "--starts", "1",
                                   "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    designed = json.loads(res.output)
    assert designed["criterion"] == "vanmarcke"
    res = CliRunner().invoke(cli, ["evaluate", "four-storey", "--design", str(out), "--json"])
    assert res.exit_code == 0, res.output
    back = json.loads(res.output)
    assert back["criterion"] == "vanmarcke"
    assert back["pf_robust"] == pytest.approx(designed["pf_robust"], rel=1e-6)
    res = CliRunner().invoke(cli, ["evaluate", "four-storey", "--design", str(out),
                                   "--criterion", "rice", "--json"])
    assert json.loads(res.output)["pf_robust"] > back["pf_robust"]
    text = CliRunner().invoke(cli, ["evaluate", "four-storey", "--design", str(out)]).output
    assert "by Vanmarcke's first passage" in text


def test_a_criterion_without_a_gradient_is_refused(ex1):
    with pytest.raises(ParameterError, match="discrete first passage is sampled"):
        r.design(ex1, "C2", criterion="discrete")
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--criterion",
                                   "discrete"])
    assert res.exit_code == 2 and "Traceback" not in res.output
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C3", "--method", "lqg",
                                   "--criterion", "vanmarcke"])
    assert res.exit_code == 2 and "--method reliability" in res.output
