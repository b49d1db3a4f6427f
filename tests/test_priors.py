"""The joint prior's standard coordinates (θ = T(u)): the set maps each kind of marginal a
kind at once; each column must be its own marginal's map, and dT/du the derivative of T."""
import math

import numpy as np
import pytest

from rbrc_cosim.model.priors import Marginal, PriorSet


def prior_set(marginals):
    ps = PriorSet.__new__(PriorSet)
    ps.names = [f"p{i}" for i in range(len(marginals))]
    ps.marginals = marginals
    ps._group()
    return ps


MIXED = [Marginal("lognormal", math.log(2.0), 0.3),
         Marginal("truncated-normal", 1.0, 0.2),                       # untruncated
         Marginal("truncated-normal", 1.0, 0.5, 0.2, 1.6),             # both bounds
         Marginal("uniform", -1.0, 3.0),
         Marginal("truncated-normal", 0.0, 1.0, lower=-0.5),           # one bound
         Marginal("lognormal", 0.0, 1.2)]


@pytest.mark.parametrize("order", [[0, 1, 2, 3, 4, 5], [3, 5, 2, 0, 4, 1]])
def test_each_column_is_its_marginal(order):
    ms = [MIXED[i] for i in order]
    ps = prior_set(ms)
    u = np.random.default_rng(3).normal(size=(7, len(ms))) * 2.0
    for i, m in enumerate(ms):
        np.testing.assert_array_equal(ps.from_standard(u)[:, i], m.from_standard(u[:, i]))
        np.testing.assert_array_equal(ps.dtheta_du(u)[:, i], m.dtheta_du(u[:, i]))
    v = u / 4          # (far in the tails ndtr rounds to 1 and the inverse loses digits)
    np.testing.assert_allclose(ps.to_standard(ps.from_standard(v)), v, atol=1e-8)
    assert ps.from_standard(u[0]).shape == (len(ms),)


def test_dtheta_du_is_the_derivative_of_the_map():
    ps = prior_set(MIXED)
    u = np.random.default_rng(5).normal(size=(4, len(MIXED)))
    h = 1e-6
    fd = (ps.from_standard(u + h) - ps.from_standard(u - h)) / (2 * h)
    np.testing.assert_allclose(ps.dtheta_du(u), fd, rtol=1e-6)


def test_truncated_draws_stay_inside_their_bounds():
    ps = prior_set(MIXED)
    theta = ps.sample(4000, np.random.default_rng(0))
    assert theta[:, 2].min() >= 0.2 and theta[:, 2].max() <= 1.6
    assert theta[:, 4].min() >= -0.5
    assert np.all(theta[:, 0] > 0)
