"""A sampler's settings as one value (issue 43): Emcee and Tmcmc check their numbers when
made, identify/select/calibrate take them, and the CLI's one option group builds them."""
import pytest

import rbrc_cosim as r
from identification.settings import Emcee, Tmcmc, sampler_named
from rbrc_cosim.errors import ParameterError


@pytest.mark.parametrize("make, field", [
    (lambda: Emcee(walkers=1), "walkers"), (lambda: Emcee(steps=5), "steps"),
    (lambda: Emcee(burn=-1), "burn"), (lambda: Emcee(walkers=2.5), "walkers"),
    (lambda: Tmcmc(samples=9), "samples"), (lambda: Tmcmc(chain_steps=0), "chain_steps"),
    (lambda: Tmcmc(workers=-1), "workers"), (lambda: Tmcmc(samples=True), "samples"),
])
def test_a_setting_out_of_range_is_refused_by_name(make, field):
    with pytest.raises(ParameterError) as e:
        make()
    assert e.value.parameter == field


def test_the_cost_each_names_is_its_likelihood_evaluations():
    assert Emcee(walkers=16, steps=400).evaluations() == 6400
    assert Tmcmc(samples=500, chain_steps=40).evaluations() == 500 * 41


def test_a_sampler_by_name_takes_the_settings_it_has():
    assert sampler_named("tmcmc", walkers=8, samples=200, chain_steps=5) == Tmcmc(200, 5)
    assert sampler_named("emcee", walkers=8, steps=50, samples=200) == Emcee(8, 50)
    with pytest.raises(ParameterError, match="one of emcee, tmcmc"):
        sampler_named("nuts")


def test_the_verbs_refuse_what_is_not_a_sampler(tmp_path):
    p = r.load_problem("four-storey")
    with pytest.raises(ParameterError, match=r"Emcee\(...\) or Tmcmc\(...\)"):
        r.identify(p, tmp_path / "none.nc", sampler="tmcmc")
    with pytest.raises(ParameterError, match="the evidence comes from TMCMC"):
        r.select([p, p], [tmp_path / "none.nc"], sampler=Emcee())
    assert r.Emcee is Emcee and r.Tmcmc is Tmcmc


def test_a_tmcmc_run_with_a_checkpoint_is_refused_by_the_cli(tmp_path):
    from click.testing import CliRunner
    from rbrc_cosim.cli import cli
    res = CliRunner().invoke(cli, ["identify", str(tmp_path / "run.nc"), "--problem",
                                   "four-storey", "--sampler", "tmcmc", "--checkpoint",
                                   str(tmp_path / "ck.h5"), "--out", str(tmp_path / "p.nc")])
    assert res.exit_code == 2 and "--checkpoint" in res.output and "TMCMC" in res.output
