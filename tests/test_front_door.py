"""The Python front door (issue 25): every verb is importable from ``rbrc_cosim`` on first
use, documents its Parameters and Returns, and gives the CLI's numbers from Python
objects; importing the package stays cheap (no numpy)."""
import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from identification.settings import Emcee


# the value types (a controller, a sampler's settings) are not verbs: they return nothing
@pytest.mark.parametrize("name", sorted(set(r.VERBS) - {"Controller", "Emcee", "Tmcmc"}))
def test_every_verb_documents_parameters_and_returns(name):
    doc = getattr(r, name).__doc__ or ""
    assert "Parameters" in doc and "Returns" in doc, name
    assert "Raises\n" in doc and "Examples\n" in doc, name


@pytest.mark.parametrize("name", sorted(r.VERBS))
def test_every_verbs_example_runs(name):
    """The examples that are not marked +SKIP (the slow ones) run and print what they say."""
    import doctest
    finder, runner = doctest.DocTestFinder(recurse=False), doctest.DocTestRunner()
    for t in finder.find(getattr(r, name), name, globs={}):
        runner.run(t)
    assert runner.failures == 0, name


def test_importing_the_package_imports_no_numpy():
    code = "import sys, rbrc_cosim; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out


def test_evaluate_from_python_equals_the_cli():
    p = r.load_problem("four-storey")
    got = r.evaluate(p, r.Controller.of(p, "C3")).to_dict()
    cli_out = json.loads(CliRunner().invoke(cli, ["evaluate", "four-storey", "-c", "C3",
                                                  "--json"]).stdout)
    assert got["pf_conditional"] == cli_out["pf_conditional"]
    assert got["pf_robust"] == cli_out["pf_robust"]


def test_an_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        r.nonsense


def test_redesign_from_python_equals_the_cli(tmp_path):
    """A posterior made here, redesigned from the Dataset in Python and from its file by
    the CLI: the same gains."""
    runner = CliRunner()
    run, post = tmp_path / "run.nc", tmp_path / "post.nc"
    assert runner.invoke(cli, ["simulate", "four-storey", "-c", "C2", "-e", "white",
                               "--duration", "5", "--seed", "1", "--out", str(run)]).exit_code == 0
    assert runner.invoke(cli, ["identify", str(run), "--problem", "four-storey", "--steps",
                               "60", "--out", str(post)]).exit_code == 0
    out = runner.invoke(cli, ["redesign", "four-storey", "--posterior", str(post), "-c", "C2",
                              "--draws", "20", "--out", str(tmp_path / "d.nc"), "--json"])
    assert out.exit_code == 0, out.output
    from identification import load_posterior
    p = r.load_problem("four-storey")
    d = r.redesign(p, "C2", load_posterior(post, p), n_draws=20)
    assert d.to_dict()["gains"] == json.loads(out.stdout)["gains"]


def test_identify_takes_simulate_s_dataset(tmp_path):
    """A run record in memory or its file: the same posterior draws."""
    import numpy as np
    p = r.load_problem("four-storey")
    ds = r.simulate(p, r.Controller.of(p, "C2"), "white", duration=5, seed=1,
                    cases=("controlled",))
    path = tmp_path / "run.nc"
    from rbrc_cosim.io.records import save_dataset
    save_dataset(ds, path)
    a = r.identify(p, ds, sampler=Emcee(steps=40), seed=2)
    b = r.identify(p, path, sampler=Emcee(steps=40), seed=2)
    np.testing.assert_array_equal(a.posterior["k_1"].values, b.posterior["k_1"].values)


COMMAND_VERBS = {
    ("design",): ["design", "design_classical"], ("evaluate",): ["evaluate"],
    ("simulate",): ["simulate"], ("identify",): ["identify"], ("redesign",): ["redesign"],
    ("validate",): ["validate", "validate_subset"], ("calibrate",): ["calibrate"],
    ("fragility",): ["fragility"], ("benchmark",): ["benchmark"], ("select",): ["select"],
    ("export", "controller"): ["export_controller"], ("plot",): ["plot"],
    ("import", "opensees"): ["import_opensees"],
}


@pytest.mark.parametrize("path", sorted(COMMAND_VERBS), ids=" ".join)
def test_every_command_calls_its_public_verb(path):
    """The CLI is a thin layer: each command's own code imports the public verb from the
    module that ``rbrc_cosim`` takes it from, so there is one implementation."""
    import inspect
    cmd = cli
    for name in path:
        cmd = cmd.commands[name]
    src = inspect.getsource(cmd.callback)
    for verb in COMMAND_VERBS[path]:
        module = r.VERBS[verb]
        assert f"from {module} import" in src and verb in src, (path, verb, module)


def test_dir_and_the_stub_list_every_verb():
    """Tab completion (``dir``) and type checkers (``__init__.pyi``, shipped with
    ``py.typed``) see every verb, each from the module ``__getattr__`` takes it from."""
    import ast
    from importlib.resources import files
    names = dir(r)
    assert set(r.VERBS) <= set(names) and "load_problem" in names
    root = files("rbrc_cosim")
    assert root.joinpath("py.typed").is_file()
    stub = ast.parse(root.joinpath("__init__.pyi").read_text())
    imported = {a.asname: node.module for node in stub.body
                if isinstance(node, ast.ImportFrom) for a in node.names}
    assert {k: v for k, v in imported.items() if k in r.VERBS} == r.VERBS
    assert set(imported) == set(r.VERBS) | {"Problem", "load_problem",
                                                      "ProblemError"}
