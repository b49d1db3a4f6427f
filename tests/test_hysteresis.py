"""The Bouc–Wen shear building FMU (fmus/bouc_wen_building.c) against independent routes:
the linear FMU far below yield, scipy's Radau on the same equations past yield, and the
area of a closed force–drift loop against the dissipated energy it reports."""
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.binding import Slave, unpack
from rbrc_cosim.cosim.excitation import read_record, resample
from rbrc_cosim.fmu.build import build_fmu
from rbrc_cosim.fmu.specs import bouc_wen_building_spec, shear_building_spec

K = [1253.0, 1177.0, 1304.0, 1344.0]          # Example 1's actual structure, per unit mass
C = [2.50, 2.16, 1.68, 2.22]
AMD = {"m_amd": 0.04, "k_amd": 0.04 * 160.0, "c_amd": 0.04 * 2.0}


def hysteretic_params(n, dy, alpha=0.1, k=K, c=C, **extra):
    p = {}
    for i in range(n):
        p |= {f"m_{i + 1}": 1.0, f"k_{i + 1}": k[i], f"c_{i + 1}": c[i],
              f"alpha_{i + 1}": alpha, f"dy_{i + 1}": dy, f"A_{i + 1}": 1.0,
              f"beta_{i + 1}": 0.5, f"gamma_{i + 1}": 0.5, f"n_{i + 1}": 1.0}
    return p | AMD | extra


def run(spec, params, ag, fc=None, dt=0.01, outputs=None):
    """Step the FMU over ag (held over each dt) and return its outputs at every k·dt."""
    outputs = outputs or [v.name for v in spec.outputs]
    s = Slave(unpack(build_fmu(spec), spec), "t", params)
    try:
        inp, out = s.port(["ag", "fc"]), s.port(outputs)
        rows = np.empty((len(ag), len(outputs)))
        for k in range(len(ag)):
            inp.values[:] = (ag[k], 0.0 if fc is None else fc[k])
            s.set(inp)
            s.get(out)
            rows[k] = out.values
            s.step(k * dt, dt)
        return {name: rows[:, j] for j, name in enumerate(outputs)}
    finally:
        s.free()


def drifts(r, n):
    x = np.stack([r[f"x_{i}"] for i in range(1, n + 1)], 1)
    return np.diff(np.hstack([np.zeros((len(x), 1)), x]), axis=1)


def test_far_below_yield_it_is_the_linear_building():
    rng = np.random.default_rng(0)
    ag = 0.3 * rng.standard_normal(1000)
    fc = 0.01 * rng.standard_normal(1000)
    lin = run(shear_building_spec(4, True),
              {f"m_{i}": 1.0 for i in range(1, 5)} | {f"k_{i}": K[i - 1] for i in range(1, 5)}
              | {f"c_{i}": C[i - 1] for i in range(1, 5)} | AMD, ag, fc)
    d_lin = drifts(lin, 4)
    dy = 1e4 * np.abs(d_lin).max()                     # drifts below 1e-4 of the yield drift
    bw = run(bouc_wen_building_spec(4), hysteretic_params(4, dy), ag, fc)
    d_bw = drifts(bw, 4)
    err = np.sqrt(np.mean((d_bw - d_lin) ** 2, 0)) / np.sqrt(np.mean(d_lin**2, 0))
    assert np.all(err <= 1e-3), err
    assert np.allclose(bw["stroke"], lin["stroke"], rtol=0, atol=1e-3 * np.abs(lin["stroke"]).max())


def bouc_wen_rhs(n, p, ag):
    """The same equations as the FMU, in numpy (states x, v of N floors and the AMD, z)."""
    k, c = np.array(K[:n]), np.array(C[:n])
    a, dy = p["alpha"], p["dy"]
    ka, ca, ma = AMD["k_amd"], AMD["c_amd"], AMD["m_amd"]

    def f(t, s):
        x, v, z = s[:n + 1], s[n + 1:2 * n + 2], s[2 * n + 2:]
        d = np.diff(np.concatenate([[0.0], x[:n]]))
        dd = np.diff(np.concatenate([[0.0], v[:n]]))
        shear = a * k * d + (1 - a) * k * dy * z + c * dd
        amd = ka * (x[n] - x[n - 1]) + ca * (v[n] - v[n - 1])
        force = -shear + np.concatenate([shear[1:], [0.0]])
        force[-1] += amd
        acc = np.concatenate([force, [-amd]]) / np.concatenate([np.ones(n), [ma]]) - ag
        dz = (dd - 0.5 * np.abs(dd) * z - 0.5 * dd * np.abs(z)) / dy
        return np.concatenate([v, acc, dz])
    return f


@pytest.mark.slow
def test_past_yield_under_el_centro_it_matches_radau():
    """Unscaled El Centro, yield drift 5 mm (the first storey to a ductility of 5): peak
    drifts of the first 5 s within 1e-4 of Radau at rtol 1e-10 (interval by interval, the
    input held)."""
    n, dy, dt, steps = 4, 0.005, 0.01, 500
    t, a, _ = read_record("elcentro")
    ag = resample(t, a, dt, steps)
    bw = run(bouc_wen_building_spec(n), hysteretic_params(n, dy), ag)
    d_fmu = drifts(bw, n)
    s = np.zeros(3 * n + 2)
    ref = np.empty((steps, n))
    for k in range(steps):
        x = s[:n]
        ref[k] = np.diff(np.concatenate([[0.0], x]))
        sol = solve_ivp(bouc_wen_rhs(n, {"alpha": 0.1, "dy": dy}, ag[k]), (0.0, dt), s,
                        method="Radau", rtol=1e-10, atol=1e-13)
        s = sol.y[:, -1]
    peak_ref, peak_fmu = np.abs(ref).max(0), np.abs(d_fmu).max(0)
    assert peak_ref[0] > 4 * dy and peak_ref[1] > 2 * dy     # past yield
    assert np.all(np.abs(peak_fmu - peak_ref) <= 1e-4 * peak_ref), (peak_fmu, peak_ref)


def test_closed_loop_area_is_the_dissipated_energy():
    """One storey under a slow sinusoidal ground motion, well past yield: over one period
    of the steady cycle the area of the f–drift loop equals the increase of the dissipated
    energy the FMU reports."""
    dt, T = 0.001, 2.0                                 # 1 ms steps, a 0.5 Hz cycle
    t = np.arange(int(4 * T / dt)) * dt
    ag = 3.0 * np.sin(2 * np.pi * t / T)
    p = hysteretic_params(1, 0.002, k=[400.0], c=[0.05])
    r = run(bouc_wen_building_spec(1), p, ag, dt=dt,
            outputs=["x_1", "f_1", "energy_1", "zeta_1"])
    i0, i1 = int(2 * T / dt), int(3 * T / dt)         # the third cycle
    d, f = r["x_1"][i0:i1 + 1], r["f_1"][i0:i1 + 1]
    assert np.abs(d).max() > 5 * 0.002                  # well past yield
    area = np.trapezoid(f, d)
    gained = r["energy_1"][i1] - r["energy_1"][i0]
    assert area > 0 and gained == pytest.approx(area, rel=2e-3)


def test_hysteretic_problem_records_ductility_residual_drift_and_energy():
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey-hysteretic")
    assert "ASSUMED" in p.structure.hysteresis.source
    ds = simulate(p, Controller.of(p, "C3"), "elcentro", structure="actual", duration=8.0)
    assert json_names(ds) == {"BoucWenBuildingAMD_N4", "LinearStateSpace_1x1x1"}
    for c in ds["case"].values:
        drift = np.stack([ds[f"drift_{i}"].sel(case=c).values for i in range(1, 5)], 1)
        np.testing.assert_allclose(ds["ductility"].sel(case=c).values,
                                   np.abs(drift).max(0) / 0.01, rtol=1e-12)
        np.testing.assert_allclose(ds["end_drift"].sel(case=c).values, drift[-1],
                                   rtol=1e-12)
        e = ds["hysteretic_energy"].sel(case=c).values
        assert np.all(np.diff(e[:, 0]) > -1e-9)            # dissipation never goes back
    assert float(ds["ductility"].sel(case="uncontrolled", storey=1)) > 2   # it yields


def json_names(ds):
    import json
    return set(json.loads(ds.attrs["fmu_sha256"]))


@pytest.mark.parametrize("table,words", [
    ("yield_drift = 0.01\nalpha = 2.0\n", ["hysteresis.alpha", "between 0 and 1"]),
    ("yield_drift = [0.01, 0.02]\n", ["hysteresis.yield_drift", "2 entries"]),
    ("yield_drift = 0.0\n", ["yield_drift", "> 0"]),
    ("yield_drift = \"dy_missing\"\n", ["dy_missing", "does not define"]),
])
def test_bad_hysteresis_tables(tmp_path, table, words):
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    from rbrc_cosim.model.loading import builtin_text
    text = builtin_text("four-storey")
    i = text.index("\n", text.index("damping_per_mass = ")) + 1
    path = tmp_path / "bad.toml"
    path.write_text(text[:i] + "[structure.hysteresis]\n" + table + text[i:])
    r = CliRunner().invoke(cli, ["simulate", str(path), "-c", "C3", "-e", "white",
                                 "--duration", "1", "--out", str(tmp_path / "r.nc")])
    assert r.exit_code == 2 and all(w in r.output for w in words), r.output


def test_a_design_of_the_base_problem_applies_to_its_hysteretic_variant(tmp_path):
    """four-storey-hysteretic has four-storey's design model: a four-storey design record
    is read for it (and a record of another problem is still refused)."""
    from rbrc_cosim import load_problem
    from rbrc_cosim.designer.record import read_controller
    from rbrc_cosim.errors import ProblemError
    out = tmp_path / "c2.nc"
    r = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    ctl = read_controller(out, load_problem("four-storey-hysteretic"))
    assert ctl.name == "C2" and ctl.gains.size == 1
    with pytest.raises(ProblemError, match="is for problem 'four-storey'"):
        read_controller(out, load_problem("amd-benchmark"))


def test_the_residual_drift_is_the_permanent_set_after_the_motion_decays():
    """The residual drift is the mean drift over the last 2 s of a free-vibration tail
    run after the record (its length in the record's attributes): the same number as the
    drift of a run whose record is the first one followed by that much stillness, and
    there the building no longer sways (its drift varies by < 2 % of its peak over
    those 2 s), while the drift at the record's end, mid-swing, is another number."""
    from dataclasses import replace

    from rbrc_cosim.cosim.excitation import ground_motion
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey-hysteretic")
    ctl = Controller.of(p, "C3")
    ds = simulate(p, ctl, "elcentro", structure="actual", duration=8.0, amplitude=0.5)
    tail = ds["residual_drift"].attrs["free_vibration_tail_s"]
    assert 5.0 <= tail <= 120.0
    gm = ground_motion(p, parameter_values(p, "actual"), "elcentro", 800,
                       np.random.default_rng(0), 0.5)
    still = replace(gm, values=np.concatenate([gm.values, np.zeros(int(round(tail / 0.01)))]))
    long = simulate(p, ctl, still, structure="actual")
    for c in ("uncontrolled", "controlled"):
        d1 = long["drift_1"].sel(case=c).values
        quiet = d1[-200:]
        got = float(ds["residual_drift"].sel(case=c, storey=1))
        assert got == pytest.approx(quiet.mean(), rel=1e-9, abs=1e-12)
        assert np.ptp(quiet) < 0.02 * np.abs(d1).max()
        end = float(ds["end_drift"].sel(case=c, storey=1))
        print(f"{c}: drift_1 at the record's end {end * 1e3:+.3f} mm, permanent set "
              f"{got * 1e3:+.3f} mm after {tail:g} s of free vibration")
