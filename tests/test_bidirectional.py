"""Bidirectional ground motion (issue 23): `[structure] ground = ["ux", "uy"]`, each
direction with its own influence vector and excitation (`[excitations.uy]`, else
`[excitation]`), independent of each other.

Checked by routes that do not share the stacked model's assembly: σ² under both
directions against the sum of σ² of the two one-direction problems (independent inputs
superpose); the Lyapunov σ against a hand-stepped simulation; the co-simulation (an ag
input per direction in the FMU, the C master's per-direction ground feed) against the
exact ZOH; bad input one line."""

import re

import numpy as np
import pytest

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.model.loading import parse_problem
from rbrc_cosim.reliability.discrete import Layout, close_loop, zoh
from rbrc_cosim.reliability.response import lyapunov
from identification.settings import Emcee


def matrices():
    """Two floors, each with ux and uy (1 t), storeys coupled through an eccentric
    stiffness: K = [[Kx, Kc], [Kc, Ky]] in the order 1.ux, 1.uy, 2.ux, 2.uy."""
    kx, ky, kc = 4.0e5, 2.5e5, 0.6e5
    chain = np.array([[2.0, -1.0], [-1.0, 1.0]])
    K = np.zeros((4, 4))
    for a, b, k in ((0, 0, kx), (1, 1, ky), (0, 1, kc), (1, 0, kc)):
        K[np.ix_([a, 2 + a], [b, 2 + b])] += k * chain
    return 1000.0 * np.eye(4), K


def text(ground='["ux", "uy"]', extra=""):
    M, K = matrices()
    rows = lambda X: "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]"  # noqa
                                     for r in X) + "]"
    return f'''
dt = 0.01
duration = 10.0
[structure]
kind = "linear"
dofs = ["1.ux", "1.uy", "2.ux", "2.uy"]
mass = {rows(M)}
stiffness = [{{ matrix = {rows(K)}, scale = "k" }}]
damping = {{ kind = "rayleigh", mass = 0.3, stiffness = 0.002 }}
ground = {ground}
[[actuators]]
name = "brace_x"
dof = "1.ux"
force_per_command = 100.0
[[actuators]]
name = "brace_y"
dof = "1.uy"
force_per_command = 100.0
[excitation]
kind = "white-noise"
S0 = 0.004
[excitations.uy]
kind = "kanai-tajimi"
omega_g = 15.0
zeta_g = 0.6
S0 = 0.002
[parameters.k]
nominal = 1.0
actual = 1.05
prior = {{ kind = "lognormal", cov = 0.1 }}
[[sensors]]
name = "x2"
kind = "displacement"
dof = "2.ux"
noise_std = 1.0e-4
[[sensors]]
name = "y2"
kind = "displacement"
dof = "2.uy"
noise_std = 1.0e-4
[[quantities]]
name = "drift_x1"
kind = "drift"
dof = "1.ux"
threshold = 0.02
[[quantities]]
name = "drift_y2"
kind = "drift"
dof = "2.uy"
below = "1.uy"
threshold = 0.02
[[quantities]]
name = "acc_x2"
kind = "floor-acceleration"
dof = "2.ux"
threshold = 10.0
[controllers.XY]
sensors = ["x2", "y2"]
lags = [0]
''' + extra


GAINS = np.array([-200.0, 30.0, -20.0, -150.0])    # brace_x ← x2, y2; brace_y ← x2, y2


def sigma2(problem, names, gains=GAINS):
    plant = build_plant(problem, parameter_values(problem, "actual"))
    cl = close_loop(problem, plant, zoh(plant, problem.dt), Layout.of(problem, "XY"), gains,
                    names)
    S = lyapunov(cl.Phi, cl.Q)
    return np.einsum("ij,jk,ik->i", cl.a, S, cl.a) + (cl.b**2 * cl.Sn).sum(1), cl


NAMES = ["drift_x1", "drift_y2"]


KT_Y = '[excitations.uy]\nkind = "kanai-tajimi"\nomega_g = 15.0\nzeta_g = 0.6\nS0 = 0.002\n'
WHITE_Y = '[excitations.uy]\nkind = "white-noise"\nS0 = 0.002\n'
WHITE_X = '[excitation]\nkind = "white-noise"\nS0 = 0.004\n'


def test_two_directions_superpose_the_one_direction_problems():
    """Independent ground motions: σ² under both = σ²(ux alone) + σ²(uy alone), where the
    uy-alone problem takes its Kanai–Tajimi excitation as its only [excitation] (no sensor
    noise here: it would be counted in both)."""
    both, _ = sigma2(parse_problem(text()).with_noise_std(0.0), NAMES)
    x, _ = sigma2(parse_problem(text('"ux"').replace(KT_Y, "")).with_noise_std(0.0), NAMES)
    only_y = text('"uy"').replace(WHITE_X, "").replace("[excitations.uy]", "[excitation]")
    y, _ = sigma2(parse_problem(only_y).with_noise_std(0.0), NAMES)
    assert np.allclose(both, x + y, rtol=1e-9, atol=0), (both, x, y)
    assert np.all(x > 0.05 * both) and np.all(y > 0.05 * both)   # both directions matter


def test_lyapunov_sigma_against_a_hand_stepped_simulation():
    p = parse_problem(text())
    s2, cl = sigma2(p, NAMES)
    rng = np.random.default_rng(0)
    K, burn = 60_000, 2000
    x = np.zeros(cl.Phi.shape[0])
    lam, V = np.linalg.eigh(cl.Q)
    L = V * np.sqrt(np.maximum(lam, 0.0))             # L Lᵀ = Q (Q is only semidefinite)
    out = np.empty((K, len(NAMES)))
    for k in range(K):
        out[k] = cl.a @ x
        x = cl.Phi @ x + L @ rng.standard_normal(len(x))
    v = out[burn:] ** 2
    batches = v[: len(v) // 50 * 50].reshape(50, -1, len(NAMES)).mean(1)
    se = batches.std(0, ddof=1) / np.sqrt(50)
    noise = (cl.b**2 * cl.Sn).sum(1)
    assert np.all(np.abs(batches.mean(0) + noise - s2) < 4 * se), (batches.mean(0), s2, se)


def test_the_cosimulation_is_the_exact_zoh_of_both_directions():
    from rbrc_cosim.cosim.run import run_plant
    from rbrc_cosim.designer.controller import Controller
    p = parse_problem(text().replace(KT_Y, WHITE_Y))
    layout = Layout.of(p, "XY")
    values = parameter_values(p, "actual")
    rng = np.random.default_rng(4)
    n = 1500
    ag = rng.standard_normal((n, 2)) * np.sqrt(2 * np.pi * np.array([0.004, 0.002]) / p.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(n) for s in p.sensors}
    run, plan = run_plant(p, values, "controlled", Controller("XY", layout, GAINS), ag, noise)
    assert sum(lk.source == -1 for lk in plan.links) == 2     # an ag input per direction
    q = run.quantities
    # the exact ZOH of the design model, driven by the same ag (per unit w: B/√S0)
    dm = build_plant(p, values)
    d = zoh(dm, p.dt)
    Bag = d.Bd / np.sqrt([0.004, 0.002])
    G = layout.gain_matrices(GAINS)[0]
    L0 = np.vstack([dm.rows[s][0] for s in layout.sensors])
    zn = np.column_stack([noise[s] for s in layout.sensors])
    names = NAMES + ["acc_x2"]
    P = np.vstack([dm.rows[k][0] for k in names])
    Dq = np.vstack([dm.rows[k][1] for k in names])
    v = np.zeros(dm.n)
    ref = np.empty((n, len(names)))
    for k in range(n):
        u = G @ (L0 @ v + zn[k])
        ref[k] = P @ v + Dq @ u
        v = d.Ad @ v + Bag @ ag[k] + d.Bcd @ u
    got = np.column_stack([q[k] for k in names])
    scale = np.sqrt((ref**2).mean(0))
    assert np.all(np.sqrt(((got - ref) ** 2).mean(0)) < 1e-9 * scale)


def test_simulate_records_each_direction(tmp_path):
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    p = parse_problem(text())
    ds = simulate(p, Controller("XY", Layout.of(p, "XY"), GAINS), "kanai-tajimi",
                  duration=2.0, cases=("controlled",)) if False else None
    p = parse_problem(text().replace(KT_Y, WHITE_Y))
    ds = simulate(p, Controller("XY", Layout.of(p, "XY"), GAINS), "white", duration=2.0)
    ag = ds["ground_acceleration_direction"]
    assert ag.dims == ("time", "direction") and list(ds["direction"].values) == ["ux", "uy"]
    assert np.array_equal(ag.sel(direction="ux").values, ds["ground_acceleration"].values)
    ratio = ag.std("time").values
    assert 1.1 < ratio[0] / ratio[1] < 1.8          # √(S0_x / S0_y) = 1.41
    rec = simulate(p, Controller("XY", Layout.of(p, "XY"), GAINS), "elcentro", duration=2.0)
    assert not rec["ground_acceleration_direction"].sel(direction="uy").values.any()
    assert "uy stay still" in " ".join(rec.attrs["notes"] if isinstance(rec.attrs["notes"],
                                                                         list)
                                       else [rec.attrs["notes"]])


@pytest.mark.parametrize("change,message", [
    (('[excitations.uy]', '[excitations.uz]'), "not shaking directions"),
    (('ground = ["ux", "uy"]', 'ground = ["ux", "ux"]'), "distinct directions"),
    (('ground = ["ux", "uy"]', 'ground = ["ux", "uq"]'), "no DOF label ends in .uq"),
])
def test_bad_directions_are_one_clear_error(tmp_path, change, message):
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    path = tmp_path / "p.toml"
    path.write_text(text().replace(*change))
    r = CliRunner().invoke(cli, ["evaluate", str(path), "-c", "XY", "--gains", "0,0,0,0"])
    assert r.exit_code == 2 and message in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1


def test_the_parameters_are_identified_from_a_record_of_both_directions():
    """A co-simulated record under both directions' ground motions and both braces'
    commands: the measured-excitation likelihood replays every input (its prediction by
    the stepper equals the one by recursion), and the posterior of k covers its actual
    value."""
    import rbrc_cosim as r
    from identification.data import load_data
    from identification.likelihood import MeasuredExcitation
    p = parse_problem(text().replace(KT_Y, WHITE_Y))
    ds = r.simulate(p, r.Controller("XY", Layout.of(p, "XY"), GAINS), "white", duration=20.0,
                    seed=5)
    data = load_data(ds, p)
    assert data.excitation_rows.shape == (2, 2000) and data.command_rows.shape == (2, 2000)
    lik = MeasuredExcitation(p, data)
    thetas = np.array([[1.0], [1.05]])
    np.testing.assert_allclose(lik.predict(thetas), lik.predict_by_recursion(thetas),
                               rtol=1e-9, atol=1e-12)
    post = r.identify(p, ds, sampler=Emcee(walkers=8, steps=150), seed=0)
    k = post.posterior["k"].values.ravel()
    assert abs(k.mean() - 1.05) < 3 * k.std() + 1e-4, (k.mean(), k.std())
    assert k.std() < 0.01                   # it learnt something: the prior's sd is 0.1


def system_text(p) -> str:
    """The braced two-direction frame's own FMU as a hand-written [plant] system: the
    structure's state-space FMU with its matrices as parameters, each direction's ground
    acceleration and each brace's command fed by a table."""
    from rbrc_cosim.model.builtin_plant import builtin_system
    system = builtin_system(p, parameter_values(p, "actual"), "controlled")
    frame = system.components["structure"]
    params = ", ".join(f'"{k}" = {v!r}' for k, v in frame.parameters.items())
    ground, command = system.fed("ground_acceleration"), system.fed("command")
    ins = [ground["ux"][0], ground["uy"][0], command["brace_x"][0], command["brace_y"][0]]
    ins = [v.split(".", 1)[1] for v in ins]
    floors = system.floors
    out = {f"x_{i + 1}": v.split(".", 1)[1] for i, v in enumerate(floors.displacement)}
    out |= {f"a_{i + 1}": v.split(".", 1)[1] for i, v in enumerate(floors.acceleration)}
    return f'''
[plant]
ground_acceleration = {{ ux = "frame.{ins[0]}", uy = "frame.{ins[1]}" }}
command = {{ brace_x = "frame.{ins[2]}", brace_y = "frame.{ins[3]}" }}
[plant.components.frame]
fmu = "{frame.fmu}"
parameters = {{ {params} }}
[plant.sensors]
x2 = "frame.{out['x_3']}"
y2 = "frame.{out['x_4']}"
[plant.quantities]
drift_x1 = "frame.{out['x_1']}"
drift_y2 = {{ variable = "frame.{out['x_4']}", minus = "frame.{out['x_2']}" }}
acc_x2 = "frame.{out['a_3']}"
'''


def test_a_plant_system_takes_a_command_per_actuator_and_a_ground_per_direction():
    """The same frame's FMU written as a [plant] system, commands and ground motions fed
    by tables: the same run as the built-in plant to 1e-12 (each brace's command, both
    drifts, the measurements)."""
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    p = parse_problem(text().replace(KT_Y, WHITE_Y))
    sysp = parse_problem(text().replace(KT_Y, WHITE_Y) + system_text(p))
    c = Controller("XY", Layout.of(p, "XY"), GAINS)
    ref = simulate(p, c, "white", duration=3.0, seed=2, cases=("controlled",))
    got = simulate(sysp, c, "white", duration=3.0, seed=2, cases=("controlled",))
    assert sysp.plant is not None and p.plant is None
    for v in ("actuator_command", "drift_x1", "drift_y2", "acc_x2", "measurement"):
        scale = np.abs(ref[v].values).max()
        assert scale > 0 and np.abs(got[v].values - ref[v].values).max() <= 1e-12 * scale, v
    assert list(got["actuator"].values) == ["brace_x", "brace_y"]


@pytest.mark.parametrize("change,message", [
    (('command = {', 'command = "frame.u_3"\n#'), "the problem has 2 actuators (brace_x, "
     "brace_y); give a table"),
    (('brace_y = "frame', 'brace_z = "frame'), "`plant.command` names ['brace_z'], which "
     "the problem's actuators do not define (defined: ['brace_x', 'brace_y'])"),
    (('uy = "frame', 'uz = "frame'), "`plant.ground_acceleration` names ['uz']"),
    ((', brace_y', ' }\n# brace_y'), "must feed an input of each of the problem's "
     "actuators; missing: ['brace_y']"),
])
def test_bad_plant_tables_are_one_clear_error(change, message):
    p = parse_problem(text().replace(KT_Y, WHITE_Y))
    plant = system_text(p)
    assert change[0] in plant
    with pytest.raises(ProblemError, match=re.escape(message)):
        parse_problem(text().replace(KT_Y, WHITE_Y) + plant.replace(*change, 1))
