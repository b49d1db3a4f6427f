"""A Controller carries its design values, and every verb applies them (issue 25): the
same object gives the same numbers whether or not the caller applied them first. Before,
``evaluate(problem, ctl)`` on amd-benchmark C2 with ω_c = 299 and 0.2 × the paper's gains
gave P(F|θ) = 1.3e-6 with the file's ω_c = 45, and the applied problem an unstable loop."""
import numpy as np
import pytest

from rbrc_cosim.analysis.loop_stability import loop_stability
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.evaluation import evaluate
from rbrc_cosim.model.loading import load_problem


@pytest.fixture(scope="module")
def case():
    p = load_problem("amd-benchmark")
    paper = Controller.of(p, "C2")
    ctl = paper.with_gains(0.2 * paper.gains, "given", {"omega_c": 299.0})
    return p, ctl


def test_evaluate_applies_the_design_values(case):
    p, ctl = case
    a, b = evaluate(p, ctl), evaluate(ctl.applied_to(p), ctl)
    assert a.pf_conditional == b.pf_conditional
    assert a.conditional.spectral_radius == b.conditional.spectral_radius
    # and they matter: the file's own ω_c gives another loop
    plain = evaluate(p, ctl.with_gains(ctl.gains, "given", {}))
    assert plain.conditional.spectral_radius != a.conditional.spectral_radius


def test_loop_stability_applies_the_design_values(case):
    p, ctl = case
    assert (loop_stability(p, ctl).spectral_radius
            == loop_stability(ctl.applied_to(p), ctl).spectral_radius)


def test_simulate_applies_the_design_values(case):
    from rbrc_cosim.cosim.run import simulate
    p, ctl = case
    a = simulate(p, ctl, "elcentro", duration=0.2, seed=1, cases=("controlled",),
                 structure="nominal")
    b = simulate(ctl.applied_to(p), ctl, "elcentro", duration=0.2, seed=1, cases=("controlled",),
                 structure="nominal")
    np.testing.assert_array_equal(a["command"].values, b["command"].values)
