"""[structure] kind = "linear": an engineer's own finite-element model as the design model
(issue 23), checked by routes that do not share its code: Example 1 written as K = Σ θ_j K_j
against the shear building, the condensed frame's frequencies against the full pencil's
generalised eigenvalues, the damping ratios against their definitions, the Lyapunov σ of a
labelled drift against a long co-simulation, and bad files against one-line errors."""

import re

import numpy as np
import pytest
import scipy.linalg
from click.testing import CliRunner

from rbrc_cosim import load_problem
from rbrc_cosim.cli import cli
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.designer.evaluation import evaluate
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant, modal_properties, structure_mck
from rbrc_cosim.model.loading import builtin_text
from tests.frames import example1_linear_text, frame, problem_text, storey_pattern


@pytest.fixture(scope="module")
def example1_linear(tmp_path_factory):
    """Example 1 with K₀ = 0, one K_j per storey scaled by k_j, one C_j by c_j."""
    folder = tmp_path_factory.mktemp("ex1")
    text = example1_linear_text(folder, builtin_text("four-storey"))
    (folder / "ex1.toml").write_text(text)
    return load_problem(folder / "ex1.toml")


def test_example1_as_a_linear_structure_has_the_shear_buildings_design_model(
        example1_linear, four_storey):
    a = build_plant(four_storey, parameter_values(four_storey, "actual"))
    b = build_plant(example1_linear, parameter_values(example1_linear, "actual"))
    for X, Y in ((a.A, b.A), (a.B, b.B), (a.Bc, b.Bc)):
        assert np.allclose(X, Y, rtol=0, atol=1e-12 * np.abs(X).max())
    assert a.rows.keys() == b.rows.keys()
    for k in a.rows:
        assert np.allclose(a.rows[k][0], b.rows[k][0], rtol=0, atol=1e-12)


def _design(problem, c):
    from rbrc_cosim.designer.optimiser import design
    d = design(problem, c, starts=2, seed=0)
    return np.asarray(d.gains), d.robust.pf


@pytest.mark.parametrize("c", ["C2", pytest.param("C1", marks=pytest.mark.slow),
                               pytest.param("C3", marks=pytest.mark.slow),
                               pytest.param("C4", marks=pytest.mark.slow)])
def test_example1_as_a_linear_structure_reproduces_the_design(example1_linear, four_storey, c):
    ga, pa = _design(four_storey, c)
    gb, pb = _design(example1_linear, c)
    assert np.allclose(ga, gb, rtol=1e-9, atol=0) and abs(pa - pb) <= 1e-9 * pa, (ga, gb, pa, pb)


def test_example1_as_a_linear_structure_cosimulates_the_same(example1_linear, four_storey):
    from rbrc_cosim.cosim.run import simulate
    out = {}
    for name, p in (("shear", four_storey), ("linear", example1_linear)):
        c = Controller.of(p, "C3", p.controller_config("C3").paper_gains)
        out[name] = simulate(p, c, "elcentro", duration=5.0)
    a, b = out["shear"], out["linear"]
    for v in ("drift_1", "drift_4", "stroke", "command", "floor_acceleration"):
        x, y = a[v].values, b[v].values
        assert np.nanmax(np.abs(x - y)) <= 1e-9 * np.nanmax(np.abs(x)), v
    assert "LinearStateSpace" in b.attrs["fmu_sha256"] and "ShearBuilding" in a.attrs["fmu_sha256"]


@pytest.fixture(scope="module")
def plane_frame(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frame")
    fr = frame(4, 2)
    fr.save(folder / "frame.npz")
    (folder / "frame.toml").write_text(problem_text(fr))
    return fr, folder


def test_a_frames_massless_dofs_are_condensed_to_its_exact_frequencies(plane_frame):
    """Condensation (a solve after K(θ) is assembled) against the generalised eigenvalues
    of the full pencil (K, M), whose massless DOFs give infinite eigenvalues."""
    fr, folder = plane_frame
    p = load_problem(folder / "frame.toml")
    assert p.structure.storeys == 12 and p.structure.model.kept_labels[0] == "101.ux"
    values = parameter_values(p, "actual")
    M, C, K, _ = structure_mck(p, values, with_amd=False)
    hz, _ = modal_properties(M, C, K)
    Kf = fr.K["K_0"] + sum(values[f"k_{j}"] * fr.K[f"K_{j}"] for j in range(1, 5))
    w = scipy.linalg.eig(Kf, fr.M, right=False)
    w = np.sort(np.real(w[np.isfinite(w)]))
    undamped = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi)
    assert np.allclose(undamped, np.sqrt(w) / (2 * np.pi), rtol=1e-8)
    assert np.allclose(hz[:3], undamped[:3], rtol=0.01)       # lightly damped


def test_rayleigh_and_modal_damping_give_their_ratios(plane_frame):
    fr, folder = plane_frame
    p = load_problem(folder / "frame.toml")
    M, C, K, _ = structure_mck(p, parameter_values(p), with_amd=False)
    hz, zeta = modal_properties(M, C, K)
    w0 = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    expect = 0.3 / (2 * w0) + 0.002 * w0 / 2           # ζ = a₀/(2ω) + a₁ω/2
    assert np.allclose(zeta[:6], expect[:6], rtol=1e-6)
    text = problem_text(fr, damping='damping = {kind = "modal", ratios = [0.02, 0.03, 0.05]}')
    (folder / "modal.toml").write_text(text)
    p = load_problem(folder / "modal.toml")
    M, C, K, _ = structure_mck(p, parameter_values(p), with_amd=False)
    hz, zeta = modal_properties(M, C, K)
    assert np.allclose(zeta[:5], [0.02, 0.03, 0.05, 0.05, 0.05], rtol=1e-8)


@pytest.mark.slow
def test_a_labelled_drifts_lyapunov_sigma_matches_a_long_cosimulation(plane_frame):
    """σ of eq. (23) for drifts between labelled DOFs, a stroke at the AMD's DOF and a
    sensor fed back from a label, against 2000 s of co-simulated white noise (batch-means
    standard error)."""
    from rbrc_cosim.cosim.run import simulate
    fr, folder = plane_frame
    p = load_problem(folder / "frame.toml")
    c = Controller.of(p, "C1", [20.0])
    ev = evaluate(p, c, "actual").quantities()
    run = simulate(p, c, "white", duration=2000.0, cases=("controlled",), seed=3)
    for name in ("drift_1", "drift_4", "stroke"):
        x = run[name].values[0, 2000:]
        batches = np.array([b.std() for b in np.array_split(x, 40)])
        se = batches.std(ddof=1) / np.sqrt(len(batches))
        assert abs(x.std() - ev[name]["sigma"]) < 4 * se + 1e-12, (name, x.std(),
                                                                  ev[name]["sigma"], se)


def _cli_error(folder, text, *needles, npz=None):
    if npz is not None:
        np.savez(folder / "bad.npz", **npz)
    (folder / "bad.toml").write_text(text)
    r = CliRunner().invoke(cli, ["evaluate", str(folder / "bad.toml"), "-c", "passive"])
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert line.count("\n") == 0 and "Traceback" not in line, line
    for n in needles:
        assert n in line, line
    return line


def _arrays(fr, **change):
    out = {"M": fr.M, "dofs": np.array(fr.labels), **fr.K}
    out.update(change)
    return {k: v for k, v in out.items() if v is not None}


def test_bad_linear_structures_are_one_line(plane_frame):
    fr, folder = plane_frame
    text = problem_text(fr, file="bad.npz")
    M = fr.M.copy()
    M[0, 3] = 1.0
    _cli_error(folder, text, "structure.mass", "not symmetric", npz=_arrays(fr, M=M))
    K1 = fr.K["K_1"].copy()
    K1[0, 1] += 5.0
    _cli_error(folder, text, "structure.stiffness[1].matrix", "not symmetric",
               npz=_arrays(fr, K_1=K1))
    _cli_error(folder, text, "structure.stiffness[1].matrix", "36×36",
               npz=_arrays(fr, K_1=np.eye(5)))
    _cli_error(folder, text, "not positive definite", npz=_arrays(fr, K_1=0 * K1))
    _cli_error(folder, text, "no mass", npz=_arrays(fr, M=0 * fr.M))
    Mneg = fr.M.copy()
    Mneg[0, 0] = -1.0
    _cli_error(folder, text, "structure.mass", "not positive definite", npz=_arrays(fr, M=Mneg))
    _cli_error(folder, text, "K_9", "no `structure.stiffness`",
               npz=_arrays(fr, K_9=fr.K["K_1"]))
    _cli_error(folder, text, "structure.stiffness[1].matrix", "K_1", "no such array",
               npz=_arrays(fr, K_1=None))
    good = _arrays(fr)
    _cli_error(folder, text.replace('dof = "401.ux"\nnoise', 'dof = "401.uz"\nnoise'),
               "sensor 'roof'", "no DOF '401.uz'", npz=good)
    _cli_error(folder, text.replace('dof = "401.ux"\nnoise', 'dof = "401.rz"\nnoise'),
               "sensor 'roof'", "no mass", npz=good)
    _cli_error(folder, text.replace('below = "101.ux"', 'below = "999.ux"'),
               "quantity 'drift_2'", "999.ux", npz=good)
    _cli_error(folder, text + "[parameters.spare]\nnominal = 1.0\n", "parameter 'spare'",
               "used by no field", npz=good)
    _cli_error(folder, text.replace('file = "bad.npz"', 'file = "missing.npz"'),
               "structure.file", "missing.npz", npz=good)
    _cli_error(folder, text.replace('ratios', 'x').replace(
        'damping = {kind = "rayleigh", mass = 0.3', 'damping = {kind = "rayleigh", mass = -0.3'),
        "Rayleigh", npz=good)


def test_dof_labels_on_a_shear_building_are_refused(tmp_path):
    text = builtin_text("four-storey").replace("floor = 4\n", 'dof = "4.ux"\n', 1)
    _cli_error(tmp_path, text, "sensor 'x_4'", "kind \"linear\"")


@pytest.mark.slow
def test_the_largest_allowed_models_cosimulate(tmp_path):
    """No crash at any size the schema allows: 200 storeys (the exponential's workspaces
    on the stack overflowed it from 192) and a frame with the 99 DOFs with mass a linear
    structure may have (297 DOFs); one more is refused in one line."""
    from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
    text = shear_building_toml(ShearBuildingSpec(200, 0.5, 0.02, 0.01, 0.05, 0.2, None))
    (tmp_path / "b200.toml").write_text(text)
    (tmp_path / "b201.toml").write_text(text.replace("floor_mass = [", "floor_mass = [1.0, "))
    r = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "b201.toml"), "-c", "passive"])
    assert r.exit_code == 2 and "201 storeys; at most 200" in r.stderr, r.output
    fr = frame(33, 2)
    fr.save(tmp_path / "frame.npz")
    (tmp_path / "frame.toml").write_text(problem_text(fr))
    for name in ("b200.toml", "frame.toml"):
        r = CliRunner().invoke(cli, ["simulate", str(tmp_path / name), "-c", "passive", "-e",
                                     "white", "--duration", "0.5", "--out",
                                     str(tmp_path / f"{name}.nc")])
        assert r.exit_code == 0, (name, r.output)
    fr = frame(25, 3)                              # 100 DOFs with mass
    fr.save(tmp_path / "frame.npz")
    _cli_error(tmp_path, problem_text(fr, file="frame.npz"), "100 DOFs have mass",
               "at most 99")


ACCEL = '''
[[quantities]]
name = "roof_acceleration"
kind = "floor-acceleration"
dof = "401.ux"
threshold = 5.0

[[sensors]]
name = "roof_a"
kind = "acceleration"
dof = "401.ux"
noise_std = 0.01
cutoff = 60.0

[controllers.C2]
sensors = ["roof", "roof_a"]
lags = [0, 1]
'''


HYDRAULIC = ('[actuator]\nkind = "hydraulic"\nbulk_modulus = 1.0e9\nvolume = 1.0e-5\n'
             'area = 3.1706655e-6\nk_a = 1.5708e-12\nk_q = 4.9541649e-5\n')


@pytest.mark.parametrize("actuator", ["ideal", "hydraulic"])
def test_a_reduction_to_every_mode_is_the_whole_model(plane_frame, actuator):
    """x = Φq with all 12 modes is a change of coordinates: σ of every drift, the stroke
    and a floor acceleration, and P(F|θ), as without the reduction (the attachment
    through Φ's row, the participation factors, ψ's rows for sensors and quantities, the
    hydraulic actuator's stroke velocity)."""
    fr, folder = plane_frame
    out = {}
    for name, red in (("full", None), ("all", "{modes = 12}"), ("band", "{band = [0.0, 1e4]}")):
        text = problem_text(fr, reduction=red, extra=ACCEL)
        if actuator == "hydraulic":
            text = re.sub(r"\[actuator\]\n(.*\n)*?(?=\n)", HYDRAULIC, text)
            assert "hydraulic" in text
        (folder / f"{name}.toml").write_text(text)
        p = load_problem(folder / f"{name}.toml")
        ev = evaluate(p, Controller.of(p, "C2", [20.0, 0.5, -10.0, 0.2]), "actual")
        out[name] = ev
    sig = {k: np.array([q["sigma"] for q in v.quantities().values()]) for k, v in out.items()}
    for k in ("all", "band"):
        assert np.allclose(sig[k], sig["full"], rtol=1e-8), (k, sig[k] / sig["full"] - 1)
        assert abs(out[k].pf_conditional - out["full"].pf_conditional) <= \
            1e-8 * out["full"].pf_conditional


def test_a_reduction_to_few_modes_approximates_and_is_checked(plane_frame):
    """Four of twelve modes: the drifts' σ within 3 % of the whole model's (the first
    modes carry them), and the design model is the smaller one."""
    fr, folder = plane_frame
    sig = {}
    for name, red in (("full", None), ("four", "{modes = 4}")):
        (folder / f"{name}.toml").write_text(problem_text(fr, reduction=red))
        p = load_problem(folder / f"{name}.toml")
        plant = build_plant(p, parameter_values(p))
        sig[name] = (plant.A.shape[0], np.array([
            evaluate(p, Controller.of(p, "C1", [20.0]), "nominal").quantities()[f"drift_{j}"]
            ["sigma"] for j in range(1, 5)]))
    assert sig["four"][0] == 2 * (4 + 1) and sig["full"][0] == 2 * (12 + 1)
    assert np.allclose(sig["four"][1], sig["full"][1], rtol=0.03), sig


def test_bad_reductions_are_one_line(plane_frame):
    fr, folder = plane_frame
    good = _arrays(fr)
    for red, needles in (("{modes = 40}", ["modes", "has 12 modes"]),
                         ("{band = [1e6, 2e6]}", ["band", "holds no mode"]),
                         ("{modes = 3, band = [0.0, 9.0]}", ["one of them"]),
                         ("{band = [5.0, 1.0]}", ["low < high"])):
        _cli_error(folder, problem_text(fr, file="bad.npz", reduction=red), *needles, npz=good)


def test_matrices_inline_and_in_matrix_market_files_give_one_model(tmp_path, four_storey):
    """Example 1's matrices inline in the problem file, and as Matrix Market files with
    an explicit influence vector: the same design model as the shear building."""
    import scipy.io
    import scipy.sparse
    n = 4
    Ks = [storey_pattern(n, i) for i in range(n)]
    for i, K in enumerate(Ks):
        scipy.io.mmwrite(str(tmp_path / f"K{i + 1}.mtx"), scipy.sparse.coo_matrix(K))
    np.save(tmp_path / "M.npy", np.eye(n))
    inline = lambda X: "[" + ", ".join("[" + ", ".join(f"{v:g}" for v in row) + "]"  # noqa
                                       for row in X) + "]"
    c = ", ".join(f'{{matrix = {inline(Ks[i])}, scale = "c_{i + 1}"}}' for i in range(n))
    sections = {
        "inline": (f'dofs = {[f"{i + 1}.ux" for i in range(n)]}\nmass = {inline(np.eye(n))}\n'
                   "stiffness = [" + ", ".join(f'{{matrix = {inline(Ks[i])}, scale = "k_{i + 1}"}}'
                                               for i in range(n)) + "]\n"),
        "mtx": (f'dofs = {[f"{i + 1}.sway" for i in range(n)]}\nmass = "M.npy"\n'
                "influence = [1.0, 1.0, 1.0, 1.0]\n"
                "stiffness = [" + ", ".join(f'{{matrix = "K{i + 1}.mtx", scale = "k_{i + 1}"}}'
                                            for i in range(n)) + "]\n"),
    }
    a = build_plant(four_storey, parameter_values(four_storey))
    for name, body in sections.items():
        section = (f'[structure]\nkind = "linear"\n{body}'.replace("'", '"')
                   + f'damping = {{kind = "matrices", terms = [{c}]}}\n')
        text = re.sub(r"\[structure\]\n(.*\n)*?(?=\n\[amd\])", section,
                      builtin_text("four-storey"))
        (tmp_path / f"{name}.toml").write_text(text)
        p = load_problem(tmp_path / f"{name}.toml")
        b = build_plant(p, parameter_values(p))
        assert np.allclose(a.A, b.A, rtol=0, atol=1e-12 * np.abs(a.A).max()), name
        assert np.array_equal(a.B, b.B) and np.array_equal(a.Bc, b.Bc), name


def test_an_amd_without_a_dof_goes_on_the_last_shaken_dof(plane_frame):
    """A frame labelled ux, uy, rz per node, with a rotational inertia on the roof's last
    node: the default AMD DOF is the last ux with mass, not the last DOF with mass."""
    fr, folder = plane_frame
    M = fr.M.copy()
    k = fr.labels.index("403.rz")
    M[k, k] = 1.0e3
    np.savez(folder / "inertia.npz", **_arrays(fr, M=M))
    text = problem_text(fr, file="inertia.npz").replace('dof = "401.ux"\n\n[actuator]',
                                                         '\n[actuator]')
    assert "[amd]" in text and 'dof = "401.ux"\n\n[actuator]' not in text
    (folder / "default-amd.toml").write_text(text)
    p = load_problem(folder / "default-amd.toml")
    assert p.structure.model.kept_labels[-1] == "403.rz"
    assert p.structure.model.kept_labels[p.amd_dof] == "403.ux"


KT = '[excitation]\nkind = "kanai-tajimi"\nomega_g = 15.0\nzeta_g = 0.6\nS0 = 0.001\n'
BRACE = '''
[[actuators]]
name = "brace"
location = { "201.ux" = 1.0, "101.ux" = -1.0 }
force_per_command = 1.0e4
[controllers.B]
sensors = ["roof"]
lags = [0]
actuators = ["brace"]
'''


def _braced(fr, folder, red, name, cutoff=True):
    """The frame with a brace between floors 1 and 2, shaken through a Kanai–Tajimi
    filter (the static correction needs a filtered ground motion)."""
    t = problem_text(fr, reduction=red, extra=BRACE)
    t = t.replace('[excitation]\nkind = "white-noise"\nS0 = 0.001\n', KT)
    if cutoff:                          # the roof's reading through a filter (see below)
        t = t.replace("noise_std = 1.0e-4", "noise_std = 1.0e-4\ncutoff = 60.0", 1)
    (folder / f"{name}.toml").write_text(t)
    return load_problem(folder / f"{name}.toml")


DRIFTS = [f"drift_{j}" for j in range(1, 5)]


@pytest.mark.parametrize("modes", [2, 4])
def test_the_static_correction_makes_static_loads_exact(plane_frame, modes):
    """A constant brace command and a constant ground acceleration: the reduced design
    model's steady drifts, with the static correction, against K⁻¹f of the whole
    (condensed) stiffness solved directly, to 1e-9; without it, 2 or 4 of 12 modes miss the
    brace's drifts by 10 % or more (a local force excites the truncated modes statically).
    The ground's load is the floors' masses and the AMD's (through its spring)."""
    from rbrc_cosim.model.linear import linear_mck
    fr, folder = plane_frame
    out = {}
    for static in (False, True):
        red = f"{{modes = {modes}" + (", static = true}" if static else "}")
        p = _braced(fr, folder, red, f"s{modes}{static}")
        plant = build_plant(p, parameter_values(p))
        P = np.vstack([plant.rows[k][0] for k in DRIFTS])
        D = np.vstack([plant.rows[k][1] for k in DRIFTS])
        u = np.array([0.0, 1.0])                   # the brace's command (the AMD's is 0)
        out[static] = (P @ -np.linalg.solve(plant.A, plant.Bc @ u) + D @ u,
                       P @ -np.linalg.solve(plant.A, plant.B[:, 0]))
    st = p.structure
    M, _, K, r = linear_mck(st, lambda v: 1.0 if isinstance(v, str) else v)
    node = [st.index(f"{fr.node_tag(j, 0)}.ux", "test") for j in range(5)[1:]]
    t = np.zeros(len(K))
    t[st.index("201.ux", "test")], t[st.index("101.ux", "test")] = 1.0e4, -1.0e4
    x_u = np.linalg.solve(K, t)
    # ẍ_g = -√S0 at the filter's DC; the AMD's mass loads its DOF through its spring
    from rbrc_cosim.model.plant import amd_mass
    f = M @ r
    f[p.amd_dof] += amd_mass(p, parameter_values(p))
    x_w = np.linalg.solve(K, f * np.sqrt(0.001))

    def drifts(x):
        return np.diff(np.concatenate([[0.0], x[node]]))
    for got, ref in zip(out[True], (drifts(x_u), drifts(x_w))):
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert np.abs(out[False][0] / drifts(x_u) - 1).max() > 0.1


def test_the_static_correction_brings_a_reduced_sigma_to_the_whole_models(plane_frame):
    """The brace fed back from the roof: σ of the drifts (Lyapunov) with 2 of 12 modes
    misses the whole model's by 2.3 %, with the static correction by 0.2 %; with every
    mode the correction vanishes and σ is the whole model's to 1e-9."""
    from rbrc_cosim.reliability.discrete import Layout, close_loop, zoh
    from rbrc_cosim.reliability.response import lyapunov, moments
    fr, folder = plane_frame

    def sigma(red, name):
        p = _braced(fr, folder, red, name)
        plant = build_plant(p, parameter_values(p))
        cl = close_loop(p, plant, zoh(plant, p.dt), Layout.of(p, "B"), [-50.0], DRIFTS)
        return np.sqrt(moments(lyapunov(cl.Phi, cl.Q), cl).var)
    full = sigma(None, "full")
    plain = np.abs(sigma("{modes = 2}", "two") / full - 1).max()
    static = np.abs(sigma("{modes = 2, static = true}", "two_s") / full - 1).max()
    assert plain > 0.01 and static < plain / 5, (plain, static)
    assert np.allclose(sigma("{modes = 12, static = true}", "all_s"), full, rtol=1e-9)


def test_a_static_correction_is_refused_where_it_cannot_hold(plane_frame):
    """White-noise ground motion would enter the displacements without a filter, and a
    displacement sensor fed back at lag 0 would read the command it makes."""
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.reliability.discrete import Layout, close_loop, zoh
    fr, folder = plane_frame
    _cli_error(folder, problem_text(fr, reduction="{modes = 4, static = true}"),
               "structure.reduction.static", "white-noise", "has no finite variance")
    p = _braced(fr, folder, "{modes = 4, static = true}", "raw", cutoff=False)
    plant = build_plant(p, parameter_values(p))
    with pytest.raises(ProblemError, match="a displacement under a reduction's static "
                                           "correction"):
        close_loop(p, plant, zoh(plant, p.dt), Layout.of(p, "B"), [-50.0], DRIFTS)


def test_the_static_corrections_gradients_against_the_complex_step(plane_frame):
    """P(F|θ)'s gain and θ gradients through the corrected rows (a direct u term in every
    drift, filter states in the displacements): analytic and one-pass against the
    complex step."""
    from rbrc_cosim.reliability.conditional import ConditionalModel, Gradient
    from rbrc_cosim.reliability.discrete import Layout
    fr, folder = plane_frame
    p = _braced(fr, folder, "{modes = 2, static = true}", "grad")
    cond = ConditionalModel(p, Layout.of(p, "B"))
    th = cond.family.nominal_theta() * np.linspace(0.9, 1.1, len(cond.names))
    ev = cond.evaluate(th, [-50.0], Gradient.BOTH)
    cond.theta_route = "complex"
    ref = cond.evaluate(th, [-50.0], Gradient.BOTH, gain_method="complex")
    assert np.isfinite(ev.log_pf) and np.abs(ev.grad_theta).max() > 0
    np.testing.assert_allclose(ev.grad_gains, ref.grad_gains, rtol=1e-7)
    np.testing.assert_allclose(ev.grad_theta, ref.grad_theta, rtol=1e-6, atol=1e-12)
