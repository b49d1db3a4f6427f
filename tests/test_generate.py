"""`rbrc example new shear-building`: a valid problem whose first mode has the requested
frequency and damping (checked by the eigenvalues of M, C, K, an independent route to the
closed-form ω_1 = 2√(k/M) sin(π/(4N+2)) the generator uses)."""
import math

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import modal_properties, structure_mck
from rbrc_cosim.model.loading import parse_problem


@pytest.mark.parametrize("n,hz,zeta", [(1, 2.0, 0.02), (4, 2.0, 0.02), (12, 0.8, 0.05),
                                       (40, 0.3, 0.01)])
def test_first_mode_as_asked(n, hz, zeta):
    r = CliRunner().invoke(cli, ["example", "new", "shear-building", "--storeys", str(n),
                                 "--frequency", str(hz), "--damping", str(zeta)])
    assert r.exit_code == 0, r.output
    p = parse_problem(r.stdout, f"b{n}")
    assert p.structure.storeys == n and len(p.uncertain) == 2 * n
    M, C, K, _ = structure_mck(p, parameter_values(p), with_amd=False)
    f, z = modal_properties(M, C, K)
    assert f[0] == pytest.approx(hz, rel=1e-5) and z[0] == pytest.approx(zeta, rel=1e-5)
    # the AMD tuned to the first mode by eq. (29): its frequency just below the mode's
    ks = p.amd.stiffness_per_mass
    assert 0.9 < math.sqrt(ks) / (2 * math.pi * hz) < 1.0
    drift = [q.threshold for q in p.quantities if q.kind == "drift"]
    assert drift == [pytest.approx(0.08 / n)] * n
    actual = parameter_values(p, "actual")
    k = np.array([actual[f"k_{i}"] for i in range(1, n + 1)])
    assert np.all(k > 0) and not np.allclose(k, p.parameters["k_1"].nominal)


def test_generated_problem_designs_and_beats_the_passive_amd(tmp_path):
    path = tmp_path / "b3.toml"
    r = CliRunner().invoke(cli, ["example", "new", "shear-building", "--storeys", "3"])
    path.write_text(r.stdout)
    import json
    passive = json.loads(CliRunner().invoke(cli, ["evaluate", str(path), "-c", "passive",
                                                  "--json"]).stdout)
    d = json.loads(CliRunner().invoke(cli, ["design", str(path), "-c", "C4", "--starts",
                                            "1", "--json"]).stdout)
    assert 0 < d["pf_robust"] < passive["pf_robust"] < 1


@pytest.mark.parametrize("args,words", [
    (["--storeys", "0"], ["--storeys"]), (["--storeys", "4", "--frequency", "0"],
                                          ["--frequency"]),
    (["--storeys", "4", "--damping", "1.5"], ["--damping"]),
    (["--storeys", "4", "--mass-ratio", "-0.1"], ["--mass-ratio"]),
    (["--storeys", "4", "--cov-stiffness", "2"], ["--cov-stiffness"]),
    (["--storeys", "4", "--drift-threshold", "0"], ["--drift-threshold"]), ([], ["--storeys"])])
def test_bad_generator_options(args, words):
    r = CliRunner().invoke(cli, ["example", "new", "shear-building", *args])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1
    for w in words:
        assert w in r.stderr, r.stderr


def test_an_identification_only_building_needs_no_hand_editing(tmp_path):
    """``--no-amd`` writes the bare building (issue 24's fifth report): no AMD, actuator,
    controllers or control quantities, the same structure and priors as with the AMD;
    a lab record with no command column (nothing commands a bare building) is then
    identified as it is."""
    r = CliRunner().invoke(cli, ["example", "new", "shear-building", "--storeys", "3",
                                 "--no-amd"])
    assert r.exit_code == 0, r.output
    bare = parse_problem(r.output, "bare")
    full = parse_problem(CliRunner().invoke(cli, ["example", "new", "shear-building",
                                                  "--storeys", "3"]).output, "full")
    assert bare.amd is None and not bare.controllers
    assert not bare.quantities             # nothing to evaluate: only to identify
    assert bare.parameters == full.parameters and bare.structure == full.structure
    problem = tmp_path / "bare.toml"
    problem.write_text(r.output)
    rng = np.random.default_rng(0)
    t = np.arange(1000) * 0.01
    (tmp_path / "lab.csv").write_text("t,table,roof\n" + "\n".join(
        f"{a:.6f},{b:.6g},{c:.6g}" for a, b, c in
        zip(t, rng.standard_normal(1000), 1e-3 * rng.standard_normal(1000))) + "\n")
    (tmp_path / "lab.columns.toml").write_text(
        'time = "t"\n[columns]\nground_acceleration = "table"\nx_roof = "roof"\n')
    r = CliRunner().invoke(cli, ["identify", str(tmp_path / "lab.csv"), "--problem",
                                 str(problem), "--steps", "20", "--walkers", "12",
                                 "--out", str(tmp_path / "p.nc")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.nc").is_file() and "Traceback" not in r.stderr
