"""The co-simulation against an independent exact discretisation in numpy, and its records."""
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.run import run_plant, simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.io.records import open_dataset, save_dataset
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.model.loading import builtin_text, parse_problem
from rbrc_cosim.reliability.discrete import Layout, zoh

from .conftest import models, paper_gains

HYDRAULIC = """
[actuator]
kind = "hydraulic"
bulk_modulus = 2.0
k_a = 50.0
k_q = 500.0
volume = 1.0
area = 0.1
"""


def hydraulic_problem():
    text = builtin_text("four-storey")
    start, end = text.index("[actuator]"), text.index("[excitation]")
    return parse_problem(text[:start] + HYDRAULIC + "\n" + text[end:], "four-storey-hydraulic")


FILTERED_SENSOR = """
[[sensors]]
name = "a_4"
kind = "acceleration"
floor = 4
noise_std = 1.0e-3
cutoff = 62.83

[controllers.CA]
sensors = ["a_4"]
lags = [1]
paper_gains = [-0.05]
"""


def filtered_problem():
    """Hydraulic actuator and a low-pass filtered roof accelerometer (eq. 4, H_i)."""
    text = builtin_text("four-storey")
    start, end = text.index("[actuator]"), text.index("[excitation]")
    text = text[:start] + HYDRAULIC + "\n" + text[end:] + FILTERED_SENSOR
    return parse_problem(text, "four-storey-filtered")


def with_cosim(problem, **kw):
    return problem.model_copy(update={"cosim": problem.cosim.model_copy(update=kw)})


def numpy_closed_loop(problem, theta, with_amd, gains, layout, ag, noise, delay=0.0):
    """Exact ZOH of the monolithic plant (designer's model), the same controller and delay."""
    plant = build_plant(problem, theta, with_amd=with_amd)
    s0 = math.sqrt(problem.excitation.S0)
    d_whole = int(math.floor(delay + 1e-12))
    frac = delay - d_whole
    segs = [(frac, 1), (1 - frac, 0)] if frac > 1e-12 else [(1.0, 0)]
    discs = [(zoh(plant, f * problem.dt), lag) for f, lag in segs]
    G = layout.gain_matrices(gains)[:, 0, :] if layout.n_free else np.zeros((1, 0))
    L0 = (np.vstack([plant.rows[s][0] for s in layout.sensors]) if layout.n_free
          else np.zeros((0, plant.n)))
    zn = (np.stack([noise[s] for s in layout.sensors], 1) if layout.n_free
          else np.zeros((len(ag), 0)))
    v = np.zeros(plant.n)
    hist = [np.zeros(L0.shape[0])] * G.shape[0]
    applied = [0.0] * (d_whole + 2)
    drifts = [plant.rows[q.name][0][0] for q in problem.quantities if q.kind == "drift"]
    out = []
    for k in range(len(ag)):
        out.append([P @ v for P in drifts])
        z = L0 @ v + zn[k]
        hist = [z] + hist[:-1]
        u = float(sum(G[p] @ hist[p] for p in range(G.shape[0])))
        applied = [u] + applied[:-1]
        for d, lag in discs:
            v = d.Ad @ v + d.Bd[:, 0] / s0 * ag[k] + d.Bcd[:, 0] * applied[d_whole + lag]
    return np.array(out)


def rel_rms(a, b):
    return np.sqrt(np.mean((a - b) ** 2, 0)) / np.sqrt(np.mean(b**2, 0))


@pytest.mark.parametrize("case,problem_kind,delay", [
    ("uncontrolled", "ideal", 0.0), ("controlled", "ideal", 0.0),
    ("controlled", "ideal", 1.3), ("controlled", "hydraulic", 0.0),
    ("controlled", "filtered", 0.0)])
def test_fmus_against_exact_discretisation(four_storey, case, problem_kind, delay):
    problem = {"ideal": four_storey, "hydraulic": hydraulic_problem(),
               "filtered": filtered_problem()}[problem_kind]
    problem = with_cosim(problem, delay=delay)
    controller = "CA" if problem_kind == "filtered" else ("C3" if delay == 0 else "C4")
    theta = parameter_values(problem, "actual")
    layout = Layout.of(problem, controller)
    gains = paper_gains(problem, controller)
    rng = np.random.default_rng(5)
    K = 3000
    ag = rng.standard_normal(K) * math.sqrt(2 * math.pi * 0.01 / problem.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(K) for s in problem.sensors}
    ctl = Controller(controller, layout, gains) if case == "controlled" else None
    run, plan = run_plant(problem, theta, case, ctl, ag, noise)
    x = np.column_stack([run.values[e] for e in plan.floors])
    fmu_drifts = np.column_stack([x[:, 0], np.diff(x, axis=1)])
    ref = numpy_closed_loop(problem, theta, case != "uncontrolled",
                            gains if case == "controlled" else np.zeros(0),
                            layout if case == "controlled" else Layout((), ()), ag, noise, delay)
    err = rel_rms(fmu_drifts, ref)
    assert np.all(err <= 1e-3), err
    if problem_kind == "ideal":
        assert np.all(err < 1e-9)           # both exact: only rounding differs


def test_accelerometer_stage_equals_the_design_models_sensor_filter():
    """[cosim] accelerometer (the sensor's own 2nd-order dynamics, co-simulation only)
    with ζ_a = 1/√2 is the low-pass H_i of eq. (4): a co-simulation with it on an
    unfiltered roof accelerometer matches the exact monolithic ZOH of the design model
    whose sensor carries H_i at the same ω."""
    ref_problem = filtered_problem()
    text = builtin_text("four-storey")
    start, end = text.index("[actuator]"), text.index("[excitation]")
    text = (text[:start] + HYDRAULIC + "\n" + text[end:]
            + FILTERED_SENSOR.replace("cutoff = 62.83\n", ""))
    problem = parse_problem(text, "four-storey-accelerometer")
    problem = with_cosim(problem, accelerometer=62.83, accelerometer_damping=1 / math.sqrt(2))
    assert problem.sensor("a_4").cutoff is None
    theta = parameter_values(problem, "actual")
    layout = Layout.of(problem, "CA")
    gains = paper_gains(problem, "CA")
    rng = np.random.default_rng(6)
    K = 3000
    ag = rng.standard_normal(K) * math.sqrt(2 * math.pi * 0.01 / problem.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(K) for s in problem.sensors}
    run, plan = run_plant(problem, theta, "controlled", Controller("CA", layout, gains), ag,
                          noise)
    x = np.column_stack([run.values[e] for e in plan.floors])
    drifts = np.column_stack([x[:, 0], np.diff(x, axis=1)])
    ref = numpy_closed_loop(ref_problem, theta, True, gains, layout, ag, noise)
    err = rel_rms(drifts, ref)
    assert np.all(err <= 1e-3), err
    assert plan.sensors["a_4"].startswith("filter-a_4-")     # read through its stage


def test_long_white_noise_sigma_matches_lyapunov(four_storey):
    """2000 s of design excitation on the actual structure: sample σ of the drifts within 5 %
    of the designer's Lyapunov σ for the same gains and θ."""
    gains = paper_gains(four_storey, "C3")
    ds = simulate(four_storey, Controller.of(four_storey, "C3", gains),
                  "white", duration=2000.0, seed=11,
                  cases=("controlled",))
    cond, _ = models(four_storey, "C3")
    ev = cond.evaluate(cond.family.actual_theta(), gains)
    for i in range(4):
        x = ds[f"drift_{i + 1}"].sel(case="controlled").values[1000:]
        assert np.std(x) == pytest.approx(ev.sigma[i], rel=0.05)


@pytest.fixture(scope="module")
def run_ds(four_storey):
    return simulate(four_storey, Controller.of(four_storey, "C3", paper_gains(four_storey, "C3")),
                    "white", seed=3)


def test_same_seed_same_run_bit_for_bit(four_storey, run_ds):
    again = simulate(four_storey, Controller.of(four_storey, "C3", paper_gains(four_storey, "C3")),
                     "white", seed=3)
    for k in run_ds.data_vars:
        np.testing.assert_array_equal(run_ds[k].values, again[k].values)
    other = simulate(four_storey, Controller.of(four_storey, "C3", paper_gains(four_storey, "C3")),
                     "white", seed=4)
    assert not np.array_equal(other["drift_1"].values, run_ds["drift_1"].values)


def test_run_record_layout_and_round_trip(tmp_path, run_ds):
    assert list(run_ds["case"].values) == ["uncontrolled", "passive", "controlled"]
    for k in ("ground_acceleration", "command", "control_force", "measurement",
              "drift_1", "drift_4", "stroke", "fcn"):
        assert k in run_ds and "units" in run_ds[k].attrs
    assert np.isnan(run_ds["stroke"].sel(case="uncontrolled")).all()
    assert (run_ds["command"].sel(case="passive") == 0).all()
    np.testing.assert_allclose(run_ds["fcn"].sel(case="controlled"),
                               run_ds["control_force"].sel(case="controlled") / 0.04)
    attrs = run_ds.attrs
    assert json.loads(attrs["gains"]) == [134.58, -26.63, -20.98]
    assert json.loads(attrs["parameter_values"])["k_2"] == 1177.0
    assert set(json.loads(attrs["fmu_sha256"])) >= {"ShearBuildingAMD_N4", "ShearBuilding_N4"}
    assert attrs["seed"] == 3 and "rbrc_cosim_version" in attrs
    path = save_dataset(run_ds, tmp_path / "run.nc")
    xr.testing.assert_identical(open_dataset(path), run_ds)


def test_noise_is_in_the_measurement_not_in_the_truth(run_ds):
    z = run_ds["measurement"].sel(case="controlled", sensor="x_4").values
    x = run_ds["floor_displacement"].sel(case="controlled", floor=4).values
    assert np.std(z - x) == pytest.approx(1e-4, rel=0.05)


def test_saturation_and_quantisation(four_storey):
    p = with_cosim(four_storey, command_limit=0.5, command_bits=8, command_range=1.0)
    ds = simulate(p, Controller.of(p, "C3", paper_gains(p, "C3")),
                  "white", seed=2, cases=("controlled",))
    u = ds["command"].sel(case="controlled").values
    assert np.abs(u).max() <= 0.5 + 1e-12
    lsb = 2.0 / 256
    np.testing.assert_allclose(u / lsb, np.round(u / lsb), atol=1e-9)
    assert (np.abs(u) == 0.5).any()


def test_rrd_holds_the_values_and_a_blueprint(tmp_path, run_ds, four_storey):
    import rerun as rr

    from rbrc_cosim.io.view import write_rrd
    path = write_rrd(tmp_path / "run.rrd", run_ds, [q.name for q in four_storey.quantities])
    reader = rr.chunk.RrdReader(str(path))
    assert reader.blueprints(), "no blueprint in the recording"
    got = {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            vals = np.concatenate([np.asarray(v).ravel() for v in
                                   batch.column("Scalars:scalars").to_pylist()])
            got.setdefault(str(chunk.entity_path), []).append(vals)
    x = np.concatenate(got["/drift_1/controlled"])
    np.testing.assert_allclose(np.sort(x), np.sort(run_ds["drift_1"].sel(case="controlled").values))
    assert "/drift_1/uncontrolled" in got and "/ground_acceleration" in got


def test_viewer_screenshot_headless(tmp_path, run_ds, four_storey):
    """The real viewer, headless on Mesa's software Vulkan driver, renders the recording
    with its blueprint; skipped where the driver is missing."""
    import glob
    import struct
    if not glob.glob("/usr/share/vulkan/icd.d/lvp_icd*.json"):
        pytest.skip("Mesa's software Vulkan driver (lavapipe) is not installed here; "
                    "apt install mesa-vulkan-drivers libvulkan1 to run the screenshot test")
    import rerun.experimental as rx

    from rbrc_cosim.io.view import viewer_executable, write_rrd
    rrd = write_rrd(tmp_path / "run.rrd", run_ds, [q.name for q in four_storey.quantities])
    viewer = rx.ViewerClient.spawn(headless=True, port=9931, hide_welcome_screen=True,
                                   executable_path=viewer_executable())
    try:
        viewer.open(str(rrd))
        import time
        time.sleep(2.0)
        viewer.set_time("time", duration=20.0)
        time.sleep(1.0)
        png = tmp_path / "shot.png"
        viewer.save_screenshot(str(png))
    finally:
        viewer.quit()
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (1920, 1080)
    assert len(data) > 100_000, "the screenshot is nearly blank"


def cli_run(*args):
    r = CliRunner().invoke(cli, list(args))
    return r.exit_code, r.output


@pytest.mark.parametrize("make,words", [
    (lambda d: (d / "bad.fmu").write_bytes(b"PK\x03\x04 not really a zip") or d / "bad.fmu",
     ["not", "FMU"]),
    (lambda d: None, ["does not match", "missing variables"]),
])
def test_bad_fmus(tmp_path, make, words):
    from rbrc_cosim.fmu.build import build_fmu
    from rbrc_cosim.fmu.specs import hydraulic_actuator_spec
    fmu = make(tmp_path) or build_fmu(hydraulic_actuator_spec())
    code, out = cli_run("simulate", "four-storey", "-c", "C3", "-e", "white",
                        "--structure-fmu", str(fmu), "--out", str(tmp_path / "r.nc"))
    assert code == 2, out
    for w in words:
        assert w in out


def test_nan_in_ground_motion_and_unknown_excitation(tmp_path):
    bad = tmp_path / "quake.csv"
    bad.write_text("# test\ntime_s,accel_m_s2\n0.0,0.0\n0.02,nan\n0.04,0.1\n")
    code, out = cli_run("simulate", "four-storey", "-c", "C3", "-e", str(bad),
                        "--out", str(tmp_path / "r.nc"))
    assert code == 2 and "non-finite" in out and "quake.csv" in out
    code, out = cli_run("simulate", "four-storey", "-c", "C3", "-e", "kobe",
                        "--out", str(tmp_path / "r.nc"))
    assert code == 2 and "unknown excitation 'kobe'" in out and "elcentro" in out


def test_diverging_run_is_saved_and_flagged(tmp_path):
    out = tmp_path / "div.nc"
    code, text = cli_run("simulate", "four-storey", "-c", "C2", "--gains", "20000", "-e",
                         "white", "--out", str(out))
    assert code == 2 and "diverged" in text
    ds = open_dataset(out)
    assert ds.attrs["diverged"] == 1
    assert int(ds["diverged"].sel(case="controlled")) == 1
    assert int(ds["diverged"].sel(case="passive")) == 0


def test_simulate_json(tmp_path):
    code, text = cli_run("simulate", "four-storey", "-c", "C3", "-e", "elcentro", "--json",
                         "--duration", "10", "--out", str(tmp_path / "r.nc"),
                         "--rrd", str(tmp_path / "r.rrd"))
    assert code == 0, text
    d = json.loads(text)
    assert set(d["cases"]) == {"uncontrolled", "passive", "controlled"}
    assert set(d["cases"]["controlled"]["drift_1"]) == {"sigma", "peak"}
    assert d["cases"]["uncontrolled"]["stroke"]["sigma"] is None
    assert (tmp_path / "r.rrd").is_file()
    assert d["stable"] is True and 0.99 < d["spectral_radius"] < 1
    assert d["command_at_limit"] == 0.0


def test_simulate_reports_an_unstable_loop_that_the_command_limit_bounds(tmp_path):
    """A loop that grows (C1_G0 with the 0.2 ms delay it was not designed for) but stays
    bounded at the ±3 V limit: the run does not diverge, and `rbrc simulate` says the loop
    is unstable rather than printing its statistics as if it were not."""
    gains = "-1.0166,0.5832,-1.0241,0.6463,0.0528,0.1486,0.1318,-0.4387,0.8478"
    code, text = cli_run("simulate", "amd-benchmark", "-c", "C1_G0", f"--gains={gains}",
                         "-e", "kanai-tajimi", "--structure", "nominal", "--duration", "10",
                         "--out", str(tmp_path / "r.nc"))
    assert code == 0, text
    assert "UNSTABLE, growing at 32.6 Hz" in text and "limit cycle" in text
    share = float(re.search(r"the command at its limit ([0-9.]+) %", text).group(1))
    assert share > 5


def test_structure_given_as_matrices_runs_as_a_linear_state_space_fmu(four_storey):
    """The same building as M, C, K matrices (LinearStateSpace FMU) and as a shear building
    (ShearBuildingAMD FMU): both are exact ZOH of eq. (1), so the runs agree to rounding."""
    from rbrc_cosim.model.plant import structure_mck
    M, C, K, _ = structure_mck(four_storey, parameter_values(four_storey), with_amd=False)
    text = builtin_text("four-storey")
    start, end = text.index("[structure]"), text.index("[amd]")
    mat = lambda X: "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in X) + "]"  # noqa: E731
    text = (text[:start] + f'[structure]\nkind = "matrices"\nM = {mat(M)}\nC = {mat(C)}\n'
            f'K = {mat(K)}\n\n' + text[end:])
    for cov in ("0.05", "0.20"):
        text = text.replace(f'prior = {{ kind = "truncated-normal", cov = {cov}, lower = 0.0 }}', "")
    matrices = parse_problem(text, "four-storey")
    gains = paper_gains(four_storey, "C3")
    a = simulate(four_storey, Controller.of(four_storey, "C3", gains),
                 "white", duration=10.0, structure="nominal", seed=8)
    b = simulate(matrices, Controller.of(matrices, "C3", gains),
                 "white", duration=10.0, structure="nominal", seed=8)
    assert "LinearStateSpace_10x2x17" in json.loads(b.attrs["fmu_sha256"])
    for k in ("drift_1", "drift_4", "stroke", "fcn", "measurement", "floor_acceleration"):
        x, y = a[k].values, b[k].values
        scale = np.nanmax(np.abs(x))
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9 * scale, err_msg=k)


def test_record_names_every_fmu_it_ran_including_sensor_filters():
    p = filtered_problem()
    ds = simulate(p, Controller.of(p, "CA", paper_gains(p, "CA")), "white", duration=1.0)
    names = {"ShearBuilding_N4", "ShearBuildingAMD_N4", "HydraulicActuator",
             "LinearStateSpace_2x1x1"}
    assert set(json.loads(ds.attrs["fmu_sha256"])) == names
    paths = json.loads(ds.attrs["fmu_path"])
    assert set(paths) == names and all(Path(v).is_file() for v in paths.values())
    z = ds["measurement"].sel(case="controlled", sensor="a_4").values
    assert np.all(np.isfinite(z)) and np.std(z) > 0


def test_a_run_leaves_no_extracted_fmus_behind(tmp_path):
    """The FMUs a run extracts are removed when the process ends; the record names each
    FMU file (a user's too) by path and sha256."""
    import os
    import subprocess
    import sys
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    own = tmp_path / "structure.fmu"
    from rbrc_cosim.fmu.build import build_fmu
    from rbrc_cosim.fmu.specs import shear_building_spec
    own.write_bytes(build_fmu(shear_building_spec(4, True)).read_bytes())
    env = dict(os.environ, TMPDIR=str(tmp))
    out = tmp_path / "run.nc"
    r = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", "simulate", "four-storey",
                        "-c", "C3", "-e", "white", "--duration", "1", "--structure-fmu",
                        str(own), "--out", str(out)], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert list(tmp.iterdir()) == []
    attrs = open_dataset(out).attrs
    assert json.loads(attrs["fmu_path"])["ShearBuildingAMD_N4"] == str(own.resolve())


def faulty_structure_fmu(tmp_path, monkeypatch, edit, name="faulty"):
    """The 4-storey structure FMU built from our sources with ``edit`` applied to the
    core (a user's FMU that misbehaves)."""
    import shutil

    import rbrc_cosim.fmu.build as build
    from rbrc_cosim.fmu.specs import shear_building_spec
    src = tmp_path / f"src-{name}"
    shutil.copytree(build.sources_dir(), src)
    core = src / "lti_fmu.c"
    core.write_text(edit(core.read_text()))
    with monkeypatch.context() as m:
        m.setattr(build, "sources_dir", lambda: src)
        build.content_hash.cache_clear()
        path = build.build_fmu(shear_building_spec(4, True), tmp_path / name, use_cache=False)
    build.content_hash.cache_clear()
    return path


def step_returns(status, do_step=True):
    """Make fmi2DoStep log a message and return ``status`` from t = 0.5 s on."""
    def edit(text):
        head = "FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {\n    (void)noSet;\n    Model *m = (Model *)c;\n"
        assert head in text
        fault = (f'    if (t >= 0.5 - 1e-9) {{ logmsg(m, {status}, "solver trouble at %s", "storey 2"); '
                 f'{"" if do_step else f"return {status}; "}}}\n')
        text = text.replace(head, head + fault)
        if do_step:
            text = text.replace("    m->time = t + h;\n    return fmi2OK;\n}",
                                f"    m->time = t + h;\n    return t >= 0.5 - 1e-9 ? {status} : fmi2OK;\n}}")
        return text
    return edit


def simulate_with(fmu, tmp_path, *extra):
    return CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                    "--duration", "1", "--structure-fmu", str(fmu),
                                    "--out", str(tmp_path / "r.nc"), *extra])


@pytest.mark.parametrize("status", ["fmi2Discard", "fmi2Error", "fmi2Fatal"])
def test_an_fmu_that_fails_a_step_ends_the_run_with_its_log(tmp_path, monkeypatch, status):
    fmu = faulty_structure_fmu(tmp_path, monkeypatch, step_returns(status, do_step=False))
    r = simulate_with(fmu, tmp_path)
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    for words in (str(fmu), "fmi2DoStep", status, "t = 0.5", "solver trouble at storey 2"):
        assert words in r.output, (words, r.output)


def test_an_fmu_warning_is_logged_and_the_run_goes_on(tmp_path, monkeypatch):
    fmu = faulty_structure_fmu(tmp_path, monkeypatch, step_returns("fmi2Warning"))
    r = simulate_with(fmu, tmp_path, "--json")
    assert r.exit_code == 0, r.output
    assert "fmi2Warning" in r.stderr and "solver trouble at storey 2" in r.stderr
    lines = [x for x in r.stderr.splitlines() if x.startswith("warning: FMU")]
    assert 1 <= len(lines) <= 5 * 3          # at most 5 per instance (3 cases), of 50 steps
    assert np.isfinite(open_dataset(tmp_path / "r.nc")["drift_1"].values).all()


def test_missing_function_wrong_platform_and_fixed_step_fmus(tmp_path, monkeypatch):
    import zipfile
    fmu = faulty_structure_fmu(tmp_path, monkeypatch, lambda t: t.replace(
        "FMI2_Export fmi2Status fmi2DoStep(", "fmi2Status fmi2DoStepNotExported("), "nostep")
    r = simulate_with(fmu, tmp_path)
    assert r.exit_code == 2 and "lacks the FMI 2.0 function(s) fmi2DoStep" in r.output, r.output

    good = faulty_structure_fmu(tmp_path, monkeypatch, lambda t: t, "good")
    windows = tmp_path / "windows.fmu"
    with zipfile.ZipFile(good) as a, zipfile.ZipFile(windows, "w") as b:
        for info in a.infolist():
            b.writestr(info.filename.replace("linux64", "win64"), a.read(info))
    r = simulate_with(windows, tmp_path)
    assert r.exit_code == 2 and "no binary for this platform" in r.output \
        and "it has win64" in r.output, r.output

    fixed = tmp_path / "fixed.fmu"
    with zipfile.ZipFile(good) as a, zipfile.ZipFile(fixed, "w") as b:
        for info in a.infolist():
            data = a.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'canHandleVariableCommunicationStepSize="true"',
                                    b'canHandleVariableCommunicationStepSize="false"')
            b.writestr(info, data)
    p = tmp_path / "delayed.toml"
    p.write_text(builtin_text("four-storey") + "\n[cosim]\ndelay = 0.5\n")
    r = CliRunner().invoke(cli, ["simulate", str(p), "-c", "C3", "-e", "white", "--duration",
                                 "1", "--structure-fmu", str(fixed), "--out",
                                 str(tmp_path / "r.nc")])
    assert r.exit_code == 2 and "canHandleVariableCommunicationStepSize" in r.output, r.output


def test_a_longer_run_extends_a_shorter_one(four_storey):
    """The same seed with another duration: the first seconds are the same, noise and
    excitation and response (each sensor's noise is its own stream in time)."""
    ctl = Controller.of(four_storey, "C3")
    short = simulate(four_storey, ctl, "white", duration=3.0, seed=7, cases=("controlled",))
    long = simulate(four_storey, ctl, "white", duration=6.0, seed=7, cases=("controlled",))
    K = short.sizes["time"]
    for v in ("ground_acceleration", "measurement", "drift_1", "command"):
        np.testing.assert_array_equal(short[v].values, long[v].isel(time=slice(0, K)).values)
    assert not np.array_equal(short["measurement"].values[..., 0],
                              short["measurement"].values[..., 1])
