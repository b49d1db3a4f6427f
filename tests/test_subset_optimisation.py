"""Stochastic subset optimisation of the gains (Taflanidis & Beck 2008; issue 41): the
box it ends in holds the minimum that a grid of sampled P(F|φ) finds, and the design it
starts polishes to the gradient designer's optimum."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from rbrc_cosim.designer.optimiser import gain_scale, robust_model
from rbrc_cosim.designer.subset_optimisation import STOP, search
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.reliability.robust import average


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def test_the_final_box_holds_the_minimum_of_a_sampled_grid(ex1):
    """C2 (one gain) over |g| ≤ 20 s: P(F|φ) averaged over 2000 prior draws on a grid of
    241 gains, an independent route to the minimiser; the search's last box holds it."""
    rm = robust_model(ex1, Layout.of(ex1, "C2"))
    prior = PriorSet(ex1)
    s = gain_scale(ex1, rm.cond)
    stages, centre, half = search(rm.cond, prior.sample, np.zeros(1), 20 * s,
                                  np.random.default_rng(1))
    assert stages[-1].H >= STOP and len(stages) >= 2
    assert [st.pf_box for st in stages] == sorted([st.pf_box for st in stages], reverse=True)
    draws = prior.sample(2000, np.random.default_rng(5))
    grid = np.linspace(-20 * s[0], 20 * s[0], 241)
    pf = [average(rm.cond, [g], draws).pf for g in grid]
    best = grid[int(np.argmin(pf))]
    assert abs(best - centre[0]) <= half[0], (best, centre, half)


def test_the_sso_design_polishes_to_the_gradient_optimum(ex1):
    d = r.design(ex1, "C2", integral="sso", n_draws=500, check_draws=1000)
    e = r.design(ex1, "C2", check_draws=0)
    assert d.gains[0] == pytest.approx(e.gains[0], rel=0.02)
    assert d.sso["box"] == 20.0 and d.sso["stages"][-1]["H"] >= STOP
    assert d.check.agrees, d.check.message()
    assert d.to_dict()["sso"] == d.sso


def test_a_box_of_too_many_gains_is_refused(ex1):
    with pytest.raises(ParameterError, match="1 to 6 free gains; this configuration has 8"):
        r.design(ex1, "L8", integral="sso")
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--integral", "sso",
                                   "--box", "0"])
    assert res.exit_code == 2 and "Traceback" not in res.output
    res = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--integral", "sso",
                                   "--draws", "200", "--check-draws", "0", "--json"])
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.output)["sso"]["stages"]) >= 2
