"""Rows shared with worker processes (rbrc_cosim.parallel) give the numbers one process
gives, bit for bit; without `computing` nothing is shared."""
import numpy as np

import rbrc_cosim.parallel as parallel
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.loading import parse_problem
from rbrc_cosim.reliability.conditional import Gradient
from rbrc_cosim.reliability.discrete import Layout


def test_shared_rows_equal_one_process(monkeypatch):
    """Rows of evaluate_many, and the parameters' columns of the complex-step share
    gradients (the one-pass route has no columns to share), with workers and without."""
    p = parse_problem(shear_building_toml(ShearBuildingSpec(12)), "b12")
    m = robust_model(p, Layout.of(p, "C3"))
    m.cond.theta_route = "complex"
    g = np.array([3000.0, -5500.0, 2700.0])
    thetas = m.theta(np.random.default_rng(0).normal(0, 0.3, (25, m.n)))
    groups = [(q,) for q in range(len(p.quantities))]
    calls = []
    split = parallel.split_rows

    def counted(*a):
        calls.append(a[1])
        return split(*a)

    monkeypatch.setattr("rbrc_cosim.reliability.conditional.split_rows", counted)
    with parallel.computing(1):
        one = m.cond.evaluate_many(thetas, g, Gradient.BOTH)
        v1, g1 = m.cond.share_gradients(thetas[0], g, groups)
    assert calls == []
    with parallel.computing(2):
        assert parallel.parallel() == 2
        two = m.cond.evaluate_many(thetas, g, Gradient.BOTH)
        v2, g2 = m.cond.share_gradients(thetas[0], g, groups)
    assert calls == ["_evaluate_rows", "_share_columns"]
    assert parallel.parallel() == 1
    for a, b in zip(one, two):
        assert a.log_pf == b.log_pf
        assert np.array_equal(a.grad_theta, b.grad_theta)
        assert np.array_equal(a.grad_gains, b.grad_gains)
    assert np.array_equal(v1, v2) and np.array_equal(g1, g2)


def test_workers_setting(monkeypatch):
    monkeypatch.setenv("RBRC_WORKERS", "3")
    assert parallel.cores() == 3
    monkeypatch.setenv("RBRC_WORKERS", "none")
    assert parallel.cores() == 1
    with parallel.computing():
        assert parallel.parallel() == 1
