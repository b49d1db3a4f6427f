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


def _against_co_simulation(problem, controller, theta, samples: int, label: str):
    """The three routes at one θ and a co-simulation of the FMUs there (white noise,
    first passage counted at the samples): the discrete route within 3 combined s.e.;
    Rice's and Vanmarcke's errors printed, not asserted small."""
    e = r.evaluate(problem, controller, "actual" if isinstance(theta, str) else "nominal",
                   first_passage=("rice", "vanmarcke", "discrete"), chains=20000, seed=1)
    ds = r.validate(problem, controller, samples=samples, theta=theta, seed=2,
                    poisson_check=False)
    mc, se = float(ds["pf_monte_carlo"]), float(ds["pf_monte_carlo_se"])
    fp = e.first_passage
    d = fp["discrete"]
    z = (d["pf"] - mc) / (se**2 + d["se"] ** 2) ** 0.5
    print(f"{label}: co-simulated {mc:.4g} ± {se:.2g}; discrete {d['pf']:.4g} ± "
          f"{d['se']:.2g} (z {z:.2f}); Rice {fp['rice']['pf']:.4g} "
          f"({fp['rice']['pf'] / mc:.2f}×); Vanmarcke {fp['vanmarcke']['pf']:.4g} "
          f"({fp['vanmarcke']['pf'] / mc:.2f}×)")
    assert abs(z) <= 3
    assert fp["vanmarcke"]["pf"] <= fp["rice"]["pf"]
    return fp, mc


@pytest.mark.slow
def test_the_routes_on_the_16_lag_design(ex1, tmp_path):
    """Example 1's 16-lag design (lags 0-15 of x_4) at the actual θ, with the drift
    thresholds lowered from 2 cm to 1.35 cm (drift 1 at 3.7 σ), so that P(F|θ) ≈ 0.09 is
    within reach of 3000 co-simulations."""
    import re
    from pathlib import Path

    from rbrc_cosim.examples import __file__ as examples
    gains = r.design(ex1, "L16", check_draws=0).gains
    text = (Path(examples).parent / "four-storey.toml").read_text()
    (tmp_path / "l16.toml").write_text(re.sub(r"threshold = 0\.02\b", "threshold = 0.0135",
                                              text))
    p = r.load_problem(tmp_path / "l16.toml")
    fp, mc = _against_co_simulation(p, r.Controller.of(p, "L16", gains), "actual", 3000,
                                    "L16")
    assert fp["rice"]["pf"] > mc            # the Poisson assumption's side


@pytest.mark.slow
def test_the_routes_on_a_frame_with_five_drift_modes(tmp_path):
    """The 3D five-storey frame imported from OpenSees, passive AMD at the nominal θ, a
    drift threshold at 3.8 σ in every storey (and the stroke at 3.8 σ): the modes move
    together, and Rice's sum of their rates counts one excursion several times."""
    import numpy as np

    from rbrc_cosim.model.parameters import parameter_values, uncertain_vector
    from tests.opensees_frame import five_drift_problem, opensees_works
    if (why := opensees_works()) is not None:
        pytest.skip(why)
    p = r.load_problem(five_drift_problem(tmp_path, CliRunner(), cli))
    theta = np.atleast_2d(uncertain_vector(p, parameter_values(p, "nominal")))
    fp, mc = _against_co_simulation(p, r.Controller.of(p, "passive"), theta, 2000, "frame")
    assert fp["rice"]["pf"] > 2 * mc        # the issue's 4×: here about 3×
