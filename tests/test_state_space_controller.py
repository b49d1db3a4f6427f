"""Dynamic controllers, ``[controllers.X] kind = "state-space"`` (issue 27).

- C3 of Example 1 written as a state-space controller (its readings' history as the state)
  and C2 written as D only give the output feedback's P(F|θ) and co-simulation to 1e-12:
  two routes through the Lyapunov pair and through the C master;
- a controller with a state of its own: the Lyapunov σ against the sample σ of a long
  co-simulation, and its loop stability against the eigenvalues of a closed loop written
  out here;
- bad matrices are one line naming the field.
"""
import numpy as np
import pytest

from rbrc_cosim.analysis.loop_stability import loop_stability
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.evaluation import evaluate
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.reliability.conditional import ConditionalModel
from tests.dynamic import A_LOWPASS, dynamic_problem


@pytest.fixture(scope="module")
def problem():
    return dynamic_problem()


@pytest.mark.parametrize("static, dynamic", [("C3", "C3ss"), ("C2", "C2d")])
def test_the_output_feedback_as_a_state_space_controller(problem, static, dynamic):
    a, b = Controller.of(problem, static), Controller.of(problem, dynamic)
    for which in ("nominal", "actual"):
        ea, eb = evaluate(problem, a, which), evaluate(problem, b, which)
        assert eb.conditional.stable
        assert abs(eb.pf_conditional / ea.pf_conditional - 1) < 1e-12
        np.testing.assert_allclose(eb.conditional.sigma, ea.conditional.sigma, rtol=1e-12)
        np.testing.assert_allclose(eb.conditional.sigma_rate, ea.conditional.sigma_rate,
                                   rtol=1e-12)
    # the robust integral's design-point search takes the θ gradient by another route
    # (complex step, not the one-pass adjoint), so it stops a hair elsewhere
    assert abs(eb.robust.pf / ea.robust.pf - 1) < 1e-6
    ra = simulate(problem, a, "white", seed=4, duration=5.0, cases=("controlled",))
    rb = simulate(problem, b, "white", seed=4, duration=5.0, cases=("controlled",))
    for v in ("command", "floor_displacement", "measurement", "drift_1", "stroke"):
        x, y = ra[v].values, rb[v].values
        assert np.abs(x).max() > 0
        assert np.abs(x - y).max() <= 1e-12 * np.abs(x).max(), v
    assert (loop_stability(problem, b).spectral_radius
            == pytest.approx(loop_stability(problem, a).spectral_radius, rel=1e-12))


def test_a_controller_with_its_own_state_lyapunov_against_a_long_simulation(problem):
    """σ of the drifts and the command by eq. (20) on the loop [v; x_c], against the
    sample σ of 400 s of co-simulated white-noise response (its sampling error about
    1/√(2 N_eff): a few per cent)."""
    ctl = Controller.of(problem, "lowpass")
    cm = ConditionalModel(problem, ctl.layout)
    ev = cm.evaluate(cm.family.actual_theta(), ctl.gains)
    assert ev.stable
    ds = simulate(problem, ctl, "white", seed=11, duration=400.0, cases=("controlled",))
    k0 = int(5.0 / problem.dt)           # the start-up transient left out
    names = [q.name for q in problem.quantities]
    for q in ("drift_1", "drift_4", "fcn"):
        sample = float(np.std(ds[q].sel(case="controlled").values[k0:]))
        assert sample == pytest.approx(ev.sigma[names.index(q)], rel=0.06), q


def test_the_state_space_loop_stability_against_a_closed_loop_written_out(problem):
    """The spectral radius of [v; x_c] closed by the low-pass controller, assembled here
    from the plant's ZOH without the package's loop code, against loop_stability."""
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.plant import build_plant
    from rbrc_cosim.reliability.discrete import zoh
    values = parameter_values(problem, "nominal")
    plant = build_plant(problem, values, True, sensors={"x_4"})
    d = zoh(plant, problem.dt)
    L = plant.rows["x_4"][0]
    n = plant.n
    Phi = np.zeros((n + 1, n + 1))
    Phi[:n, :n] = d.Ad + 26.0 * d.Bcd @ L
    Phi[:n, n] = 60.0 * d.Bcd[:, 0]
    Phi[n, :n] = (1 - A_LOWPASS) * L[0]
    Phi[n, n] = A_LOWPASS
    rho = np.abs(np.linalg.eigvals(Phi)).max()
    got = loop_stability(problem, Controller.of(problem, "lowpass"), stages=False,
                         delay=0.0).spectral_radius
    assert got == pytest.approx(rho, rel=1e-10)


def test_a_continuous_controller_is_discretised_by_zoh(problem):
    """time = "continuous": A_c = -ω, B_c = ω becomes e^{-ωΔt}, 1 - e^{-ωΔt}."""
    w = 2 * np.pi * 20.0
    p = dynamic_problem(f"""
[controllers.lp_continuous]
kind = "state-space"
time = "continuous"
sensors = ["x_4"]
A = {-w!r}
B = {w!r}
C = 60.0
D = 26.0
""")
    m = p.controller_config("lp_continuous").matrices
    assert m.A[0, 0] == pytest.approx(A_LOWPASS, rel=1e-13)
    assert m.B[0, 0] == pytest.approx(1 - A_LOWPASS, rel=1e-12)


def test_matrices_from_an_npz_beside_the_problem(tmp_path):
    from rbrc_cosim.model.loading import builtin_text, load_problem
    np.savez(tmp_path / "ctl.npz", A=np.array([[A_LOWPASS]]), B=np.array([[1 - A_LOWPASS]]),
             C=np.array([[60.0]]), D=np.array([[26.0]]))
    (tmp_path / "p.toml").write_text(builtin_text("four-storey") + """
[controllers.lowpass]
kind = "state-space"
sensors = ["x_4"]
file = "ctl.npz"
A = "A"
B = "B"
C = "C"
D = "D"
""")
    a = load_problem(tmp_path / "p.toml")
    b = dynamic_problem()
    ea = evaluate(a, Controller.of(a, "lowpass"), "actual")
    eb = evaluate(b, Controller.of(b, "lowpass"), "actual")
    assert ea.pf_conditional == eb.pf_conditional


BAD = {
    "non-square": ('A = [[0.5, 0.0]]\nB = [[1.0]]\nC = [[1.0]]\nD = 1.0',
                   "`controllers.bad.A` must be square, got 1×2"),
    "unstable": ('A = 1.2\nB = 1.0\nC = 1.0\nD = 1.0', "unstable on its own"),
    "marginal": ('A = 1.0\nB = 1.0\nC = 1.0\nD = 1.0', "spectral radius of A_c = 1 ≥ 1"),
    "B rows": ('A = 0.5\nB = [[1.0], [2.0]]\nC = 1.0\nD = 1.0',
               "`controllers.bad.B` is 2×1; A is 1×1 and the controller reads 1 sensor(s)"),
    "D size": ('D = [[1.0, 2.0]]', "`controllers.bad.D` is 1×2"),
    "no D": ('A = 0.5\nB = 1.0\nC = 1.0', "needs `D`"),
    "no B": ('A = 0.5\nC = 1.0\nD = 1.0', "needs `B` and `C`"),
    "lags": ('lags = [0]\nD = 1.0', "takes no `lags`"),
    "nan": ('D = nan', "non-finite"),
    "ragged": ('A = [[0.5], [0.1, 0.2]]\nB = [[1.0], [1.0]]\nC = [[1.0, 1.0]]\nD = 1.0',
               "not a matrix of numbers"),
    "missing npz": ('file = "nowhere.npz"\nD = "D"', "no file"),
    "no array": ('D = "D"', "no such array"),
    "unknown sensor": ('D = [[1.0, 1.0]]\nsensors = ["x_4", "x_9"]', "unknown sensor 'x_9'"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_controller_matrices_are_one_line(case):
    body, expected = BAD[case]
    sensors = "" if "sensors" in body else 'sensors = ["x_4"]\n'
    with pytest.raises(ProblemError) as e:
        dynamic_problem(f'\n[controllers.bad]\nkind = "state-space"\n{sensors}{body}\n')
    assert expected in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_gains_are_refused_for_a_state_space_controller(problem):
    from rbrc_cosim.errors import ParameterError
    with pytest.raises(ParameterError, match="takes no --gains"):
        Controller.of(problem, "lowpass", [1.0])
