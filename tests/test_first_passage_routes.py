"""P(F|θ) by each first-passage route in ``rbrc evaluate`` (issue 41, item 2): Rice's
Poisson out-crossings (eq. 24), Vanmarcke's clumping correction and the exact first passage
of the discrete loop, against a co-simulation of the FMUs, and eq. (28) checked on fresh
prior draws."""

import json

import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from rbrc_cosim.errors import ParameterError


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def test_each_route_in_python_and_on_the_command_line(ex1):
    c3 = r.Controller.of(ex1, "C3")
    e = r.evaluate(ex1, c3, "actual", first_passage=("rice", "vanmarcke", "discrete"),
                   chains=2000, check_draws=500, seed=3)
    fp = e.first_passage
    assert fp["rice"]["pf"] == pytest.approx(e.pf_conditional, rel=1e-12)
    assert 0 < fp["vanmarcke"]["pf"] <= fp["rice"]["pf"]      # clumping lowers the rate
    assert fp["discrete"]["chains"] == 2000 and fp["discrete"]["se"] > 0
    assert e.check.n == 500 and e.check.claimed == pytest.approx(e.robust.pf)
    res = CliRunner().invoke(cli, ["evaluate", "four-storey", "-c", "C3", "--theta", "actual",
                                   "--first-passage", "rice", "--first-passage", "vanmarcke",
                                   "--first-passage", "discrete", "--chains", "2000",
                                   "--check-draws", "500", "--seed", "3", "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)
    assert got["first_passage"] == fp
    assert got["check"]["pf"] == pytest.approx(e.check.pf, rel=1e-12)
    assert "first_passage" not in r.evaluate(ex1, c3).to_dict()     # unchanged by default


def test_an_unknown_route_names_the_routes(ex1):
    with pytest.raises(ParameterError, match="rice, vanmarcke, discrete"):
        r.evaluate(ex1, r.Controller.of(ex1, "C3"), first_passage=("poisson",))
    res = CliRunner().invoke(cli, ["evaluate", "four-storey", "-c", "C3", "--first-passage",
                                   "poisson"])
    assert res.exit_code == 2 and "vanmarcke" in res.output


@pytest.mark.slow
def test_the_discrete_route_against_the_co_simulation(ex1):
    """C3 with Table I's gains at the actual θ (P(F|θ) about 0.19): the exact discrete
    first passage (20 000 chains of the Gaussian loop) within 3 combined s.e. of 2000
    co-simulations of the FMUs (white noise, first passage counted at the samples); Rice
    and Vanmarcke reported beside them, their error not asserted small."""
    c3 = r.Controller.of(ex1, "C3")
    e = r.evaluate(ex1, c3, "actual", first_passage=("rice", "vanmarcke", "discrete"),
                   chains=20000, seed=1)
    ds = r.validate(ex1, c3, samples=2000, theta="actual", seed=2, poisson_check=False)
    mc, se = float(ds["pf_monte_carlo"]), float(ds["pf_monte_carlo_se"])
    d = e.first_passage["discrete"]
    z = (d["pf"] - mc) / (se**2 + d["se"] ** 2) ** 0.5
    print(f"co-simulated {mc:.4g} ± {se:.2g}; discrete {d['pf']:.4g} ± {d['se']:.2g} "
          f"(z {z:.2f}); Rice {e.first_passage['rice']['pf']:.4g}; Vanmarcke "
          f"{e.first_passage['vanmarcke']['pf']:.4g}")
    assert abs(z) <= 3
