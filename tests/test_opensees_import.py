"""`rbrc import opensees` against OpenSees itself (issue 23): a ten-storey plane moment frame
built by an openseespy script, its imported frequencies against OpenSees' `eigen`, and a
co-simulated El Centro run of the imported model against OpenSees' own Newmark response
history; scripts that fail, hang or define no mass are one line and exit code 2.

openseespy is an optional extra; it needs the system's libblas3 and liblapack3 (.ci/run
installs them). Without a working openseespy these tests skip and say why."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from tests.opensees_frame import column_groups, newmark, opensees_works, script


_why = opensees_works()
pytestmark = pytest.mark.skipif(_why is not None, reason=f"openseespy does not import: {_why}")


def _import(tmp_path, *extra, name="frame10.py", storeys=10):
    path = script(tmp_path / name, storeys=storeys)
    groups = [f"--group={k}={v}" for k, v in column_groups(storeys).items()]
    return CliRunner().invoke(cli, ["import", "opensees", str(path), *groups,
                                    "--sensor", f"{100 * storeys + 1}.ux", "--out",
                                    str(tmp_path / "f10"), "--json", *extra])


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("opensees")
    r = _import(tmp)
    assert r.exit_code == 0, r.output
    return tmp, json.loads(r.stdout)


def test_imported_frequencies_match_opensees_eigen(imported):
    tmp, out = imported
    assert out["dofs"] == 90 and out["dofs_with_mass"] == 30
    assert len(out["frequencies_hz"]) == 6
    assert np.allclose(out["frequencies_hz"], out["opensees_frequencies_hz"], rtol=1e-6, atol=0)
    assert out["amd"] == "1001.ux"
    from rbrc_cosim import load_problem
    p = load_problem(tmp / "f10.toml")
    assert p.uncertain == [f"k_{j}" for j in range(1, 11)]
    with np.load(out["matrices"]) as z:        # K_0 + Σ K_j is the assembled K, split
        K = z["K_0"] + sum(z[f"K_k_{j}"] for j in range(1, 11))
        assert np.allclose(K, K.T) and np.any(z["K_k_1"]) and not np.any(z["K_k_1"][-3:])


def test_a_cosimulated_el_centro_run_matches_opensees_transient(imported):
    """The imported model co-simulated (our LTI FMU, exact discretisation) against OpenSees'
    Newmark response history of the script's own model at a tenth of the step, fed the
    same ground acceleration (held over each step, as the co-simulation holds it)."""
    import openseespy.opensees as ops
    from rbrc_cosim import load_problem
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    tmp, _ = imported
    text = (tmp / "f10.toml").read_text().replace("dt = 0.01 ", "dt = 0.005 ")
    (tmp / "f10-fine.toml").write_text(text)
    p = load_problem(tmp / "f10-fine.toml")
    run = simulate(p, Controller.of(p, "passive"), "elcentro", duration=12.0,
                   cases=("uncontrolled",))
    ag = run["ground_acceleration"].values.reshape(-1)
    d = p.structure.damping
    exec(compile((tmp / "frame10.py").read_text(), "frame10.py", "exec"), {})
    nodes = [100 * f + 1 for f in range(1, 11)]
    U = newmark(ops, ag, p.dt, (d.mass, d.stiffness), "Plain",
                 lambda: np.array([ops.nodeDisp(n, 1) for n in nodes]))
    drift = np.diff(np.hstack([np.zeros((len(U), 1)), U]), axis=1)
    for j in range(10):
        ours = np.max(np.abs(run[f"drift_{j + 1}"].values))
        theirs = np.max(np.abs(drift[:, j]))
        assert abs(ours - theirs) <= 0.005 * theirs, (j + 1, ours, theirs)


@pytest.mark.parametrize("extra, timeout, needles", [
    ("raise ValueError('bad section')", None, ["the script failed", "bad section"]),
    ("import time\ntime.sleep(600)", "2", ["did not finish in 2 s"]),
    ("for t in ops.getNodeTags():\n    ops.mass(t, 0.0, 0.0, 0.0)", None, ["no mass"]),
    ("import sys\nsys.exit(4)", None, ["exited with 4"]),
])
def test_a_script_that_fails_hangs_or_has_no_mass_is_one_line(tmp_path, extra, timeout,
                                                              needles):
    from tests.opensees_frame import script as write
    path = write(tmp_path / "bad.py", storeys=2, extra=extra)
    args = ["import", "opensees", str(path), "--group", "k_1=1-3", "--out", str(tmp_path / "b")]
    r = CliRunner().invoke(cli, args + (["--timeout", timeout] if timeout else []))
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, line
    for n in needles:
        assert n in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.py"]


@pytest.mark.parametrize("groups, needle", [
    (["k_1=1-3", "k_2=3-4"], "element 3 is in two groups"),
    (["k_1=900"], "no element with tag [900]"),
    (["k_1"], "NAME=TAGS"),
    (["k_1=1-x"], "element tags are numbers"),
])
def test_a_bad_group_is_one_line(tmp_path, groups, needle):
    path = script(tmp_path / "f.py", storeys=2)
    args = ["import", "opensees", str(path), "--out", str(tmp_path / "b")]
    for g in groups:
        args += ["--group", g]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and needle in r.stderr and r.stderr.count("\n") == 1, r.output


@pytest.mark.slow
def test_substructure_stiffnesses_of_an_imported_frame_are_identified(tmp_path):
    """Four storeys' column stiffness scales θ_j of an imported frame, recovered by emcee
    from a co-simulated record of its floors (the measured likelihood) within 3 posterior
    sd of the values the record was made with."""
    import re
    path = script(tmp_path / "f4.py", storeys=4)
    groups = [f"--group={k}={v}" for k, v in column_groups(4).items()]
    sensors = [a for f in range(1, 5) for a in ("--sensor", f"{100 * f + 1}.ux")]
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), *groups, *sensors,
                                 "--out", str(tmp_path / "f4")])
    assert r.exit_code == 0, r.output
    actual = iter([0.92, 1.06, 0.97, 1.10])
    text = re.sub(r"actual = 1\.0", lambda m: f"actual = {next(actual)}",
                  (tmp_path / "f4.toml").read_text())
    (tmp_path / "f4.toml").write_text(text.replace("duration = 20.0", "duration = 30.0"))
    run = tmp_path / "run.nc"
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "f4.toml"), "-c", "passive", "-e",
                                 "white", "--seed", "1", "--out", str(run)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["identify", str(run), "--problem", str(tmp_path / "f4.toml"),
                                 "--case", "passive", "--walkers", "16", "--steps", "300",
                                 "--seed", "2", "--out", str(tmp_path / "post.nc"), "--json"])
    assert r.exit_code == 0, r.output
    post = json.loads(r.stdout)["parameters"]
    for name, true in zip(("k_1", "k_2", "k_3", "k_4"), (0.92, 1.06, 0.97, 1.10)):
        p = post[name]
        assert abs(p["mean"] - true) < 3 * p["sd"] + 1e-4 * true, (name, p, true)
        assert p["sd"] < 0.02          # informative: the prior's sd is 0.1


def test_a_torsional_3d_frame_imports_and_cosimulates_as_opensees_runs_it(tmp_path):
    """Rigid diaphragms (Transformation constraints) with eccentric masses: the imported
    frequencies against `eigen`, and El Centro along x co-simulated against OpenSees'
    Newmark history in the peak drifts of the centre of mass and of a corner column (a
    `combination` of the diaphragm's ux and rz: x_c = x_m − (y_c − y_m) θ_z)."""
    import openseespy.opensees as ops
    from rbrc_cosim import load_problem
    from rbrc_cosim.cosim.run import simulate
    from rbrc_cosim.designer.controller import Controller
    from tests.opensees_frame import torsional_groups, torsional_script
    path = torsional_script(tmp_path / "frame3d.py")
    groups = [f"--group={k}={v}" for k, v in torsional_groups().items()]
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), *groups, "--amd", "599.ux",
                                 "--drift", "199.ux", "--drift", "299.ux:199.ux",
                                 "--out", str(tmp_path / "f3"), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["dofs_with_mass"] == 15               # ux, uy, rz of five diaphragms
    assert np.allclose(out["frequencies_hz"], out["opensees_frequencies_hz"], rtol=1e-6)
    corner = ('\n[[quantities]]\nname = "corner_drift_1"\nkind = "drift"\n'
              'combination = { "199.ux" = 1.0, "199.rz" = 2.2 }\nthreshold = 0.02\n')
    text = (tmp_path / "f3.toml").read_text().replace("dt = 0.01 ", "dt = 0.005 ")
    (tmp_path / "f3.toml").write_text(text + corner)
    p = load_problem(tmp_path / "f3.toml")
    run = simulate(p, Controller.of(p, "passive"), "elcentro", duration=10.0,
                   cases=("uncontrolled",))
    ag = run["ground_acceleration"].values.reshape(-1)
    exec(compile(path.read_text(), str(path), "exec"), {})
    U = newmark(ops, ag, p.dt, (p.structure.damping.mass, p.structure.damping.stiffness),
                 "Transformation",
                 lambda: np.array([ops.nodeDisp(n, 1) for n in (199, 299, 101)]))
    assert list(run["dof"].values[:3]) == ["199.ux", "199.uy", "199.rz"]   # labelled DOFs
    theirs = {"drift_1": U[:, 0], "drift_2": U[:, 1] - U[:, 0], "corner_drift_1": U[:, 2]}
    for k, v in theirs.items():
        a, b = np.max(np.abs(run[k].values)), np.max(np.abs(v))
        assert abs(a - b) <= 0.005 * b, (k, a, b)


def test_a_label_that_names_no_dof_leaves_no_file(tmp_path):
    """The imported problem is read back before its files are put in place."""
    path = script(tmp_path / "f.py", storeys=2)
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", "k_1=1-3",
                                 "--sensor", "201.uz", "--out", str(tmp_path / "b")])
    assert r.exit_code == 2 and "201.uz" in r.stderr and r.stderr.count("\n") == 1, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.py"]


def test_braces_and_two_directions_import_as_the_problem_file_says(tmp_path):
    """`--actuator NAME=LABEL*COEF+…` writes [[actuators]] with its location and a force
    quantity; `--ground ux,uy` two directions, the second with its own excitation."""
    from rbrc_cosim import load_problem
    from tests.opensees_frame import braced_torsional_problem
    p = load_problem(braced_torsional_problem(tmp_path, CliRunner(), cli))
    assert p.directions == ["ux", "uy"] and set(p.excitations) == {"uy"}
    assert p.actuator_names == ["amd", "brace_s", "brace_n"]
    assert p.actuators[0].location == {"199.ux": 1.0, "199.rz": 2.2}
    assert {q.actuator for q in p.quantities if q.kind == "actuator-force"} == {
        "brace_s", "brace_n"}
    # the influence of uy is 1 on the diaphragms' uy and nothing else
    R = p.structure.model.R
    labels = p.structure.model.kept_labels
    assert np.array_equal(R[:, 1], [1.0 if lab.endswith(".uy") else 0.0 for lab in labels])


@pytest.mark.parametrize("option,needle", [
    ("--actuator=b=199.ux*zero", "finite nonzero coefficient"),
    ("--actuator=b=999.ux", "no DOF '999.ux'"),
    ("--actuator=199.ux", "NAME=LABEL"),
    ("--ground=ux,ux", "distinct directions"),
    ("--ground=ux,uq", "no DOF label ends in .uq"),
])
def test_a_bad_actuator_or_direction_is_one_line_and_no_file(tmp_path, option, needle):
    from tests.opensees_frame import torsional_groups, torsional_script
    path = torsional_script(tmp_path / "f.py")
    groups = [f"--group={k}={v}" for k, v in torsional_groups().items()]
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), *groups, option,
                                 "--out", str(tmp_path / "b")])
    assert r.exit_code == 2 and needle in r.stderr and r.stderr.count("\n") == 1, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.py"]


def test_a_child_that_keeps_the_scripts_stderr_open_does_not_hold_the_import(tmp_path):
    """The script forks a process that sleeps 60 s with the script's stderr open: the
    import still ends when the script does (its stderr goes to a file, not a pipe that
    the child would hold open) and the child goes with the script's process group."""
    import time
    from tests.opensees_frame import script as write
    pidfile = tmp_path / "child.pid"
    extra = ("import os, sys, time\n"
             "pid = os.fork()\n"
             "if pid == 0:\n"
             "    time.sleep(60)\n"
             "    os._exit(0)\n"
             f"open({str(pidfile)!r}, 'w').write(str(pid))\n")
    path = write(tmp_path / "forks.py", storeys=2, extra=extra)
    t0 = time.monotonic()
    r = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", "k_1=1-3",
                                 "--sensor", "201.ux", "--out", str(tmp_path / "f")])
    assert r.exit_code == 0, r.output
    assert time.monotonic() - t0 < 40
    child = int(pidfile.read_text())
    for _ in range(50):
        stat = Path(f"/proc/{child}/stat")
        if not stat.exists() or stat.read_text().split()[2] == "Z":
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"the script's child {child} outlived the import")
