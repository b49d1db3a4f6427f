"""Eqs. (22)-(24) and the gradients of ln P(F|θ)."""
import math

import numpy as np
import pytest

from rbrc_cosim.reliability.conditional import Gradient, log_pf_from_moments, log_pf_shares
from rbrc_cosim.reliability.response import Moments

from .conftest import models, paper_gains


def test_passive_nominal_failure_probability(four_storey):
    """The notes' independent calculation: P(F|θ_nominal) ≈ 0.534 for the passive AMD."""
    cond, _ = models(four_storey, "passive")
    assert cond.evaluate(cond.family.nominal_theta(), []).pf == pytest.approx(0.534, abs=0.001)


def test_rice_formula_by_hand():
    var, var_rate = np.array([1e-4, 4e-2]), np.array([1e-2, 9.0])
    beta, T = np.array([0.02, 0.5]), 20.0
    logp, *_ = log_pf_from_moments(Moments(var, var_rate), beta, T)
    nu = np.sqrt(var_rate / var) / math.pi * np.exp(-beta**2 / (2 * var))
    assert logp == pytest.approx(math.log(1 - math.exp(-nu.sum() * T)), rel=1e-12)


def test_shares_together_equal_shares_one_at_a_time():
    """log_pf_shares (the groups as rows of one call) against log_pf_from_moments per
    group: singletons, a pair, a group whose only quantity has σ = 0, and by hand."""
    var, var_rate = np.array([1e-4, 4e-2, 0.0, 2.5e-3]), np.array([1e-2, 9.0, 1.0, 0.4])
    beta, T = np.array([0.02, 0.5, 0.1, 0.12]), 20.0
    m = Moments(var, var_rate)
    groups = [(0,), (1,), (3,), (0, 3), (2,), (1, 2, 3)]
    for S, got in zip(groups, log_pf_shares(m, beta, T, groups)):
        want = log_pf_from_moments(m, beta, T, S)
        assert got.log_pf == want.log_pf
        for a, b in zip(got[1:], want[1:]):
            np.testing.assert_array_equal(a, b)
    live = var > 0
    nu = np.where(live, np.sqrt(var_rate / np.where(live, var, 1)) / math.pi
                  * np.exp(-beta**2 / (2 * np.where(live, var, 1))), 0.0)
    p = 1 - math.exp(-nu.sum() * T)
    got = log_pf_shares(m, beta, T, [(0, 3)])[0].log_pf
    assert got == pytest.approx(math.log(p * (nu[0] + nu[3]) / nu.sum()), rel=1e-12)


def test_tiny_probabilities_do_not_underflow():
    logp, *_ = log_pf_from_moments(Moments(np.array([1e-6]), np.array([1e-4])),
                                   np.array([0.02]), 20.0)
    assert np.isfinite(logp) and logp < -150


@pytest.mark.parametrize("controller", ["C1", "C3", "C4"])
def test_gradients_against_finite_differences(four_storey, controller):
    cond, _ = models(four_storey, controller)
    g = paper_gains(four_storey, controller)
    th = cond.family.nominal_theta() * np.linspace(0.95, 1.05, 8)
    ev = cond.evaluate(th, g, Gradient.BOTH)
    h = 1e-4 * np.abs(g).max()
    fd_g = [(cond.evaluate(th, g + h * e).log_pf - cond.evaluate(th, g - h * e).log_pf) / (2 * h)
            for e in np.eye(len(g))]
    h = 1e-3
    fd_t = [(cond.evaluate(th + h * e * th, g).log_pf
             - cond.evaluate(th - h * e * th, g).log_pf) / (2 * h * th @ e) for e in np.eye(8)]
    np.testing.assert_allclose(ev.grad_gains, fd_g, rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(ev.grad_theta, fd_t, rtol=1e-4, atol=1e-8)


def test_failure_mode_shares_split_pf_and_their_gradients(four_storey):
    """P_S = P Σ_S ν_q / Σ ν_i: the single modes' shares add up to P(F|θ) (here P ≈ 0.5,
    far from the small-P limit ν T), the shares' gradients match finite differences, and
    the batched share_gradients equals evaluate(share=...)."""
    cond, _ = models(four_storey, "passive")
    th = cond.family.nominal_theta() * np.linspace(0.95, 1.05, 8)
    ev = cond.evaluate(th, [])
    groups = [(q,) for q in range(len(ev.log_nu))]
    shares = [cond.evaluate(th, [], share=S).log_pf for S in groups]
    assert ev.pf > 0.3
    assert np.exp(shares).sum() == pytest.approx(ev.pf, rel=1e-12)
    assert cond.evaluate(th, [], share=(0, 1, 2, 3, 4, 5)).log_pf == pytest.approx(ev.log_pf)
    values, grads = cond.share_gradients(th, [], groups + [(0, 2)])      # one pass
    cond.theta_route = "complex"
    _, complex_grads = cond.share_gradients(th, [], groups + [(0, 2)])  # N_θ complex steps
    cond.theta_route = "adjoint"
    for S, v, gr, gc in zip(groups + [(0, 2)], values, grads, complex_grads):
        e = cond.evaluate(th, [], Gradient.THETA, share=S)
        if not np.isfinite(e.log_pf):
            continue
        assert v == pytest.approx(e.log_pf, rel=1e-12)
        np.testing.assert_allclose(gr, e.grad_theta, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(gc, gr, rtol=1e-8, atol=1e-14)
        h = 1e-4
        fd = [(cond.evaluate(th + h * k * th, [], share=S).log_pf
               - cond.evaluate(th - h * k * th, [], share=S).log_pf) / (2 * h * th @ k)
              for k in np.eye(8)]
        np.testing.assert_allclose(e.grad_theta, fd, rtol=1e-4, atol=1e-8)
    cond3, _ = models(four_storey, "C3")
    g = paper_gains(four_storey, "C3")
    e = cond3.evaluate(th, g, Gradient.GAINS, share=(1,))
    h = 1e-4 * np.abs(g).max()
    fd = [(cond3.evaluate(th, g + h * k, share=(1,)).log_pf
           - cond3.evaluate(th, g - h * k, share=(1,)).log_pf) / (2 * h) for k in np.eye(3)]
    np.testing.assert_allclose(e.grad_gains, fd, rtol=1e-4, atol=1e-9)


def test_share_gradients_reuse_a_batchs_first_row(four_storey, monkeypatch):
    """After evaluate_many, share_gradients at the batch's first θ takes that row's
    stationary solution instead of solving again (a design-point Hessian's batch has its
    centre first): the same numbers as a model that never saw the batch, to rounding;
    another θ, or a batch whose first row is unstable, is solved afresh."""
    from rbrc_cosim.reliability import conditional
    cond, _ = models(four_storey, "C3")
    fresh, _ = models(four_storey, "C3")
    g = paper_gains(four_storey, "C3")
    th = cond.family.nominal_theta() * np.linspace(0.95, 1.05, 8)
    groups = [(q,) for q in range(6)]
    cond.evaluate_many(np.stack([th, 1.01 * th, 0.99 * th]), g, Gradient.BOTH)
    solved = []
    real = conditional.close_loop
    monkeypatch.setattr(conditional, "close_loop", lambda *a, **k: solved.append(1) or real(*a, **k))
    values, grads = cond.share_gradients(th, g, groups)
    assert not solved                                    # the batch's row, not solved again
    v0, g0 = fresh.share_gradients(th, g, groups)
    np.testing.assert_allclose(values, v0, rtol=1e-12)
    np.testing.assert_allclose(grads, g0, rtol=1e-9, atol=1e-12)
    cond.share_gradients(1.01 * th, g, groups)           # the second row: solved afresh
    assert solved
    unstable = 100.0 * np.abs(g).max() * np.ones_like(g)
    cond.evaluate_many(np.stack([th, 1.01 * th]), unstable, Gradient.BOTH)
    assert cond.share_gradients(th, unstable, groups) is None


def test_analytic_gain_gradient_equals_complex_step(four_storey):
    cond, _ = models(four_storey.with_noise_std(1e-3), "C3")
    g = paper_gains(four_storey, "C3")
    th = cond.family.nominal_theta()
    a = cond.evaluate(th, g, Gradient.GAINS).grad_gains
    b = cond.evaluate(th, g, Gradient.GAINS, gain_method="complex").grad_gains
    np.testing.assert_allclose(a, b, rtol=1e-10)


def test_affine_plant_expansion_equals_rebuild(four_storey):
    from rbrc_cosim.model.plant import build_plant
    cond, _ = models(four_storey, "C3")
    assert cond._affine is not None
    th = cond.family.nominal_theta() * 1.3
    a, b = cond.family.at(th), build_plant(four_storey, cond.family.values_at(th))
    np.testing.assert_allclose(a.A, b.A, rtol=1e-10, atol=1e-10)
    assert set(a.rows) == {"x_4"} | {q.name for q in four_storey.quantities}  # C3's sensor
    for k in a.rows:
        np.testing.assert_allclose(a.rows[k][0], b.rows[k][0], atol=1e-12)


@pytest.mark.parametrize("problem, controller", [("four-storey", "C3"),
                                                 ("amd-benchmark", "C1")])
def test_evaluate_many_equals_one_at_a_time(problem, controller):
    """The batched assembly (the affine plant of Example 1, the rebuilt non-affine plant
    of Example 2's S0(ω_g, ζ_g)) gives each row's P, share and gradients as `evaluate`
    does, unstable rows included."""
    from rbrc_cosim import load_problem
    p = load_problem(problem)
    cond, rm = models(p, controller)
    g = (paper_gains(p, controller) if problem == "four-storey"
         else np.array([-0.53, -0.14, -1.28, 0.40, 0.17, 1.34]))      # a stable C1
    thetas = rm.theta(np.random.default_rng(3).normal(size=(7, rm.n)) * 1.5)
    for share in (None, (0,)):
        many = cond.evaluate_many(thetas, g, Gradient.BOTH, share)
        for th, a in zip(thetas, many):
            b = cond.evaluate(th, g, Gradient.BOTH, share=share)
            assert a.stable == b.stable
            np.testing.assert_allclose(a.log_pf, b.log_pf, rtol=1e-10)
            np.testing.assert_allclose(a.grad_theta, b.grad_theta, rtol=1e-8,
                                       atol=1e-12 * np.abs(b.grad_theta).max())
            np.testing.assert_allclose(a.grad_gains, b.grad_gains, rtol=1e-8,
                                       atol=1e-12 * np.abs(b.grad_gains).max())
    if problem == "four-storey":         # 40 × Table I's gains: stable for some θ only
        many = cond.evaluate_many(thetas, 40 * g, Gradient.BOTH)
        one = [cond.evaluate(th, 40 * g, Gradient.BOTH) for th in thetas]
        assert [e.stable for e in many] == [e.stable for e in one]
        assert 0 < sum(e.stable for e in one) < len(one)
        for a, b in zip(many, one):
            np.testing.assert_allclose(a.grad_theta, b.grad_theta, rtol=1e-8)


def test_zoh_by_frechet_derivative_equals_the_complex_exponential(four_storey):
    """The complex-step ZOH from one eigendecomposition per plant equals the complex
    matrix exponential of every perturbed plant; a defective plant (a double integrator
    block, V singular) falls back to the exponential."""
    from rbrc_cosim.reliability.adjoint import _H
    from rbrc_cosim.reliability.discrete import zoh, zoh_complex_step
    cond, rm = models(four_storey, "C3")
    th = rm.theta(np.random.default_rng(1).normal(size=(3, rm.n)))
    tc = th[:, None, :].astype(complex) + 1j * _H * np.eye(rm.n)
    plant = cond.family.at(tc)
    a, b = zoh(plant, four_storey.dt), zoh_complex_step(plant, four_storey.dt)
    for f in ("Ad", "Bd", "Bcd"):
        x, y = getattr(a, f), getattr(b, f)
        np.testing.assert_allclose(y.real, x.real, rtol=0, atol=1e-14 * np.abs(x.real).max())
        np.testing.assert_allclose(y.imag, x.imag, rtol=0, atol=1e-10 * np.abs(x.imag).max())
    from rbrc_cosim.model.plant import Plant
    A = np.array([[0.0, 1.0], [0.0, 0.0]]) + 1j * _H * np.array([[0.0, 0.0], [1.0, 0.0]])
    A = A[None]
    dbl = Plant(A, np.ones((1, 2, 1)) + 0j, np.ones((1, 2, 1)) + 0j, 1, 0, False, {})
    a, b = zoh(dbl, 0.01), zoh_complex_step(dbl, 0.01)
    np.testing.assert_allclose(b.Ad, a.Ad, rtol=1e-14)
    np.testing.assert_allclose(b.Ad.imag, a.Ad.imag, rtol=1e-12, atol=1e-50)


@pytest.mark.parametrize("case", ["C3", "C1", "hydraulic", "filtered", "accelerations"])
def test_one_pass_theta_gradient_equals_the_complex_step(four_storey, case):
    """The θ gradient in one reverse pass (sensitivity.py: the adjoint of the exponential's
    Fréchet derivative) against the complex step along every θ_j, at three θ, through
    evaluate and evaluate_many: exact-rate rows, an actuator state, filter states and rows
    whose rate is the one-step difference (accelerations, the ideal actuator's force)."""
    from rbrc_cosim.model.problem import Quantity
    from rbrc_cosim.reliability.conditional import ConditionalModel
    from rbrc_cosim.reliability.discrete import Layout

    from .test_cosim import filtered_problem, hydraulic_problem
    acc = four_storey.model_copy(update={"quantities": list(four_storey.quantities) + [
        Quantity(name="a4", kind="floor-acceleration", storey=4, threshold=30.0)]})
    p, name = {"C3": (four_storey, "C3"), "C1": (four_storey, "C1"),
               "hydraulic": (hydraulic_problem(), "C3"), "filtered": (filtered_problem(), "CA"),
               "accelerations": (acc, "C4")}[case]
    cond = ConditionalModel(p, Layout.of(p, name))
    assert cond._affine is not None
    g = paper_gains(p, name)
    thetas = cond.family.nominal_theta() * np.array([[1.03], [0.97], [1.0]])
    cond.theta_route = "complex"
    ref = [e.grad_theta for e in cond.evaluate_many(thetas, g, Gradient.BOTH)]
    cond.theta_route = "adjoint"
    many = [e.grad_theta for e in cond.evaluate_many(thetas, g, Gradient.BOTH)]
    one = [cond.evaluate(th, g, Gradient.THETA).grad_theta for th in thetas]
    for a, b, r in zip(many, one, ref):
        assert np.max(np.abs(r)) > 0
        np.testing.assert_allclose(a, r, rtol=0, atol=1e-9 * np.max(np.abs(r)))
        np.testing.assert_allclose(b, r, rtol=0, atol=1e-9 * np.max(np.abs(r)))
