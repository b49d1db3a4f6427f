"""The optimiser of §3 and the design record."""
import numpy as np
import pytest

from rbrc_cosim.design import design
from rbrc_cosim.discrete import Layout
from rbrc_cosim.records import design_dataset, design_gains, open_dataset, save_dataset

from .conftest import models, paper_gains


@pytest.fixture(scope="module")
def c4_design(four_storey):
    return design(four_storey, "C4", starts=2, seed=1)


def test_free_gain_count_and_fixed_zeros(four_storey, c4_design):
    counts = {"passive": 0, "C1": 4, "C2": 1, "C3": 3, "C4": 2}
    for name, n in counts.items():
        assert Layout.from_controller(four_storey.controller(name)).n_free == n
    G = c4_design.layout.gain_matrices(c4_design.gains)
    assert G.shape == (3, 1, 1)
    assert G[0, 0, 0] == 0.0                    # G_0 is fixed at zero for C4
    assert np.all(G[1:] != 0.0)


def test_design_is_a_stationary_improvement_over_the_paper_gains(four_storey, c4_design):
    _, rm = models(four_storey, "C4")
    r = rm.laplace_gradient(c4_design.gains)
    assert r.pf == pytest.approx(c4_design.pf, rel=1e-6)
    assert np.all(np.abs(r.grad_gains * np.abs(c4_design.gains)) < 1e-2)
    assert c4_design.pf < rm.laplace(paper_gains(four_storey, "C4")).pf


def test_optimiser_never_returns_unstable_gains(four_storey, c4_design):
    cond, rm = models(four_storey, "C4")
    assert cond.evaluate(cond.nominal_theta(), c4_design.gains).stable
    assert c4_design.robust.design_point.stable
    # every point the optimiser accepted as its best is stable; unstable trials score 1
    assert max(h[1] for h in c4_design.history) <= 0.0


def test_unstable_gains_give_pf_one(four_storey):
    cond, rm = models(four_storey, "C2")
    assert rm.laplace(np.array([5e4])).pf == 1.0
    r = rm.laplace_gradient(np.array([5e4]))
    assert r.pf == 1.0 and np.all(r.grad_gains == 0)


def test_design_record_round_trip(tmp_path, c4_design):
    ds = design_dataset(c4_design)
    path = save_dataset(ds, tmp_path / "d.nc")
    back = open_dataset(path)
    assert back["gains"].dims == ("lag", "input", "sensor")
    problem, controller, gains = design_gains(back)
    assert (problem, controller) == ("four-storey", "C4")
    np.testing.assert_array_equal(gains, c4_design.gains)
    assert float(back["pf_robust"]) == c4_design.pf
    assert list(back["parameter"].values) == c4_design.problem.uncertain
    assert not list(tmp_path.glob(".*tmp"))     # no temporary file left behind


def test_same_seed_same_design(four_storey, c4_design):
    again = design(four_storey, "C4", starts=2, seed=1)
    np.testing.assert_array_equal(again.gains, c4_design.gains)
