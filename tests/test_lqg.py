"""LQG and H2 controllers designed through python-control (issue 27), checked by other
routes:

- the LQR gain against the Riccati equation solved here by scipy, and the Kalman gain
  against scipy's dual Riccati equation, to 1e-9;
- the separation principle: the closed loop's eigenvalues are those of Ā - B̄_c K and of
  the estimator Ā - L L₀ together;
- the LQG's P(F|θ) against Monte Carlo co-simulation (slow);
- tuning the weights does not make P(F|Θ) worse, and the CLI's record reads back.
"""
import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.linalg import solve_discrete_are

pytest.importorskip("control")

from rbrc_cosim.cli import cli  # noqa: E402
from rbrc_cosim.designer.controller import Controller  # noqa: E402
from rbrc_cosim.designer.evaluation import evaluate  # noqa: E402
from rbrc_cosim.designer.lqg import (Weights, classical_controller, design_classical,  # noqa: E402
                                   design_model, kalman, lqr_gain)
from rbrc_cosim.errors import ParameterError, ProblemError  # noqa: E402
from rbrc_cosim.reliability.conditional import ConditionalModel  # noqa: E402


@pytest.fixture(scope="module")
def model(four_storey):
    return design_model(four_storey, ["x_4"])


def test_the_lqr_gain_solves_the_riccati_equation(four_storey, model):
    w = Weights.of(four_storey, {"drift_1": 3.0}, 1e-4)
    K = lqr_gain(model, w)
    W = np.diag(np.asarray(w.quantity) / model.thresholds**2)
    Q, N = model.P.T @ W @ model.P, model.P.T @ W @ model.D
    R = model.D.T @ W @ model.D + w.command
    A, B = model.Ad, model.Bcd
    S = solve_discrete_are(A, B, Q, R, s=N)
    G = B.T @ S @ A + N.T
    residual = A.T @ S @ A - S - G.T @ np.linalg.solve(R + B.T @ S @ B, G) + Q
    assert np.abs(residual).max() < 1e-12 * np.abs(S).max()
    K_ref = np.linalg.solve(R + B.T @ S @ B, G)
    np.testing.assert_allclose(K, K_ref, rtol=1e-9, atol=1e-9 * np.abs(K_ref).max())


def test_the_kalman_gain_solves_the_dual_riccati_equation(model):
    L, Pi = kalman(model)
    Rn = np.diag(model.Sn)
    Pi_ref = solve_discrete_are(model.Ad.T, model.L0.T,
                                model.Sw * model.Bd @ model.Bd.T, Rn)
    C, Qn = model.L0, model.Sw * model.Bd @ model.Bd.T
    residual = (model.Ad @ Pi @ model.Ad.T - Pi + Qn - model.Ad @ Pi @ C.T @ np.linalg.solve(
        C @ Pi @ C.T + Rn, C @ Pi @ model.Ad.T))
    assert np.abs(residual).max() < 1e-10 * np.abs(Pi).max()
    L_ref = model.Ad @ Pi_ref @ model.L0.T @ np.linalg.inv(model.L0 @ Pi_ref @ model.L0.T + Rn)
    np.testing.assert_allclose(Pi, Pi_ref, rtol=1e-9, atol=1e-9 * np.abs(Pi_ref).max())
    np.testing.assert_allclose(L, L_ref, rtol=1e-9, atol=1e-9 * np.abs(L_ref).max())


def test_the_closed_loop_separates_into_regulator_and_estimator(four_storey, model):
    """Eigenvalues of Φ on [v; x̂] = eig(Ā - B̄_c K) ∪ eig(Ā - L L₀) at the design θ."""
    w = Weights.of(four_storey)
    ctl = classical_controller(four_storey, "C2", "lqg", w, model)
    cm = ConditionalModel(four_storey, ctl.layout)
    Phi = cm.closed_loop(cm.family.nominal_theta(), ctl.gains).Phi
    K = lqr_gain(model, w)
    L, _ = kalman(model)
    expected = np.concatenate([np.linalg.eigvals(model.Ad - model.Bcd @ K),
                               np.linalg.eigvals(model.Ad - L @ model.L0)])
    got = np.linalg.eigvals(Phi)
    # match each expected eigenvalue to its nearest
    d = np.abs(expected[:, None] - got[None, :])
    assert d.min(1).max() < 1e-7
    assert np.abs(got).max() < 1


def test_the_lqg_is_judged_like_any_controller(four_storey):
    d = design_classical(four_storey, "C2", "lqg")
    assert d.controller.layout.dynamic and d.controller.layout.n_state == model_order(
        four_storey)
    assert 0 < d.pf < 0.01            # far below the passive 0.565
    ev = evaluate(four_storey, d.controller, "actual")
    assert ev.conditional.stable


def model_order(problem):
    return design_model(problem, ["x_4"]).Ad.shape[0]


def test_h2_gives_a_stable_loop(four_storey):
    pytest.importorskip("slycot")
    d = design_classical(four_storey, "C2", "h2", Weights.of(four_storey, command=1e-6))
    assert d.controller.layout.dynamic and 0 < d.pf < 0.01


def test_tuning_the_weights_does_not_make_pf_worse(four_storey):
    """The weights minimise the sampled P(F|Θ) of eq. (25) over fixed prior draws: never
    above the start's over the same draws."""
    from rbrc_cosim.designer.lqg import Sampled, prior_draws
    start = Weights.of(four_storey)
    plain = design_classical(four_storey, "C2", "lqg", start)
    tuned = design_classical(four_storey, "C2", "lqg", start, tune=True, iterations=6,
                             n_draws=100, seed=3)
    assert tuned.tuned and tuned.evaluations > 1
    again = Sampled.of(four_storey, plain.controller, prior_draws(four_storey, 100, 3))
    assert tuned.sampled.pf <= again.pf
    assert tuned.to_dict()["pf_sampled"] == tuned.sampled.pf


@pytest.mark.parametrize("given, command, message", [
    ({"drift_9": 1.0}, 0.0, "not a performance quantity"),
    ({"drift_1": -1.0}, 0.0, "a number from 0 to 1e\\+12, got -1"),
    ({"drift_1": 1e308}, 0.0, "a number from 0 to 1e\\+12, got 1e\\+308"),
    ({}, float("nan"), "a number from 0 to 1e\\+12, got nan"),
])
def test_bad_weights(four_storey, given, command, message):
    with pytest.raises(ParameterError, match=message):
        Weights.of(four_storey, given, command)


def test_a_command_without_weight_is_refused(four_storey, model):
    w = Weights.of(four_storey, {"fcn": 0.0})
    with pytest.raises(ParameterError, match="command carries no weight"):
        lqr_gain(model, w)


def test_noise_free_sensors_have_no_kalman_filter(four_storey):
    with pytest.raises(ProblemError, match="needs sensor noise"):
        design_model(four_storey.with_noise_std(0.0), ["x_4"])


def test_the_cli_writes_a_record_that_every_command_reads(tmp_path):
    out = tmp_path / "lqg.nc"
    r = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--method", "lqg",
                                 "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    r2 = CliRunner().invoke(cli, ["evaluate", "four-storey", "--design", str(out), "--json"])
    assert r2.exit_code == 0, r2.output
    assert json.loads(r2.output)["pf_robust"] == pytest.approx(d["pf_robust"], rel=1e-9)
    bad = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--method", "h2",
                                   "--tune"])
    assert bad.exit_code == 2 and "only the LQG" in bad.output
    bad = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--weight",
                                   "drift_1=2"])
    assert bad.exit_code == 2 and "--method lqg or h2" in bad.output
    bad = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--method", "lqg",
                                   "--weight", "drift_1"])
    assert bad.exit_code == 2 and "QUANTITY=W" in bad.output


@pytest.mark.slow
def test_the_lqg_pf_against_monte_carlo_co_simulation(four_storey):
    """Thresholds at 0.75 × Example 1's, so that P(F|θ) is a few per cent: 1000
    co-simulations at the actual θ against Rice's P(F|θ) (eq. 24) within 3 s.e., and
    against the exact first passage of the same discrete model."""
    from rbrc_cosim.analysis.validation import validate
    ctl = classical_controller(four_storey, "C2", "lqg", Weights.of(four_storey))
    qs = [q.model_copy(update={"threshold": 0.75 * q.threshold})
          for q in four_storey.quantities]
    p = four_storey.model_copy(update={"quantities": qs})
    ds = validate(p, ctl, samples=1000, theta="actual", seed=1, workers=2)
    mc, se = float(ds["pf_monte_carlo"]), float(ds["pf_monte_carlo_se"])
    rice = evaluate(p, ctl, "actual").pf_conditional
    assert 0.005 < mc < 0.2
    assert abs(rice - mc) < 3 * se, (rice, mc, se)
    disc = float(ds["pf_discrete"])
    assert abs(disc - mc) < 3 * np.hypot(se, float(ds["pf_discrete_se"]))


def test_a_state_space_record_read_back_is_the_same_controller(tmp_path, four_storey):
    from rbrc_cosim.designer.record import design_dataset, read_controller
    from rbrc_cosim.io.records import save_dataset
    d = design_classical(four_storey, "C2", "lqg")
    save_dataset(design_dataset(d), tmp_path / "d.nc")
    c = read_controller(tmp_path / "d.nc", four_storey)
    assert isinstance(c, Controller) and c.layout.dynamic
    for a, b in zip(c.state_space(), d.controller.state_space()):
        np.testing.assert_array_equal(a, b)
