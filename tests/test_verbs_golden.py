"""Every pinned command, called as a Python verb (``import rbrc_cosim as r``) without the
CLI, gives the numbers of its golden ``--json`` output (tests/golden, the tolerances of
tests/golden_cases.py): the library is the front door, the CLI a thin layer over it."""

import re

import pytest

import rbrc_cosim as r
from identification.settings import Emcee, Tmcmc
from rbrc_cosim.analysis.run_report import RunReport
from rbrc_cosim.analysis.validation import ValidationReport
from rbrc_cosim.cli.format import finite
from tests.opensees_frame import opensees_works

from .golden_cases import GOLDEN, differences


def same(name: str, obj: dict, tmp: str = "") -> None:
    diffs = differences(name, finite(obj), tmp)
    assert not diffs, "\n".join(diffs)


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


@pytest.fixture(scope="module")
def c2_design(ex1):
    return r.design(ex1, "C2")


def test_evaluate(ex1):
    same("evaluate_c3", r.evaluate(ex1, r.Controller.of(ex1, "C3"), "nominal").to_dict())
    given = r.Controller.of(ex1, "C3", [1300.0, -2480.0, 1240.0])
    same("evaluate_actual_given", r.evaluate(ex1, given, "actual").to_dict())
    amd = r.load_problem("amd-benchmark")
    same("evaluate_amd_c2", r.evaluate(amd, r.Controller.of(amd, "C2"), "nominal").to_dict())


def test_design_and_its_evaluation(ex1, c2_design, tmp_path):
    """The design, then its record read back (as `rbrc evaluate --design` reads it)."""
    from rbrc_cosim.designer.record import design_dataset
    from rbrc_cosim.io.records import save_dataset
    same("design_c2", c2_design.to_dict())
    path = save_dataset(design_dataset(c2_design), tmp_path / "c2.nc")
    back = r.read_controller(path, ex1)
    same("evaluate_design", r.evaluate(ex1, back, "nominal").to_dict(), str(tmp_path))


def test_simulate(ex1, c2_design):
    ds = r.simulate(ex1, c2_design.controller, "white", duration=3.0, seed=4)
    same("simulate_white", RunReport.of(ex1, c2_design.controller, ds, excitation="white",
                                        structure="actual", seed=4).to_dict())
    amd = r.load_problem("amd-benchmark")
    ctl = r.Controller.of(amd, "C2")
    ds = r.simulate(amd, ctl, "elcentro", duration=0.5, structure="nominal")
    same("simulate_amd", RunReport.of(amd, ctl, ds, excitation="elcentro",
                                      structure="nominal", seed=0).to_dict())


def test_identify_from_a_dataset(ex1, c2_design):
    """From the Dataset simulate returns, no file between them."""
    ds = r.simulate(ex1, c2_design.controller, "white", duration=3.0, seed=4)
    same("identify", r.identify(ex1, ds, sampler=Emcee(walkers=16, steps=40), seed=1).to_dict())


def test_redesign(ex1):
    d = r.redesign(ex1, "C2", str(GOLDEN / "posterior.nc"), n_draws=8)
    same("redesign", d.to_dict())


def test_validate(ex1):
    ctl = r.Controller.of(ex1, "C2", [60.0])
    ds = r.validate(ex1, ctl, samples=6, duration=2.0, warmup=1.0, workers=0,
                    lyapunov_samples=50)
    same("validate", ValidationReport.of(ds, ex1, ctl, "prior").to_dict())


def test_benchmark(ex1):
    amd = r.load_problem("amd-benchmark")
    same("benchmark_c1", r.benchmark(amd, r.Controller.of(amd, "C1"), duration=5.0).to_dict())


# the verbs without a golden: the same numbers from Python as from the CLI's --json

def cli_json(*argv):
    import json

    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    res = CliRunner().invoke(cli, [*argv, "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def drop(d, *keys):
    """``d`` as JSON reads it back, without the volatile fields (at any depth)."""
    import json
    skip = set(keys) | {"seconds", "out", "png", "rrd"}

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if k not in skip}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x
    return clean(json.loads(json.dumps(finite(d))))


def test_design_classical_from_python_equals_the_cli(ex1, tmp_path):
    pytest.importorskip("control")
    d = r.design_classical(ex1, "C2", "lqg")
    got = cli_json("design", "four-storey", "-c", "C2", "--method", "lqg", "--out",
                   str(tmp_path / "l.nc"))
    assert drop(d.to_dict()) == drop(got)


def test_fragility_from_python_equals_the_cli(ex1, tmp_path):
    import numpy as np

    from rbrc_cosim.analysis.fragility import report
    ctl = r.Controller.of(ex1, "C3")
    ds = r.fragility(ex1, [ctl], ["C3"], intensities=np.array([0.1, 0.35, 0.6]),
                     records=["elcentro"], samples=2, seed=0)
    got = cli_json("fragility", "four-storey", "-c", "C3", "--records", "elcentro",
                   "--intensity", "0.1:0.6:3", "--samples", "2", "--workers", "0",
                   "--out", str(tmp_path / "f.nc"))
    assert drop(report(ds)) == drop(got)


def test_export_controller_from_python_equals_the_cli(ex1, tmp_path):
    """The same FMU, byte for byte (the build is reproducible)."""
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    a = r.export_controller(ex1, r.Controller.of(ex1, "C3"), tmp_path / "a.fmu")
    res = CliRunner().invoke(cli, ["export", "controller", "four-storey", "-c", "C3",
                                   "--out", str(tmp_path / "b.fmu")])
    assert res.exit_code == 0, res.output
    assert a.read_bytes() == (tmp_path / "b.fmu").read_bytes()


@pytest.mark.slow
def test_select_and_subset_from_python_equal_the_cli(ex1, tmp_path):
    from rbrc_cosim.analysis.subset_validation import subset_report
    ds = r.simulate(ex1, r.Controller.of(ex1, "C3"), "white", duration=3.0, seed=2)
    from rbrc_cosim.io.records import save_dataset
    run = save_dataset(ds, tmp_path / "run.nc")
    from rbrc_cosim.model.loading import builtin_text
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(builtin_text("four-storey"))
    b.write_text(builtin_text("four-storey").replace("cov = 0.20", "cov = 0.30"))
    res = r.select([r.load_problem(a), r.load_problem(b)], [str(run)],
                   sampler=Tmcmc(samples=200), seed=0)
    got = cli_json("select", str(run), "--problem", str(a), "--problem", str(b),
                   "--samples", "200")
    mine = {"classes": [c.to_dict() for c in res],
            "most_probable": max(res, key=lambda c: c.probability).name}
    assert drop(mine) == drop(got)
    ctl = r.Controller.of(ex1, "C2", [60.0])
    sub = r.validate_subset(ex1, ctl, per_level=100, duration=2.0, warmup=1.0, seed=0)
    got = cli_json("validate", "four-storey", "-c", "C2", "--gains", "60", "--method",
                   "subset", "--per-level", "100", "--duration", "2", "--warmup", "1",
                   "--workers", "0", "--out", str(tmp_path / "s.nc"))
    assert drop(subset_report(sub)) == drop(got)


def test_calibrate_from_python_equals_the_cli(tmp_path):
    from rbrc_cosim.analysis.calibration import report
    from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
    path = tmp_path / "b1.toml"
    path.write_text(shear_building_toml(ShearBuildingSpec(1)))
    p = r.load_problem(path)
    ds = r.calibrate(p, r.Controller.of(p, "C0"), replications=3,
                     sampler=Emcee(walkers=8, steps=60), duration=5.0, seed=4)
    got = cli_json("calibrate", str(path), "-c", "C0", "--replications", "3", "--workers",
                   "0", "--walkers", "8", "--steps", "60", "--duration", "5", "--seed", "4",
                   "--out", str(tmp_path / "sbc.nc"))
    assert drop(report(ds)) == drop(got)


def test_plot_from_python_equals_the_cli(ex1, tmp_path):
    """The same picture, pixel for pixel."""
    import matplotlib.image as mpimg
    import numpy as np
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    from rbrc_cosim.io.records import save_dataset
    run = save_dataset(r.simulate(ex1, r.Controller.of(ex1, "C3"), "white", duration=2.0),
                       tmp_path / "run.nc")
    r.plot(str(run), tmp_path / "a.png", quantities=["drift_1"])
    res = CliRunner().invoke(cli, ["plot", str(run), "--quantities", "drift_1", "--out",
                                   str(tmp_path / "b.png")])
    assert res.exit_code == 0, res.output
    a, b = (mpimg.imread(tmp_path / f) for f in ("a.png", "b.png"))
    assert a.shape == b.shape and np.array_equal(a, b) and a.std() > 0.01


def test_import_opensees_from_python_equals_the_cli(tmp_path):
    if (why := opensees_works()) is not None:
        pytest.skip(f"openseespy does not import here: {why}")
    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    from tests.opensees_frame import script
    path = script(tmp_path / "f.py", storeys=3)
    imp = r.import_opensees(path, tmp_path / "a", {"k_1": "1-3"}, sensors=("301.ux",))
    res = CliRunner().invoke(cli, ["import", "opensees", str(path), "--group", "k_1=1-3",
                                   "--sensor", "301.ux", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output
    a, b = imp.toml.read_text(), (tmp_path / "b.toml").read_text()
    assert re.sub(r'\ba-([0-9a-f]{12})', r'b-\1', a).replace('"a (', '"b (') == b
