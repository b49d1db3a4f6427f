"""The OpenSees import's DOF labels against OpenSees' own response (issue 40), on frames
built here, apart from the other test frames, with the constraints that change a node's
equation list: a 3D frame whose floor masses sit on the column nodes a `rigidDiaphragm`
slaves; two plane frames tied by `equalDOF` with pinned bases (a partial `fix`); a plane
frame whose floors are `rigidLink` beams.

The check of a label is OpenSees' own: a static unit load on that node and direction,
and `nodeDisp` read back at every label, must be the column of K⁻¹ that the imported
matrices give (K = K₀ + Σ K_j in the labels' order). Then the default drifts of the
imported problem, co-simulated under El Centro, against OpenSees' Newmark transient of
the same frame: peak drifts within 0.5 %."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from tests.opensees_frame import newmark, opensees_works


_why = opensees_works()
pytestmark = pytest.mark.skipif(_why is not None, reason=f"openseespy does not import: {_why}")

# floors 3 m apart; corner columns of a 6 × 4 m plan; the diaphragm's master node at the
# plan's centre (not the centre of mass: the column masses differ); tags 10f + c
DIAPHRAGM = '''import openseespy.opensees as ops
ops.wipe()
ops.model("basic", "-ndm", 3, "-ndf", 6)
corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)]
for f in range(4):
    for c, (x, y) in enumerate(corners):
        ops.node(10 * f + c + 1, x, y, 3.0 * f)
        if f == 0:
            ops.fix(c + 1, 1, 1, 1, 1, 1, 1)
        else:
            m = 1.0e4 * (1.0 + 0.3 * c)
            ops.mass(10 * f + c + 1, m, m, m, 0.0, 0.0, 0.0)     # vertical mass too
for f in range(1, 4):
    ops.node(900 + f, 3.0, 2.0, 3.0 * f)
    ops.fix(900 + f, 0, 0, 1, 1, 1, 0)
    ops.rigidDiaphragm(3, 900 + f, *[10 * f + c + 1 for c in range(4)])
ops.geomTransf("Linear", 1, 1.0, 0.0, 0.0)
ops.geomTransf("Linear", 2, 0.0, 0.0, 1.0)
tag = 1
for f in range(1, 4):
    for c in range(4):
        ops.element("elasticBeamColumn", tag, 10 * (f - 1) + c + 1, 10 * f + c + 1,
                    0.02, 2.0e11, 8.0e10, 1.0e-4, 1.5e-4, 2.0e-4 * (1 + 0.5 * (c % 2)), 1)
        tag += 1
    for c in range(4):
        ops.element("elasticBeamColumn", tag, 10 * f + c + 1, 10 * f + (c + 1) % 4 + 1,
                    0.02, 2.0e11, 8.0e10, 1.0e-4, 1.5e-4, 2.0e-4, 2)
        tag += 1
'''
# two single-bay plane frames side by side, their facing floor nodes tied in ux by equalDOF
# (a link beam that carries only axial force); the left frame's bases pinned (fix 1 1 0)
EQUALDOF = '''import openseespy.opensees as ops
ops.wipe()
ops.model("basic", "-ndm", 2, "-ndf", 3)
for f in range(4):
    for k, x in enumerate((0.0, 5.0, 7.0, 12.0)):
        ops.node(100 * f + k + 1, x, 3.2 * f)
ops.fix(1, 1, 1, 0)
ops.fix(2, 1, 1, 0)
ops.fix(3, 1, 1, 1)
ops.fix(4, 1, 1, 1)
for f in range(1, 4):
    for k in range(4):
        ops.mass(100 * f + k + 1, 8.0e3 * (1 + 0.25 * k), 0.0, 0.0)
    ops.equalDOF(100 * f + 2, 100 * f + 3, 1)
ops.geomTransf("Linear", 1)
tag = 1
for f in range(1, 4):
    for k in range(4):
        ops.element("elasticBeamColumn", tag, 100 * (f - 1) + k + 1, 100 * f + k + 1,
                    0.01, 2.0e11, 8.0e-5 * (1 + 0.2 * k), 1)
        tag += 1
    for a, b in ((1, 2), (3, 4)):
        ops.element("elasticBeamColumn", tag, 100 * f + a, 100 * f + b, 0.01, 2.0e11,
                    2.0e-4, 1)
        tag += 1
'''
# a plane frame of two columns whose floors are rigid beams (rigidLink beam: the right
# column's top follows the left one's ux, uy and rz), masses on the slaved right nodes
RIGIDLINK = '''import openseespy.opensees as ops
ops.wipe()
ops.model("basic", "-ndm", 2, "-ndf", 3)
for f in range(4):
    ops.node(10 * f + 1, 0.0, 3.0 * f)
    ops.node(10 * f + 2, 6.0, 3.0 * f)
ops.fix(1, 1, 1, 1)
ops.fix(2, 1, 1, 1)
for f in range(1, 4):
    ops.mass(10 * f + 1, 5.0e3, 0.0, 0.0)
    ops.mass(10 * f + 2, 1.2e4, 0.0, 0.0)
    ops.rigidLink("beam", 10 * f + 1, 10 * f + 2)
ops.geomTransf("Linear", 1)
tag = 1
for f in range(1, 4):
    for k in (1, 2):
        ops.element("elasticBeamColumn", tag, 10 * (f - 1) + k, 10 * f + k, 0.01, 2.0e11,
                    1.0e-4 * k, 1)
        tag += 1
'''
# a plane frame with pinned bases and no multi-point constraint (every handler takes it)
PINNED = '''import openseespy.opensees as ops
ops.wipe()
ops.model("basic", "-ndm", 2, "-ndf", 3)
for f in range(3):
    ops.node(10 * f + 1, 0.0, 3.0 * f)
    ops.node(10 * f + 2, 5.0, 3.0 * f)
ops.fix(1, 1, 1, 0)
ops.fix(2, 1, 1, 0)
for f in (1, 2):
    ops.mass(10 * f + 1, 6.0e3, 0.0, 0.0)
    ops.mass(10 * f + 2, 6.0e3, 0.0, 0.0)
ops.geomTransf("Linear", 1)
tag = 1
for f in (1, 2):
    for k in (1, 2):
        ops.element("elasticBeamColumn", tag, 10 * (f - 1) + k, 10 * f + k, 0.01, 2.0e11,
                    1.0e-4, 1)
        tag += 1
    ops.element("elasticBeamColumn", tag, 10 * f + 1, 10 * f + 2, 0.01, 2.0e11, 3.0e-4, 1)
    tag += 1
'''

FRAMES = {"diaphragm": (DIAPHRAGM, "1-4", 6), "equaldof": (EQUALDOF, "1-4", 3),
          "rigidlink": (RIGIDLINK, "1-2", 3), "pinned": (PINNED, "1-2", 3)}
NAMES = {6: ("ux", "uy", "uz", "rx", "ry", "rz"), 3: ("ux", "uy", "rz")}
CASES = [("diaphragm", "transformation"), ("diaphragm", "penalty"),
         ("equaldof", "transformation"), ("equaldof", "penalty"),
         ("rigidlink", "transformation"), ("rigidlink", "penalty"),
         ("pinned", "transformation"), ("pinned", "plain"), ("pinned", "penalty"),
         ("pinned", "lagrange")]


def _imported(folder, frame, handler):
    text, group, _ = FRAMES[frame]
    path = folder / f"{frame}.py"
    path.write_text(text)
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", f"k_1={group}",
                                 "--constraints", handler, "--modes", "3", "--out",
                                 str(folder / f"{frame}-{handler}"), "--json"])
    assert r.exit_code == 0, r.output
    return path, json.loads(r.stdout)


def _static(ops, ndf, node, d, read):
    """OpenSees' static response to a unit load at (node, d): ``read()`` after it."""
    ops.timeSeries("Constant", 77)
    ops.pattern("Plain", 77, 77)
    ops.load(node, *[1.0 if i == d - 1 else 0.0 for i in range(ndf)])
    for cmd, *args in (("constraints", "Transformation"), ("numberer", "RCM"),
                       ("system", "FullGeneral"), ("algorithm", "Linear"),
                       ("integrator", "LoadControl", 1.0), ("analysis", "Static")):
        getattr(ops, cmd)(*args)
    assert ops.analyze(1) == 0
    out = read()
    ops.remove("loadPattern", 77)
    ops.remove("timeSeries", 77)
    ops.wipeAnalysis()
    ops.reset()
    return out


@pytest.mark.parametrize("frame,handler", CASES)
def test_every_label_moves_as_opensees_says(tmp_path, frame, handler):
    import openseespy.opensees as ops
    path, out = _imported(tmp_path, frame, handler)
    with np.load(out["matrices"]) as z:
        labels = [str(x) for x in z["dofs"]]
        K = z["K_0"] + z["K_k_1"]
    nodal = [(i, lab) for i, lab in enumerate(labels) if not lab.startswith("lagrange.")]
    idx = [i for i, _ in nodal]
    F = np.linalg.inv(K)[np.ix_(idx, idx)]           # ours: u at every label per unit load
    exec(compile(path.read_text(), str(path), "exec"), {})
    ndf = FRAMES[frame][2]
    where = [(int(lab.split(".")[0]), NAMES[ndf].index(lab.split(".")[1]) + 1)
             for _, lab in nodal]
    read = lambda: np.array([ops.nodeDisp(n, d) for n, d in where])     # noqa: E731
    theirs = np.column_stack([_static(ops, ndf, n, d, read) for n, d in where])
    ops.wipe()
    scale = np.max(np.abs(theirs))
    # Penalty's ties are springs α = 1e4 max K_ii stiff, not exact (about 1e-4 of the
    # largest flexibility); a wrong label is wrong by the order of the flexibility itself
    tol = 2e-4 if handler == "penalty" else 1e-9
    assert np.max(np.abs(F - theirs)) <= tol * scale, (frame, handler,
                                                        np.max(np.abs(F - theirs)) / scale)
    assert np.allclose(out["frequencies_hz"], out["opensees_frequencies_hz"],
                       rtol=1e-5 if handler == "penalty" else 1e-8)


def test_the_diaphragm_frame_names_its_masters_and_ties_its_columns(tmp_path):
    """The floor masses on the slaved columns land on the masters' ux, uy, rz (and their
    own uz); the AMD and
    the default drifts are the masters' ux; a column node's ux is refused with what the
    diaphragm ties it to."""
    path, out = _imported(tmp_path, "diaphragm", "transformation")
    assert out["amd"] == "903.ux" and out["dofs_with_mass"] == 9 + 12   # and columns' uz
    from rbrc_cosim import load_problem
    p = load_problem(out["problem"], quiet=True)
    drifts = [(q.dof, q.below) for q in p.quantities if q.kind == "drift"]
    assert drifts == [("901.ux", None), ("902.ux", "901.ux"), ("903.ux", "902.ux")]
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", "k_1=1-4",
                                 "--sensor", "11.ux", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "'11.ux' is not a DOF of its own" in r.stderr and "901.ux" in r.stderr
    assert "901.rz" in r.stderr


@pytest.mark.parametrize("handler", ["plain", "lagrange"])
def test_a_handler_that_cannot_take_the_ties_is_refused_in_one_line(tmp_path, handler):
    path = tmp_path / "d.py"
    path.write_text(DIAPHRAGM)
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", "k_1=1-4",
                                 "--constraints", handler, "--modes", "3", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert f"the {handler} handler cannot take" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.py"]


@pytest.mark.parametrize("frame,nodes", [("diaphragm", [901, 902, 903]),
                                         ("equaldof", [101, 201, 301]),
                                         ("rigidlink", [11, 21, 31])])
def test_default_drifts_match_opensees_transient(tmp_path, frame, nodes):
    """The imported problem's default drifts co-simulated under El Centro (uncontrolled)
    against OpenSees' Newmark history (average acceleration, Δt/10) of the script's frame:
    peak drifts within 0.5 % (the headline fault: vertical displacements read as drifts,
    98 % low)."""
    import openseespy.opensees as ops
    from rbrc_cosim import load_problem
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    path, out = _imported(tmp_path, frame, "transformation")
    toml = tmp_path / f"{frame}-transformation.toml"
    toml.write_text(toml.read_text().replace("dt = 0.01 ", "dt = 0.005 "))
    p = load_problem(toml, quiet=True)
    drifts = [q for q in p.quantities if q.kind == "drift"]
    assert [q.dof for q in drifts] == [f"{n}.ux" for n in nodes]
    run = simulate(p, Controller.of(p, "passive"), "elcentro", duration=8.0,
                   cases=("uncontrolled",))
    ag = run["ground_acceleration"].values.reshape(-1)
    exec(compile(path.read_text(), str(path), "exec"), {})
    d = p.structure.damping
    U = newmark(ops, ag, p.dt, (d.mass, d.stiffness), "Transformation",
                lambda: np.array([ops.nodeDisp(n, 1) for n in nodes]))
    theirs = np.diff(np.hstack([np.zeros((len(U), 1)), U]), axis=1)
    for j, q in enumerate(drifts):
        a, b = np.max(np.abs(run[q.name].values)), np.max(np.abs(theirs[:, j]))
        assert abs(a - b) <= 0.005 * b, (q.name, a, b)
