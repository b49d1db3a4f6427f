"""Several actuators (issue 23): MIMO output feedback u[k] = Σ_p G_p z[k−p] with G_p
n_u × n_o, fixed-zero patterns, [[actuators]] on a linear structure beside the AMD.

Checked by routes that share no code with the design model's assembly: the Lyapunov σ
against a long simulation of the closed loop stepped by hand with the G_p matrices; the
analytic gain gradient against the complex step and central differences; the one-pass θ
gradient against the complex step; a controller that commands only the AMD against the
same problem without braces; the decentralised pattern's zeros."""

import re

import numpy as np
import pytest

from rbrc_cosim import load_problem
from rbrc_cosim.model.loading import builtin_text
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.reliability.conditional import ConditionalModel, Gradient
from rbrc_cosim.reliability.discrete import Layout, close_loop, zoh
from rbrc_cosim.reliability.response import lyapunov
from tests.frames import example1_linear_text
from tests.opensees_frame import opensees_works

N = 4
BRACES = '''
[[actuators]]
name = "brace_1"
dof = "1.ux"
force_per_command = 2.0

[[actuators]]
name = "brace_3"
location = { "3.ux" = 1.0, "2.ux" = -1.0 }
force_per_command = 1.5
'''
CONTROLLERS = '''
[controllers.MIMO]
sensors = ["x_1", "x_4"]
lags = [0, 1]

[controllers.DEC]
sensors = ["x_1", "x_3", "x_4"]
actuators = ["brace_1", "brace_3", "amd"]
pattern = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
lags = [0]

[controllers.AMD_ONLY]
sensors = ["x_4"]
actuators = ["amd"]
lags = [0]

[[quantities]]
name = "force_1"
kind = "actuator-force"
actuator = "brace_1"
threshold = 40.0
'''


def linear_text(folder):
    """Example 1 as a linear structure, without the paper's gains (its controllers then
    command every actuator)."""
    return example1_linear_text(folder, re.sub(r"paper_gains = .*\n", "",
                                               builtin_text("four-storey")), N)


@pytest.fixture(scope="module")
def braced(tmp_path_factory):
    folder = tmp_path_factory.mktemp("braced")
    (folder / "p.toml").write_text(linear_text(folder) + BRACES + CONTROLLERS)
    return load_problem(folder / "p.toml")


@pytest.fixture(scope="module")
def unbraced(tmp_path_factory):
    folder = tmp_path_factory.mktemp("unbraced")
    (folder / "p.toml").write_text(linear_text(folder) + CONTROLLERS.split("[[quantities]]")[0]
                                   .replace('actuators = ["brace_1", "brace_3", "amd"]\n'
                                            'pattern = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n', ""))
    return load_problem(folder / "p.toml")


GAINS = {"MIMO": np.array([20.0, -5.0, -10.0, 2.0, 3.0, -5.0,          # lag 0: amd, b1, b3
                           -5.0, 1.0, 5.0, -1.0, -1.0, 2.0]),           # lag 1
         "DEC": np.array([-25.0, -15.0, 35.0])}


def test_the_problem_has_three_actuators_and_the_layouts_their_shapes(braced):
    assert braced.actuator_names == ["amd", "brace_1", "brace_3"]
    lay = Layout.of(braced, "MIMO")
    assert lay.n_u == 3 and lay.n_free == 2 * 3 * 2
    G = lay.gain_matrices(GAINS["MIMO"])
    assert G.shape == (2, 3, 2) and G[1, 2, 1] == 2.0 and G[0, 1, 0] == -10.0
    dec = Layout.of(braced, "DEC")
    assert dec.n_free == 3
    G = dec.gain_matrices(GAINS["DEC"])[0]
    # rows: amd, brace_1, brace_3; the pattern's actuators are brace_1, brace_3, amd
    expect = np.zeros((3, 3))
    expect[1, 0], expect[2, 1], expect[0, 2] = -25.0, -15.0, 35.0
    assert np.array_equal(G, expect)
    assert dec.labels() == ["G_0(brace_1, x_1)", "G_0(brace_3, x_3)", "G_0(amd, x_4)"]


def test_brace_forces_enter_the_model_as_their_location_vectors(braced):
    """B_c's velocity block is M⁻¹ T_c κ (M = I here, the AMD's DOF last)."""
    plant = build_plant(braced, parameter_values(braced, "actual"))
    nd = plant.n_dof
    iv = plant.n_wf + nd
    Bc = plant.Bc[iv:iv + nd]
    ms = 0.01 * N
    assert np.allclose(Bc[:, 1], [2.0, 0, 0, 0, 0])
    assert np.allclose(Bc[:, 2], [0, -1.5, 1.5, 0, 0])
    assert np.allclose(Bc[:, 0], [0, 0, 0, -1.0, 1.0 / ms])
    P, D = plant.rows["force_1"]
    assert not P.any() and np.allclose(D, [[0.0, 2.0, 0.0]])


def _simulated_sigma(problem, layout, gains, names, steps, seed=0):
    """σ of the quantities from stepping the discrete plant (eq. 10) under the law u[k] =
    Σ_p G_p z[k−p] written out with the gain matrices: no Φ, no Lyapunov equation."""
    values = parameter_values(problem, "actual")
    plant = build_plant(problem, values)
    d = zoh(plant, problem.dt)
    G = layout.gain_matrices(gains)
    L0 = np.vstack([plant.rows[s][0] for s in layout.sensors])
    sd = np.array([problem.sensor(s).noise_std for s in layout.sensors])
    P = np.vstack([plant.rows[k][0] for k in names])
    Dq = np.vstack([plant.rows[k][1] for k in names])
    rng = np.random.default_rng(seed)
    sw = np.sqrt(2 * np.pi / problem.dt)
    v = np.zeros(plant.n)
    hist = [np.zeros(layout.n_o) for _ in range(G.shape[0])]
    out = np.empty((steps, len(names)))
    for k in range(steps):
        z = L0 @ v + sd * rng.standard_normal(layout.n_o)
        hist = [z] + hist[:-1]
        u = sum(G[p] @ hist[p] for p in range(G.shape[0]))
        out[k] = P @ v + Dq @ u
        v = d.Ad @ v + d.Bd[:, 0] * sw * rng.standard_normal() + d.Bcd @ u
    burn = 2000
    x = out[burn:]
    batches = x[: len(x) // 50 * 50].reshape(50, -1, len(names))
    s_batch = np.sqrt((batches**2).mean(1))
    return np.sqrt((x**2).mean(0)), s_batch.std(0, ddof=1) / np.sqrt(50)


@pytest.mark.parametrize("name", ["MIMO", "DEC"])
def test_lyapunov_sigma_matches_a_long_simulation_of_the_mimo_loop(braced, name):
    layout = Layout.of(braced, name)
    gains = GAINS[name]
    names = ["drift_1", "drift_3", "stroke", "force_1"]
    plant = build_plant(braced, parameter_values(braced, "actual"))
    cl = close_loop(braced, plant, zoh(plant, braced.dt), layout, gains, names)
    assert np.max(np.abs(np.linalg.eigvals(cl.Phi))) < 1
    Sigma = lyapunov(cl.Phi, cl.Q)
    sigma = np.sqrt(np.einsum("ij,jk,ik->i", cl.a, Sigma, cl.a) + (cl.b**2 * cl.Sn).sum(1))
    sim, se = _simulated_sigma(braced, layout, gains, names, 60_000)
    assert np.all(np.abs(sim - sigma) < 4 * se + 1e-12), (sim, sigma, se)
    assert np.all(se < 0.05 * sigma)      # the check can tell a wrong column from a right one


@pytest.mark.parametrize("name", ["MIMO", "DEC"])
def test_mimo_gain_gradient_against_the_complex_step_and_differences(braced, name):
    cm = ConditionalModel(braced, Layout.of(braced, name))
    theta = cm.family.actual_theta()
    g = GAINS[name]
    a = cm.evaluate(theta, g, Gradient.GAINS).grad_gains
    c = cm.evaluate(theta, g, Gradient.GAINS, gain_method="complex").grad_gains
    assert np.allclose(a, c, rtol=1e-7, atol=1e-9 * np.abs(c).max())
    h = 1e-4 * np.maximum(1.0, np.abs(g))
    fd = np.array([(cm.evaluate(theta, g + h[j] * e).log_pf
                    - cm.evaluate(theta, g - h[j] * e).log_pf) / (2 * h[j])
                   for j, e in enumerate(np.eye(len(g)))])
    assert np.allclose(a, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


def test_mimo_theta_gradient_one_pass_against_the_complex_step(braced):
    lay = Layout.of(braced, "MIMO")
    one = ConditionalModel(braced, lay)
    cs = ConditionalModel(braced, lay)
    cs.theta_route = "complex"
    theta = one.family.actual_theta()
    a = one.evaluate(theta, GAINS["MIMO"], Gradient.THETA).grad_theta
    b = cs.evaluate(theta, GAINS["MIMO"], Gradient.THETA).grad_theta
    assert np.allclose(a, b, rtol=1e-6, atol=1e-9 * np.abs(b).max())


def test_commanding_only_the_amd_is_the_problem_without_braces(braced, unbraced):
    """The braces of an AMD-only controller exert no force: the same σ as without them."""
    names = ["drift_1", "drift_4", "stroke"]
    out = []
    for problem in (braced, unbraced):
        plant = build_plant(problem, parameter_values(problem, "actual"))
        cl = close_loop(problem, plant, zoh(plant, problem.dt),
                        Layout.of(problem, "AMD_ONLY"), [-40.0], names)
        S = lyapunov(cl.Phi, cl.Q)
        out.append(np.einsum("ij,jk,ik->i", cl.a, S, cl.a) + (cl.b**2 * cl.Sn).sum(1))
    assert np.allclose(out[0], out[1], rtol=1e-10, atol=0)


BAD = [
    ('[[actuators]]\nname = "b"\n', "give its `dof` or its `location`"),
    ('[[actuators]]\nname = "b"\ndof = "9.ux"\n', "no DOF '9.ux'"),
    ('[[actuators]]\nname = "amd"\ndof = "1.ux"\n', "not \"amd\""),
    ('[[actuators]]\nname = "b"\nlocation = { "1.ux" = 0.0 }\n', "finite nonzero"),
    ('[controllers.X]\nsensors = ["x_1"]\nlags = [0]\nactuators = ["nope"]\n',
     "give distinct names among"),
    ('[controllers.X]\nsensors = ["x_1"]\nlags = [0]\npattern = [[1, 1]]\n', "must be 1×1"),
    ('[controllers.X]\nsensors = ["x_1"]\nlags = [0]\npattern = [[2]]\n', "holds 0"),
    ('[[quantities]]\nname = "f"\nkind = "actuator-force"\nactuator = "nope"\nthreshold = 1\n',
     "unknown actuator 'nope'"),
    ('[[quantities]]\nname = "f"\nkind = "actuator-force"\nthreshold = 1\n', "`actuator`"),
]


@pytest.mark.parametrize("extra,message", BAD)
def test_bad_actuators_are_one_clear_error(tmp_path, extra, message):
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    path = tmp_path / "p.toml"
    path.write_text(linear_text(tmp_path) + extra)
    r = CliRunner().invoke(cli, ["evaluate", str(path), "-c", "C2"])
    assert r.exit_code == 2 and message in r.output, r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1


def test_braces_on_a_shear_building_are_refused():
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.model.loading import parse_problem
    with pytest.raises(ProblemError, match="need a \\[structure\\] of kind \"linear\""):
        parse_problem(builtin_text("four-storey") + '[[actuators]]\nname = "b"\ndof = "1.ux"\n')


def _exact_closed_loop(problem, layout, gains, ag, noise, names):
    """The exact ZOH of the design model under u[k] = Σ_p G_p z[k−p], G_p n_u × n_o, with
    the co-simulation's ground motion and noise: what the FMUs must reproduce."""
    values = parameter_values(problem, "actual")
    plant = build_plant(problem, values)
    d = zoh(plant, problem.dt)
    s0 = np.sqrt(problem.excitation.S0)
    G = layout.gain_matrices(gains)
    L0 = np.vstack([plant.rows[s][0] for s in layout.sensors])
    zn = np.stack([noise[s] for s in layout.sensors], 1)
    P = np.vstack([plant.rows[k][0] for k in names])
    Dq = np.vstack([plant.rows[k][1] for k in names])
    v = np.zeros(plant.n)
    hist = [np.zeros(layout.n_o)] * G.shape[0]
    out, cmds = [], []
    for k in range(len(ag)):
        z = L0 @ v + zn[k]
        hist = [z] + hist[:-1]
        u = sum(G[p] @ hist[p] for p in range(G.shape[0]))
        out.append(P @ v + Dq @ u)
        cmds.append(u)
        v = d.Ad @ v + d.Bd[:, 0] / s0 * ag[k] + d.Bcd @ u
    return np.array(out), np.array(cmds)


@pytest.mark.parametrize("name", ["MIMO", "DEC"])
def test_the_fmus_reproduce_the_exact_mimo_loop(braced, name):
    """Ideal actuators, one communication step: the co-simulation (LinearStateSpace FMU
    with a command input per brace, the AMD's actuator, the C master's n_u commands) is
    the exact discretisation, to rounding."""
    from rbrc_cosim.cosim.run import run_plant
    from rbrc_cosim.designer.controller import Controller
    layout = Layout.of(braced, name)
    rng = np.random.default_rng(3)
    K = 2000
    ag = rng.standard_normal(K) * np.sqrt(2 * np.pi * 0.01 / braced.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(K) for s in braced.sensors}
    ctl = Controller(name, layout, GAINS[name])
    run, _ = run_plant(braced, parameter_values(braced, "actual"), "controlled", ctl, ag, noise)
    assert not run.diverged and run.command.shape == (K, 3)
    names = ["drift_1", "drift_3", "stroke", "force_1"]
    q = run.quantities
    got = np.column_stack([q[k] for k in names])
    ref, cmds = _exact_closed_loop(braced, layout, GAINS[name], ag, noise, names)
    assert np.allclose(run.command, cmds, rtol=0, atol=1e-9 * np.abs(cmds).max())
    scale = np.sqrt((ref**2).mean(0))
    assert np.all(np.sqrt(((got - ref) ** 2).mean(0)) < 1e-9 * scale), (got[:3], ref[:3])


def test_loop_stability_of_a_mimo_loop_is_its_closed_loop_matrix(braced):
    """Without delay the loop-stability matrix (commands as states) has the spectral radius
    of Φ (eq. 15); a delay of one step changes it."""
    from rbrc_cosim.analysis.loop_stability import loop_stability
    from rbrc_cosim.designer.controller import Controller
    layout = Layout.of(braced, "MIMO")
    ctl = Controller("MIMO", layout, GAINS["MIMO"])
    plant = build_plant(braced, parameter_values(braced, "nominal"), sensors=set(layout.sensors))
    cl = close_loop(braced, plant, zoh(plant, braced.dt), layout, GAINS["MIMO"], ["drift_1"])
    rho = np.max(np.abs(np.linalg.eigvals(cl.Phi)))
    got = loop_stability(braced, ctl, delay=0.0)
    assert abs(got.spectral_radius - rho) < 1e-10
    assert abs(loop_stability(braced, ctl, delay=1.0).spectral_radius - rho) > 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("name", ["CEN", "DEC"])
def test_two_braces_on_the_torsional_frame_against_monte_carlo(tmp_path, name):
    """Issue 23's check: two actuators on the imported 3D torsional frame, shaken along x
    and y, a centralised and a decentralised pattern, each designed, then 400
    co-simulations over the prior. The exact discrete first passage must agree with them
    (the MIMO model itself, 3 s.e.), and eq. (28) with Rice's P(F|θ) averaged over the
    draws (the Laplace expansion of the same integrand, 5 %). Eq. (28) against Monte Carlo:
    within 3 s.e. (or 5 %) for the centralised controller; for the decentralised one eq.
    (24)'s Poisson assumption is 1.5× high (1000 samples: 3.7 s.e., docs/findings/
    own-structure.md), so there it is asked to be conservative and below twice Monte
    Carlo."""
    if (why := opensees_works()) is not None:
        pytest.skip(f"openseespy does not import here: {why}")
    from click.testing import CliRunner

    from rbrc_cosim.analysis.validation import report, validate
    from rbrc_cosim.cli import cli
    from rbrc_cosim.designer.optimiser import design
    from tests.opensees_frame import braced_torsional_problem
    p = load_problem(braced_torsional_problem(tmp_path, CliRunner(), cli))
    assert p.directions == ["ux", "uy"] and p.actuator_names == ["amd", "brace_s", "brace_n"]
    d = design(p, name, starts=1, seed=0)
    assert np.all(np.abs(d.gains) > 50.0)            # the braces are used
    out = report(validate(p, d.controller, samples=400, seed=1, workers=2))
    mc, se = out["pf_monte_carlo"], out["pf_monte_carlo_se"]
    if name == "CEN":
        assert abs(out["pf_asymptotic"] - mc) <= max(3 * se, 0.05 * mc), out
    else:
        assert mc - 3 * se <= out["pf_asymptotic"] <= 2 * mc + 3 * se, out
    both = np.hypot(se, out["pf_discrete_se"])
    assert abs(out["pf_discrete"] - mc) <= 3 * both, out
    assert abs(out["pf_asymptotic"] - out["pf_rice"]) <= 0.05 * out["pf_rice"] + \
        3 * out["pf_rice_se"], out


def test_an_exported_mimo_controller_equals_rbrc_simulate(braced, tmp_path):
    """The controller FMU with a command per actuator (u_amd, u_brace_1, u_brace_3), in a
    Gauss–Seidel loop written here on fmpy's FMU2Slave with the structure FMU, against our
    master's run, noise-free."""
    from rbrc_cosim.cosim.binding import unpack
    from rbrc_cosim.cosim.controller_fmu import controller_spec, export_controller
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    from tests.plant_parts import builtin_parts
    p = braced.with_noise_std(0.0)
    ctl = Controller("MIMO", Layout.of(p, "MIMO"), GAINS["MIMO"])
    a = np.random.default_rng(3).standard_normal(600)
    a[:2] = 0.0
    csv = tmp_path / "ag.csv"
    csv.write_text("time_s,acceleration_m_s2\n" + "\n".join(
        f"{k * 0.01:.2f},{float(y)!r}" for k, y in enumerate(a)))
    ds = simulate(p, ctl, str(csv), structure="actual", cases=("controlled",))
    ag = ds["ground_acceleration"].values
    ref = ds["floor_displacement"].sel(case="controlled").values
    cmd = ds["actuator_command"].sel(case="controlled").values
    plant = builtin_parts(p, parameter_values(p, "actual"), "controlled")
    assert plant.actuator_params["D[1,1]"] == 1.0          # the AMD's f_c = 1 · u
    fmu = tmp_path / "mimo.fmu"
    export_controller(p, ctl, fmu)
    s_u = unpack(plant.structure, plant.structure_spec)
    c_u = unpack(fmu, controller_spec(p, ctl))

    from tests.test_controller_fmu import fmpy_slave
    S, C = fmpy_slave(s_u, "structure"), fmpy_slave(c_u, "controller")
    S.setReal([s_u.vr[k] for k in plant.structure_params],
              [float(v) for v in plant.structure_params.values()])
    S.exitInitializationMode()
    C.exitInitializationMode()
    xs = [s_u.vr[v.split(".", 1)[1]] for v in plant.system.floors.displacement]
    assert len(xs) == N
    ins = [s_u.vr[v.name] for v in plant.structure_spec.inputs]   # ag, f_c, brace_1, brace_3
    us_vr = [c_u.vr[f"u_{n}"] for n in p.actuator_names]
    out, us = np.empty_like(ref), np.empty((len(ag), 3))
    for k in range(len(ag)):
        out[k] = S.getReal(xs)
        C.setReal([c_u.vr["x_1"], c_u.vr["x_4"]], [out[k][0], out[k][3]])
        us[k] = C.getReal(us_vr)
        S.setReal(ins, [ag[k], *us[k]])
        S.doStep(k * p.dt, p.dt)
        C.doStep(k * p.dt, p.dt)
    S.terminate(), C.terminate()
    S.freeInstance(), C.freeInstance()
    assert np.abs(us[:, 1:]).max() > 0
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_allclose(us, cmd, rtol=0, atol=1e-9 * np.abs(cmd).max())


def test_a_mimo_lqg_separates_into_regulator_and_estimator(braced):
    """python-control's LQR with three commands (AMD and both braces) and the Kalman
    filter: the closed loop's eigenvalues are eig(Ā − B̄_c K) ∪ eig(Ā − L L₀); and an
    LQG that commands only the braces leaves the AMD's row of C_c, D_c zero."""
    pytest.importorskip("control")
    from rbrc_cosim.designer.lqg import (Weights, classical_controller, design_model, kalman,
                                         lqr_gain)
    w = Weights.of(braced, command=1e-2)     # smaller ρ: an LQG unstable on its own
    m = design_model(braced, ["x_1", "x_4"])
    assert m.Bcd.shape[1] == 3
    ctl = classical_controller(braced, "MIMO", "lqg", w, m)
    cm = ConditionalModel(braced, ctl.layout)
    Phi = cm.closed_loop(cm.family.nominal_theta(), ctl.gains).Phi
    K = lqr_gain(m, w)
    L, _ = kalman(m)
    assert K.shape == (3, m.Ad.shape[0])
    expected = np.concatenate([np.linalg.eigvals(m.Ad - m.Bcd @ K),
                               np.linalg.eigvals(m.Ad - L @ m.L0)])
    got = np.linalg.eigvals(Phi)
    assert np.abs(expected[:, None] - got[None, :]).min(1).max() < 1e-7
    braces = classical_controller(braced, "DEC", "lqg", w)   # brace_1, brace_3, amd: all
    assert braces.state_space()[2].shape[0] == 3
    only = Layout.of(braced, "AMD_ONLY")
    ctl1 = classical_controller(braced, "AMD_ONLY", "lqg", w)
    _, _, C, D = ctl1.state_space()
    assert only.outputs == ("amd", "brace_1", "brace_3")
    assert np.abs(C[0]).max() > 0 and not C[1:].any() and not D[1:].any()


PUMPED = BRACES.replace('force_per_command = 1.5\n', 'dynamics = { kind = "hydraulic", '
                        'bulk_modulus = 2.0, k_a = 50.0, k_q = 500.0, volume = 1.0, '
                        'area = 0.1 }\n') + '''
[[quantities]]
name = "force_3"
kind = "actuator-force"
actuator = "brace_3"
threshold = 40.0
'''


@pytest.fixture(scope="module")
def pumped(tmp_path_factory):
    """brace_3 with its own hydraulic actuator (eqs. 6-7 along its location vector: A_f =
    −200 s⁻¹, 1 N per unit command at rest)."""
    folder = tmp_path_factory.mktemp("pumped")
    (folder / "p.toml").write_text(linear_text(folder) + PUMPED + CONTROLLERS)
    return load_problem(folder / "p.toml")


def test_a_hydraulic_brace_is_eq7_along_its_location(pumped):
    """Its state f obeys ḟ = A_f f + B_f (ẋ_3 − ẋ_2) + B_fu u_3 and pushes T_c's column."""
    plant = build_plant(pumped, parameter_values(pumped, "actual"))
    nd, iv = plant.n_dof, plant.n_wf + plant.n_dof
    k = plant.n_wf + 2 * nd                       # the first actuator state
    Af, Bf, Bfu = -2 * 2.0 * 50 / 1.0, -2 * 2.0 * 0.1**2 / 1.0, 2 * 2.0 * 0.1 * 500 / 1.0
    assert plant.A[k, k] == Af and plant.Bc[k, 2] == Bfu
    assert np.allclose(plant.A[k, iv:iv + nd], Bf * np.array([0, -1.0, 1.0, 0, 0]))
    assert np.allclose(plant.A[iv:iv + nd, k], [0, -1.0, 1.0, 0, 0])     # M = I
    assert not plant.Bc[iv:iv + nd, 2].any()     # no direct force from the command
    P, D = plant.rows["force_3"]
    assert P[0, k] == 1.0 and not D.any()


@pytest.mark.parametrize("name", ["MIMO", "DEC"])
def test_hydraulic_brace_sigma_and_gradient(pumped, name):
    layout = Layout.of(pumped, name)
    names = ["drift_1", "drift_3", "force_3"]
    plant = build_plant(pumped, parameter_values(pumped, "actual"))
    cl = close_loop(pumped, plant, zoh(plant, pumped.dt), layout, GAINS[name], names)
    S = lyapunov(cl.Phi, cl.Q)
    sigma = np.sqrt(np.einsum("ij,jk,ik->i", cl.a, S, cl.a) + (cl.b**2 * cl.Sn).sum(1))
    sim, se = _simulated_sigma(pumped, layout, GAINS[name], names, 60_000)
    assert np.all(np.abs(sim - sigma) < 4 * se + 1e-12), (sim, sigma, se)
    cm = ConditionalModel(pumped, layout)
    theta = cm.family.actual_theta()
    a = cm.evaluate(theta, GAINS[name], Gradient.GAINS).grad_gains
    c = cm.evaluate(theta, GAINS[name], Gradient.GAINS, gain_method="complex").grad_gains
    assert np.allclose(a, c, rtol=1e-7, atol=1e-9 * np.abs(c).max())


def test_the_cosimulated_hydraulic_brace_converges_to_the_exact_zoh(pumped):
    """The brace's HydraulicActuator FMU, fed its command and the structure's velocity
    along its location, against the exact ZOH of the design model: the coupling's error
    is second order in the communication step (1e-3 at the default substeps)."""
    from rbrc_cosim.cosim.run import run_plant
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.builtin_plant import default_substeps
    layout = Layout.of(pumped, "MIMO")
    rng = np.random.default_rng(3)
    K = 2000
    ag = rng.standard_normal(K) * np.sqrt(2 * np.pi * 0.01 / pumped.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(K) for s in pumped.sensors}
    values = parameter_values(pumped, "actual")
    n_sub = default_substeps(pumped, values, "controlled")
    assert n_sub >= 40                                     # 20 per 1/|A_f| = 5 ms
    names = ["drift_1", "drift_3", "force_3"]
    ref, _ = _exact_closed_loop(pumped, layout, GAINS["MIMO"], ag, noise, names)
    errs = []
    for sub in (None, 2 * n_sub):
        run, _ = run_plant(pumped, values, "controlled", Controller("MIMO", layout,
                                                                    GAINS["MIMO"]), ag,
                           noise, substeps=sub)
        q = run.quantities
        got = np.column_stack([q[k] for k in names])
        errs.append(np.sqrt(((got - ref) ** 2).mean(0) / (ref**2).mean(0)))
    assert np.all(errs[0] < 1e-3), errs
    assert np.all(errs[1][:2] < 0.4 * errs[0][:2]), errs   # drifts: second order (¼)
    assert errs[1][2] < 0.6 * errs[0][2], errs             # the force itself: about ½


def test_an_h2_design_commanding_only_the_amd_is_the_unbraced_ones(braced, unbraced):
    """h2syn with the braces' columns left out of the design model: the same controller,
    and the same P(F|Θ), as the problem without braces; and an H2 of three commands."""
    pytest.importorskip("slycot")
    from rbrc_cosim.designer.lqg import Weights, design_classical
    a = design_classical(braced, "AMD_ONLY", "h2", Weights.of(braced, command=1e-6))
    b = design_classical(unbraced, "AMD_ONLY", "h2", Weights.of(unbraced, command=1e-6))
    assert abs(a.pf - b.pf) <= 1e-6 * b.pf, (a.pf, b.pf)
    three = design_classical(braced, "DEC", "h2", Weights.of(braced, command=1e-2))
    assert three.controller.state_space()[3].shape == (3, 3) and 0 < three.pf < 1e-3
