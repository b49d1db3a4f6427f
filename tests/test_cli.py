"""The command line: contracts of --json and clear errors with exit code 2."""
import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.model.loading import builtin_text

from .golden_cases import differences


def run(*args):
    r = CliRunner().invoke(cli, list(args))
    return r.exit_code, r.output


def test_evaluate_json_contract():
    code, out = run("evaluate", "four-storey", "--controller", "C3", "--json")
    assert code == 0
    d = json.loads(out)
    assert set(d["quantities"]) == {"drift_1", "drift_2", "drift_3", "drift_4", "stroke", "fcn"}
    for q in d["quantities"].values():
        assert set(q) >= {"sigma", "sigma_rate", "threshold", "crossing_rate"}
    assert d["quantities"]["fcn"]["threshold"] == pytest.approx(98.0665)
    assert d["stable"] is True and 0 < d["pf_conditional"] < d["pf_robust"] < 1


def test_evaluate_unstable_gains():
    code, out = run("evaluate", "four-storey", "-c", "C2", "--gains", "50000", "--json")
    d = json.loads(out)
    assert code == 0 and d["stable"] is False and d["pf_conditional"] == 1.0


def test_noise_std_override_changes_the_answer():
    a = json.loads(run("evaluate", "four-storey", "-c", "C3", "--json")[1])
    b = json.loads(run("evaluate", "four-storey", "-c", "C3", "--json", "--noise-std", "1e-3")[1])
    assert b["quantities"]["fcn"]["sigma_rate"] > a["quantities"]["fcn"]["sigma_rate"]


def test_design_json_contract(tmp_path):
    out = tmp_path / "d.nc"
    code, text = run("design", "four-storey", "-c", "C2", "--json", "--out", str(out))
    assert code == 0, text
    d = json.loads(text)
    assert set(d) >= {"gains", "pf_robust", "design_point", "seconds"}
    assert len(d["gains"]) == 1 and len(d["gains"][0]) == 1
    assert set(d["design_point"]) == {f"k_{i}" for i in range(1, 5)} | {f"c_{i}" for i in range(1, 5)}
    code, text = run("evaluate", "four-storey", "--design", str(out), "--json")
    assert json.loads(text)["pf_robust"] == pytest.approx(d["pf_robust"], rel=1e-6)


def test_example_show_is_the_shipped_file():
    code, out = run("example", "show", "four-storey")
    assert code == 0 and out == builtin_text("four-storey")


def _bad_problem(tmp_path, old, new):
    text = builtin_text("four-storey")
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    return str(p)


@pytest.mark.parametrize("old,new,words", [
    ("nominal = 1309.3", "nominal = -5.0", ["parameters.k_1.nominal", "-5.0", "> 0"]),
    ("nominal = 1309.3", "nominal = nan", ["nominal", "finite"]),
    ("stiffness_per_mass = 160.0", "stiffness_per_mass = -160.0",
     ["amd.stiffness_per_mass", "-160.0", "> 0"]),
    ('kind = "displacement"', 'kind = "strain"', ["sensors.0.kind", "strain", "displacement"]),
    ("dt = 0.01", "dt = 0.01 0.02", ["not valid TOML"]),
    ('"k_3", "k_4"]', '"k_3", "k_9"]', ["k_9", "parameters"]),
])
def test_bad_problem_files(tmp_path, old, new, words):
    code, out = run("evaluate", _bad_problem(tmp_path, old, new), "-c", "C3")
    assert code == 2
    for w in words:
        assert w in out, out


@pytest.mark.parametrize("args,words", [
    (["-c", "C9"], ["unknown controller 'C9'", "C3"]),
    (["-c", "C3", "--gains", "1,2"], ["3 free gains", "got 2"]),
    (["-c", "C3", "--gains", "1,x,2"], ["comma-separated"]),
    (["-c", "C3", "--theta", "median"], ["--theta", "median"]),
    (["-c", "C3", "--noise-std", "-1"], ["--noise-std"]),
])
def test_bad_options(args, words):
    code, out = run("evaluate", "four-storey", *args)
    assert code == 2
    for w in words:
        assert w in out, out


def test_missing_problem_file_exit_code_2_without_traceback():
    r = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", "evaluate", "nope.toml", "-c", "C3"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "nope.toml" in r.stderr


def test_benchmark_json_contract_and_bad_duration():
    """`rbrc benchmark`: J1–J10, J1–J5's standard errors and their stationary design-model
    values (short stochastic record, the two records in full); a bad --duration is exit 2."""
    code, out = run("benchmark", "amd-benchmark", "-c", "C1", "--duration", "5", "--json")
    assert code == 0, out
    d = json.loads(out)
    assert not differences("benchmark_c1", d)        # as before the move into layers
    assert {f"J{i}" for i in range(1, 11)} <= set(d) and d["stable"] is True
    assert 0.99 < d["spectral_radius"] < 1 and d["unstable_frequency"] is None
    assert 0 <= d["command_at_limit"] < 0.05      # the paper's gains, in its units
    assert set(d["standard_errors"]) == set(d["stationary"]) == {f"J{i}" for i in range(1, 6)}
    assert all(v > 0 for v in d["standard_errors"].values())
    code, out = run("benchmark", "amd-benchmark", "-c", "C1", "--duration", "-1")
    assert code == 2 and "--duration" in out
