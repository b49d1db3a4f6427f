"""The reconstructed AMD benchmark problem (groundwork for Example 2, issue 5)."""
import numpy as np
import pytest

from rbrc_cosim import load_problem
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.optimiser import robust_model
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import modal_properties, structure_mck
from rbrc_cosim.reliability.discrete import Layout


@pytest.fixture(scope="module")
def bench():
    return load_problem("amd-benchmark")


def test_frame_with_the_amd_locked_has_the_published_modes(bench):
    M, C, K, _ = structure_mck(bench, parameter_values(bench), with_amd=False)
    M = M.copy()
    M[2, 2] += bench.amd.mass_ratio * np.trace(M)     # the AMD's mass locked onto floor 3
    f, zeta = modal_properties(M, C, K)
    np.testing.assert_allclose(f, [5.81, 17.68, 28.53], rtol=0.005)
    np.testing.assert_allclose(zeta, [0.0033, 0.0023, 0.0030], rtol=0.005)


def test_evaluation_model_runs_with_delay_quantisation_saturation_and_anti_aliasing(bench):
    """May & Beck's published gains and ω_c (their units, not ours) in the co-simulation:
    the loop runs at 1 ms with the 0.2 ms delay, the D/A and A/D converters, saturation and
    the anti-aliasing stage, and its commands respect the converter's grid and limit."""
    c = bench.controller_config("MB")
    p = bench.with_values(c.paper_parameters)
    ds = simulate(p, Controller.of(p, "MB", c.paper_gains),
                  "kanai-tajimi", duration=2.0, structure="nominal",
                  seed=1, cases=("controlled",))
    u = ds["command"].sel(case="controlled").values
    assert int(ds["diverged"].sel(case="controlled")) == 0
    assert np.abs(u).max() <= 3.0
    lsb = 6.0 / 2**12
    np.testing.assert_allclose(u / lsb, np.round(u / lsb), atol=1e-9)
    ag = ds["ground_acceleration"].values[200:]
    assert 0.05 * 9.81 < np.std(ag) < 0.2 * 9.81           # σ(ẍ_g) ≈ 0.12 g by eq. (31)


@pytest.fixture(scope="module")
def designs(bench):
    """C1; C2 at the paper's filter cut-off ω_c (its gains optimised; the outer search over
    ω_c is test_design.py's, and costs 40 s here); C0 and C1_G0 (G_0 free: current
    accelerations only, and current and past; the delay ignored)."""
    from rbrc_cosim.designer.optimiser import optimise_gains
    c2 = bench.with_values(bench.controller_config("C2").paper_parameters)
    return {"C1": (bench, optimise_gains(bench, "C1", starts=2)),
            "C2": (c2, optimise_gains(c2, "C2", starts=2)),
            "C0": (bench, optimise_gains(bench, "C0", starts=2)),
            "C1_G0": (bench, optimise_gains(bench, "C1_G0", starts=2))}


def test_design_model_modes_match_the_evaluation_model(bench):
    """The design model (designer's A: frame, AMD, actuator) against the evaluation model
    assembled independently from what the FMUs are given: the structure's state space
    (the LinearStateSpace FMU's matrices) closed with eq. (6)-(7) through the stroke
    velocity. The two share their frame modes. With the AMD on its assumed attachment
    (2 Hz, 30 %) rather than locked, those modes sit 0.3-1.7 % above the published ones
    (which the frame has with the AMD locked, test above) and the first is damped 0.8 %:
    the attachment's damper works on the roof."""
    from rbrc_cosim.model.builtin_plant import structure_state_space
    from tests.plant_parts import builtin_parts
    from rbrc_cosim.model.plant import build_plant
    th = parameter_values(bench)
    M, C, K, Tc = structure_mck(bench, th, with_amd=True)
    As, Bs, Cs, Ds, names = structure_state_space(M, C, K, Tc, 3)
    act = builtin_parts(bench, th, "controlled").actuator_params
    beta, V, ka, area = act["beta"], act["V"], act["k_a"], act["A"]
    Af, Bf = -2 * beta * ka / V, -2 * beta * area**2 / V
    sv = Cs[names.index("stroke_velocity")]
    A_eval = np.block([[As, Bs[:, 1:2]], [Bf * sv[None, :], np.array([[Af]])]])

    def frame_modes(A):
        lam = np.linalg.eigvals(A)
        f = np.abs(lam[np.imag(lam) > 1.0]) / (2 * np.pi)
        return np.sort(f)

    published = np.array([5.81, 17.68, 28.53])
    f_eval = frame_modes(A_eval)
    f_design = frame_modes(build_plant(bench, th).A)
    nearest = lambda f: np.array([f[np.argmin(np.abs(f - p))] for p in published])  # noqa: E731
    print("frame modes with the AMD free, Hz:", np.round(nearest(f_eval), 3))
    np.testing.assert_allclose(nearest(f_design), nearest(f_eval), rtol=1e-9)
    np.testing.assert_allclose(nearest(f_eval), published, rtol=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["C1", "C2"])
def test_delayed_lag_designs_are_stable_and_improve_J1_to_J5(designs, name):
    """C1 and C2 on the evaluation model (delay, converters, saturation, anti-aliasing).
    Stable, and the RMS drifts, accelerations, actuator velocity and acceleration below the
    uncontrolled structure's (J1, J2, J4, J5 < 1). 60 s of Kanai–Tajimi excitation (the
    benchmark's 300 s run in `rbrc benchmark`): the ratios' standard errors are then about
    0.1 at most (each is printed), against margins of 0.26 and more. J3, the AMD's RMS
    stroke over the uncontrolled roof's RMS displacement, is 1.0 within its sampling error
    in this reconstruction (1.01 ± 0.08 at 300 s, 1.015 at 3000 s; the paper: 0.37 and
    0.74): reported, not asserted below 1; the stroke stays far inside the 9 cm
    threshold."""
    from rbrc_cosim.analysis.benchmark import criteria
    p, d = designs[name]
    J = criteria(p, d.controller, seed=2, duration=60.0)
    print(name, d.design_values, {k: round(J[k], 3) for k in J if k.startswith("J")},
          "s.e.", {k: round(v, 3) for k, v in J["standard_errors"].items()})
    assert J["stable"] and not any(J["diverged"].values()) and J["spectral_radius"] < 1
    assert J["command_at_limit"] == 0
    assert all(J[f"J{i}"] < 1.0 for i in (1, 2, 4, 5)), J
    assert J["J1"] < 0.5
    cond = robust_model(p, Layout.of(p, name)).cond
    ev = cond.evaluate(cond.family.nominal_theta(), d.gains)
    stroke = [q.name for q in p.quantities].index("stroke")
    assert 4 * ev.sigma[stroke] < p.quantities[stroke].threshold


def with_attachment(problem, hz, zeta=0.3):
    """The problem with the AMD on a spring and damper to the roof of `hz`, `zeta`."""
    w = 2 * np.pi * hz
    amd = problem.amd.model_copy(update={"stiffness_per_mass": w**2,
                                         "damping_per_mass": 2 * zeta * w})
    return problem.model_copy(update={"amd": amd})


@pytest.mark.slow
def test_J3_hinges_on_the_assumed_amd_attachment(bench):
    """The README's explanation of J3 >= 1, checked: C1 redesigned on a stiffer AMD
    attachment (6 Hz instead of the assumed 2 Hz, both 30 %), design model, stationary
    criteria. The stroke's low-frequency part goes, so J3 falls by a third and meets J4
    (J3 ≈ J4, as in every column of the paper's Table V), while J1, J2 and J5 move by a
    few per cent. Had the stroke come from something else (sensor noise, the
    normalisation), J3 would not follow the attachment."""
    from rbrc_cosim.analysis.benchmark import stationary_criteria
    from rbrc_cosim.designer.optimiser import optimise_gains
    J = {}
    for hz in (2.0, 6.0):
        p = with_attachment(bench, hz)
        J[hz] = stationary_criteria(p, optimise_gains(p, "C1", starts=2).controller)
        print(f"{hz} Hz:", {k: round(v, 3) for k, v in J[hz].items()})
    assert J[2.0]["J3"] > 0.9 and J[6.0]["J3"] < 0.75 * J[2.0]["J3"]
    assert abs(J[6.0]["J3"] / J[6.0]["J4"] - 1) < 0.1 < J[2.0]["J3"] / J[2.0]["J4"] - 1
    for k in ("J1", "J2", "J5"):
        assert abs(J[6.0][k] / J[2.0][k] - 1) < 0.08, k


@pytest.mark.slow
def test_delay_claim_current_acceleration_feedback_is_reported(designs):
    """The paper (§4.2, after May & Beck): feeding back current accelerations while ignoring
    the delay loses stability. Two G_0-free designs, made on the delay-free design model,
    co-simulated with the evaluation model's 0.2 ms delay and judged by the linear loop's
    spectral radius (delayed_loop.py; its growth rate is checked against the
    co-simulation in test_delayed_loop.py):
    - C0, current accelerations only (as May & Beck): stays stable here; its gains are
      small (P(F|Θ) about 0.07, against C1's 2e-5);
    - C1_G0, current and past accelerations (C1 with G_0 free): as good as C1 on the design
      model, but with the delay its loop grows at about 33 Hz, and in co-simulation the
      command cycles at the ±3 V limit instead of diverging.
    The delayed-lag designs C1 and C2 stay stable (test above), C1 with a thin margin: it
    would lose stability at a delay of one step, which it would survive without the
    evaluation model's sensor stages."""
    from rbrc_cosim.analysis.benchmark import criteria
    from rbrc_cosim.analysis.loop_stability import loop_stability
    report = {}
    for name in ("C0", "C1_G0"):
        p, d = designs[name]
        assert np.any(d.gains[:3] != 0) and d.layout.lags[0] == 0
        J = criteria(p, Controller.of(p, name, d.gains), duration=10.0, seed=2)
        report[name] = J
        print(f"{name} (P = {d.pf:.3g}) with the 0.2 ms delay:",
              "stable" if J["stable"] else f"UNSTABLE at {J['unstable_frequency']:.1f} Hz",
              f"spectral radius {J['spectral_radius']:.6f}, command at its limit "
              f"{100 * J['command_at_limit']:.0f} % of the time")
    assert report["C0"]["stable"] and report["C0"]["command_at_limit"] == 0
    assert not report["C1_G0"]["stable"] and not any(report["C1_G0"]["diverged"].values())
    assert 30 < report["C1_G0"]["unstable_frequency"] < 35
    assert report["C1_G0"]["command_at_limit"] > 0.05
    p, d = designs["C1_G0"]
    assert loop_stability(p, Controller.of(p, "C1_G0", d.gains), delay=0.0).stable
    assert designs["C1_G0"][1].pf < 1.5 * designs["C1"][1].pf
    # C1's margin: G_0 = 0 absorbs a delay under Δt on the design model, but the
    # accelerometers and the anti-aliasing filter lag the readings by about 1.9 ms more
    p, d = designs["C1"]
    assert loop_stability(p, Controller.of(p, "C1", d.gains)).stable
    assert not loop_stability(p, Controller.of(p, "C1", d.gains), delay=1.0).stable
    assert loop_stability(p, Controller.of(p, "C1", d.gains), delay=1.0, stages=False).stable


@pytest.mark.slow
def test_robust_pf_over_excitation_parameters_asymptotic_against_monte_carlo(designs):
    """P(F|Θ) over the Kanai–Tajimi parameters for the C1 design: the asymptotic formula
    within 10 % of importance sampling (Monte Carlo around the design point, c.o.v. about
    1 %) and of a quadrature on a grid in u, and within the resolution of direct Monte
    Carlo over the prior (10 000 draws: P ≈ 2e-5 is a tail event, the c.o.v. is about
    14 %)."""
    from rbrc_cosim.reliability.robust import importance_sampling, monte_carlo
    p, d = designs["C1"]
    rm = robust_model(p, Layout.of(p, "C1"))
    lap = rm.laplace(d.gains)
    isr = importance_sampling(rm, d.gains, 1000, np.random.default_rng(2), lap)
    mc = monte_carlo(rm, d.gains, 10000, np.random.default_rng(4))
    quad = grid_quadrature(rm, d.gains)
    print(f"asymptotic {lap.pf:.4g} ({len(lap.design_points)} term(s)); importance sampling "
          f"{isr.pf:.4g} (c.o.v. {isr.cov:.2g}); Monte Carlo {mc.pf:.4g} (c.o.v. "
          f"{mc.cov:.2g}); quadrature {quad:.4g}")
    assert isr.cov < 0.02 and mc.cov < 0.2
    assert abs(lap.pf / isr.pf - 1) < 0.10
    assert abs(lap.pf / quad - 1) < 0.10
    assert abs(lap.pf - mc.pf) < max(0.10 * mc.pf, 2 * mc.cov * mc.pf)


def grid_quadrature(rm, gains, half_width=6.0, n=61):
    """∫ P(F|θ(u)) φ(u) du over two standard coordinates by the trapezoidal rule."""
    grid = np.linspace(-half_width, half_width, n)
    logp = np.array([[rm.cond.evaluate(rm.theta(np.array([a, b])), gains).log_pf
                      for b in grid] for a in grid])
    ua, ub = np.meshgrid(grid, grid, indexing="ij")
    return float(np.sum(np.exp(logp - 0.5 * (ua**2 + ub**2)))
                 * (grid[1] - grid[0])**2 / (2 * np.pi))


@pytest.fixture(scope="module")
def locked(bench):
    """The reconstruction with the hydraulic actuator's velocity term 1000 times the
    documented one (area 1e-4 m², the file's value until 2026-12-12): the oil column all
    but locks the AMD to the roof, and under these gains (designed on it) the drift and the
    actuator stroke fail in different regions of (ω_g, ζ_g): an integrand with two peaks."""
    act = bench.actuator.model_copy(update={"area": 1.0e-4, "k_q": 1.5708e-6})
    gains = np.array([-0.2584, -0.4924, -0.6553, -0.2607, -0.4944, -0.6762])
    return bench.model_copy(update={"actuator": act}), gains


def test_asymptotic_formula_with_a_term_per_failure_mode_on_a_two_peaked_integrand(locked):
    """Where the stroke peaks apart from the drift, the expansion has a term for each and
    agrees with importance sampling and the quadrature within 3 %; the single expansion
    of eq. (28) as printed, about the highest peak only, is more than 10 % low."""
    from rbrc_cosim.reliability.robust import importance_sampling
    p, g = locked
    rm = robust_model(p, Layout.of(p, "C1"))
    lap = rm.laplace(g)
    single = robust_model(p, Layout.of(p, "C1"), by_mode=False).laplace(g)
    isr = importance_sampling(rm, g, 1000, np.random.default_rng(2), lap)
    quad = grid_quadrature(rm, g)
    names = [[p.quantities[q].name for q in dp.modes] for dp in lap.design_points]
    print(f"asymptotic {lap.pf:.4g} (terms {np.round(lap.contributions, 7).tolist()}, "
          f"modes {names}); single expansion {single.pf:.4g}; importance sampling "
          f"{isr.pf:.4g} (c.o.v. {isr.cov:.2g}); quadrature {quad:.4g}")
    stroke = [q.name for q in p.quantities].index("stroke")
    assert any(dp.modes == (stroke,) for dp in lap.design_points)
    assert abs(lap.pf / quad - 1) < 0.03 and abs(isr.pf / quad - 1) < 0.03
    assert single.pf < 0.9 * quad


def test_asymptotic_gain_gradient_with_two_terms_against_finite_differences(locked):
    """The gradient of the two-term formula that the designer follows, against central
    differences of the formula itself."""
    p, g = locked
    rm = robust_model(p, Layout.of(p, "C1"))
    g = g * np.resize([1.05, 0.95], len(g))       # off the optimum, where it is zero
    r = rm.laplace_gradient(g)
    assert len(r.design_points) == 2
    h = 1e-5
    fd = [(rm.laplace(g + h * e).log_pf - rm.laplace(g - h * e).log_pf) / (2 * h)
          for e in np.eye(len(g))]
    np.testing.assert_allclose(r.grad_gains, fd, rtol=3e-3, atol=1e-3 * np.abs(fd).max())


def test_jackknife_standard_errors_match_the_spread_over_records():
    """J1–J5's standard errors (delete-one-segment jackknife) against the actual spread of
    the ratios over 400 independent records of correlated (AR(1), correlation time 20
    samples) responses: an i.i.d. formula would understate it about 4.5×."""
    from scipy.signal import lfilter

    from rbrc_cosim.analysis.benchmark import _ratios, jackknife_se, rms
    rng = np.random.default_rng(0)
    n, rho = 2000, np.exp(-1 / 20)

    def ar1(shape):           # stationary from the first sample
        e = rng.standard_normal(shape + (n,))
        e[..., 0] /= np.sqrt(1 - rho**2)
        return lfilter([np.sqrt(1 - rho**2)], [1, -rho], e, axis=-1)

    scales = np.array([3.0, 1.0, 0.5])[:, None]
    J, se = [], []
    for _ in range(400):
        con = {"drift": scales * ar1((3,)), "acc": scales * ar1((3,)), "stroke": ar1(()),
               "stroke_velocity": ar1(()), "actuator_acc": ar1(())}
        unc = {"drift": 2 * scales * ar1((3,)), "acc": 2 * scales * ar1((3,)),
               "x_top": ar1(()), "v_top": 3 * ar1(()), "a_top": 2 * ar1(())}
        J.append(_ratios(con, unc, rms))
        se.append(jackknife_se(con, unc))
    spread, mean_se = np.std(J, axis=0), np.sqrt(np.mean(np.square(se), axis=0))
    print("spread of J1-J5 over records", np.round(spread, 4), "jackknife s.e.",
          np.round(mean_se, 4))
    np.testing.assert_allclose(mean_se, spread, rtol=0.15)


@pytest.mark.slow
def test_J1_to_J5_by_cosimulation_against_the_stationary_covariance(designs):
    """The co-simulated criteria against an independent route: with the evaluation model's
    extra effects switched off (no sensor dynamics, anti-aliasing, delay, converters or
    saturation) the co-simulation plays the design model, so its 300 s J1–J5 estimate the
    design model's stationary ratios (eq. 20, controlled and uncontrolled): within three
    jackknife standard errors. A wrong normalisation (another floor, displacement for
    velocity) would be off by far more."""
    from rbrc_cosim.analysis.benchmark import criteria, stationary_criteria
    p, d = designs["C1"]
    ideal = p.cosim.model_copy(update=dict(
        delay=0.0, command_limit=None, command_bits=None, command_range=None,
        measurement_bits=None, measurement_range=None, anti_aliasing=None, accelerometer=None))
    q = p.model_copy(update={"cosim": ideal})
    J = criteria(q, Controller.of(q, "C1", d.gains), seed=0)
    S = stationary_criteria(q, Controller.of(q, "C1", d.gains))
    for k in S:
        print(k, f"co-simulated {J[k]:.4f} ± {J['standard_errors'][k]:.4f}, "
              f"stationary {S[k]:.4f}")
        assert abs(J[k] - S[k]) < 3 * J["standard_errors"][k]
        assert J["standard_errors"][k] < 0.1 * S[k]
