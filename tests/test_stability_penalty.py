"""Stability over the prior's support as a penalty of the design objective (issue 41):
its exact gradient against central differences, zero where every support point decays
fast, and the points it watches."""

import numpy as np
import pytest

import rbrc_cosim as r
from rbrc_cosim.designer import stability
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.designer.stability import SupportStability
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability.discrete import Layout


@pytest.fixture(scope="module")
def c2_support():
    ex1 = r.load_problem("four-storey")
    rm = robust_model(ex1, Layout.of(ex1, "C2"))
    return SupportStability(rm.cond, rm.prior, np.random.default_rng(1))


def test_the_points_are_each_parameters_extremes_and_draws(c2_support):
    n = 8                                         # Example 1's uncertain parameters
    assert len(c2_support.thetas) == 2 * n + stability.POINTS
    centre = PriorSet(r.load_problem("four-storey")).from_standard(np.zeros(n))
    moved = np.abs(c2_support.thetas[:2 * n] - centre) > 1e-9 * np.abs(centre)
    assert np.array_equal(moved.sum(1), np.ones(2 * n))       # one parameter at a time


@pytest.mark.parametrize("gain", [-6.9, -7.0, -7.3])
def test_the_gradient_against_central_differences(c2_support, gain):
    """C2's gain turned negative: some support points decay slower than 0.01/s."""
    decay = c2_support.decay([gain])
    assert np.any(decay < stability.DECAY_MIN) and np.any(decay > stability.DECAY_MIN)
    value, grad = c2_support.penalty([gain])
    h = 1e-5
    fd = (c2_support.penalty([gain + h])[0] - c2_support.penalty([gain - h])[0]) / (2 * h)
    assert value > 0 and grad[0] == pytest.approx(fd, rel=1e-6)


def test_no_penalty_where_every_point_decays_fast(c2_support):
    value, grad = c2_support.penalty([60.0])          # about the designed C2
    v = c2_support.verdict([60.0])
    assert value == 0.0 and not grad.any()
    assert v.unstable == 0 and v.slowest_decay > stability.DECAY_MIN
    # the decay rate is -ln ρ/Δt of the loop's own matrix at each point
    rho = [np.max(np.abs(np.linalg.eigvals(c2_support.cond.closed_loop(t, [60.0]).Phi)))
           for t in c2_support.thetas[:3]]
    dt = c2_support.cond.problem.dt
    assert np.allclose(c2_support.decay([60.0])[:3], -np.log(rho) / dt, rtol=1e-12)
