"""Eqs. (25)-(28): the asymptotic formula against sampling, and its gain gradient."""
import numpy as np
import pytest

from rbrc_cosim.reliability.conditional import Gradient
from rbrc_cosim.reliability.robust import importance_sampling, monte_carlo

from .conftest import models, paper_gains


def test_passive_laplace_against_monte_carlo(four_storey):
    from rbrc_cosim.reliability.robust import RobustModel
    _, rm = models(four_storey, "passive")
    single = RobustModel(rm.cond, rm.prior, by_mode=False).laplace([])
    assert single.pf == pytest.approx(0.565, abs=0.001)        # the notes' figure, eq. (28)
    lap = rm.laplace([])                                      # summed over failure modes
    mc = monte_carlo(rm, [], 3000, np.random.default_rng(7))
    assert mc.cov < 0.01
    assert lap.pf == pytest.approx(mc.pf, rel=0.05)
    assert single.pf == pytest.approx(mc.pf, rel=0.05)
    assert lap.design_point.hessian_ok
    # every failure mode peaks near the same design point: eq. (28) as printed
    assert [dp.modes for dp in lap.design_points] == [None]
    assert lap.pf == pytest.approx(single.pf, rel=1e-9)


def test_importance_sampling_agrees_with_laplace_for_an_active_controller(four_storey):
    _, rm = models(four_storey, "C3")
    g = paper_gains(four_storey, "C3")
    lap = rm.laplace(g)
    est = importance_sampling(rm, g, 400, np.random.default_rng(3), lap)
    assert est.pf == pytest.approx(lap.pf, rel=max(0.02, 4 * est.cov))


def test_design_point_is_a_maximum_and_hessian_matches_values(four_storey):
    _, rm = models(four_storey, "C2")
    g = paper_gains(four_storey, "C2")
    dp = rm.design_point(g)
    l0, gu, *_ = rm.integrand(dp.u, g)
    assert np.linalg.norm(gu) < 1e-6
    # the Hessian from gradients against second differences of l itself
    h = 1e-2
    for i in (0, 4):
        e = np.zeros(8)
        e[i] = h
        lp = rm.integrand(dp.u + e, g, Gradient.NONE)[0]
        lm = rm.integrand(dp.u - e, g, Gradient.NONE)[0]
        assert -(lp - 2 * l0 + lm) / h**2 == pytest.approx(dp.L[i, i], rel=1e-3)


def test_laplace_gain_gradient_against_finite_differences(four_storey):
    _, rm = models(four_storey, "C3")
    g = paper_gains(four_storey, "C3")
    r = rm.laplace_gradient(g)
    h = 1e-3
    fd = [(rm.laplace(g + h * e).log_pf - rm.laplace(g - h * e).log_pf) / (2 * h)
          for e in np.eye(3)]
    np.testing.assert_allclose(r.grad_gains, fd, rtol=2e-3)


def test_average_over_draws(four_storey):
    from rbrc_cosim.reliability.robust import average
    cond, rm = models(four_storey, "passive")
    draws = np.tile(cond.family.nominal_theta(), (3, 1))
    r = average(cond, [], draws)
    assert r.pf == pytest.approx(cond.evaluate(cond.family.nominal_theta(), []).pf)
    assert r.cov == pytest.approx(0.0, abs=1e-12)


def test_warm_design_point_search_is_the_cold_one(four_storey):
    """The optimiser's warm start (the previous gains' u* moved by du*/dG ΔG, Newton steps
    from their L, updated by BFGS) ends where a cold search from the prior mean does."""
    _, rm = models(four_storey, "C3")
    g0 = paper_gains(four_storey, "C3")
    first = rm.laplace_gradient(g0)
    assert len(first.searched[None]) == 4              # u, L, the gains and du*/dG
    for factor in (1.001, 1.05, 1.3):
        g = g0 * np.array([factor, 1.0, 2.0 - factor])
        warm = rm.design_point(g, *first.searched[None][:2])
        moved = rm.laplace_gradient(g, first.searched)
        cold = rm.design_point(g)
        np.testing.assert_allclose(warm.u, cold.u, atol=1e-6)
        np.testing.assert_allclose(moved.design_point.u, cold.u, atol=1e-6)
        assert moved.pf == pytest.approx(rm.laplace(g).pf, rel=1e-6)
