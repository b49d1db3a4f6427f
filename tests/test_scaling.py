"""Many uncertain parameters (generated shear buildings, N_θ = 2N): the design gradient
with the Hessian taken from the third derivatives' points, against finite differences of
the objective and against the separate-points route; and at 20 storeys the designed
gains' P(F|Θ) (eq. 28) against Monte Carlo over the prior."""
import numpy as np
import pytest

import rbrc_cosim.reliability.robust as robust
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.loading import parse_problem
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.parallel import computing


def building(storeys):
    p = parse_problem(shear_building_toml(ShearBuildingSpec(storeys)), f"b{storeys}")
    return robust_model(p, Layout.of(p, "C3"))


def test_shared_points_gradient_matches_finite_differences(monkeypatch):
    """With the basis of the same gains' L it is the separate-points gradient; with that
    of gains 0.2 % away, within 3 % of finite differences of the objective (the error
    vanishes as the optimiser's steps do)."""
    m = building(10)                      # N_θ = 20 > SHARED_POINTS
    assert m.n > robust.SHARED_POINTS
    g0 = np.array([2900.0, -5370.0, 2640.0])
    g1 = g0 * np.array([1.002, 0.999, 1.001])
    with computing():
        here = m.laplace_gradient(g0)
        again = m.laplace_gradient(g0, here.searched)        # the basis of its own L
        shared = m.laplace_gradient(g1, here.searched)       # the basis of g0's L
        monkeypatch.setattr(robust, "SHARED_POINTS", 10**6)
        apart = m.laplace_gradient(g0, here.searched)
        fd = []
        for j in range(3):
            e = np.zeros(3)
            e[j] = 2.0
            fd.append((m.laplace(g1 + e).log_pf - m.laplace(g1 - e).log_pf) / (2 * e[j]))
    fd = np.array(fd)
    assert again.pf == pytest.approx(apart.pf, rel=1e-4)
    assert np.abs(again.grad_gains - apart.grad_gains).max() < 1e-3 * np.abs(fd).max()
    assert np.abs(shared.grad_gains - fd).max() < 0.03 * np.abs(fd).max()


def test_second_differences_need_the_larger_step():
    """At 20 storeys the gradient's rounding, divided by h², swamps second differences
    with h = 1e-3: the test that the curvature step is what makes the gradient right."""
    m = building(20)
    g = np.array([6000.0, -11100.0, 5450.0]) * np.array([1.0, 1.0, 1.002])
    with computing():
        ok = m.laplace_gradient(g).grad_gains
        m.curvature_step = 1e-3
        noisy = m.laplace_gradient(g).grad_gains
        m.curvature_step = 1e-2

        def central(step):
            e = np.array([0.0, 0.0, step])
            return (m.laplace(g + e).log_pf - m.laplace(g - e).log_pf) / (2 * step)

        # central differences err by O(step²) (1 % at a step of 2), so Richardson's
        # extrapolation of steps 1 and 2 is the reference
        f1, f2 = central(1.0), central(2.0)
        fd = f1 - (f2 - f1) / 3.0
    assert ok[2] == pytest.approx(fd, rel=0.03)
    assert abs(noisy[2] - fd) > 0.1 * abs(fd)


@pytest.mark.slow
def test_twenty_storeys_expansion_against_monte_carlo():
    """The gains `rbrc design` finds for the generated 20-storey building (bench/scaling.py)
    and their P(F|Θ) by eq. (28), against the mean of P(F|θ) over 8000 prior draws:
    within 5 % or 3 of the Monte Carlo's standard errors. The expansion is high by about
    4-5 % here (docs/findings/scaling.md)."""
    m = building(20)
    g = np.array([6022.81, -11117.96, 5456.46])
    with computing():
        lap = m.laplace(g)
        mc = robust.monte_carlo(m, g, 8000, np.random.default_rng(1))
    se = mc.cov * mc.pf
    assert abs(lap.pf - mc.pf) <= max(0.05 * mc.pf, 3 * se), (lap.pf, mc.pf, se)
