"""Every pinned command, called as a Python verb (``import rbrc_cosim as r``) without the
CLI, gives the numbers of its golden ``--json`` output (tests/golden, the tolerances of
tests/golden_cases.py): the library is the front door, the CLI a thin layer over it."""

import pytest

import rbrc_cosim as r
from rbrc_cosim.analysis.run_report import RunReport
from rbrc_cosim.analysis.validation import ValidationReport
from rbrc_cosim.cli.format import finite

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
    same("identify", r.identify(ex1, ds, walkers=16, steps=40, seed=1).to_dict())


def test_redesign(ex1):
    d = r.redesign(ex1, "C2", str(GOLDEN / "posterior.nc"), draws=8)
    same("redesign", d.to_dict())


def test_validate(ex1):
    ctl = r.Controller.of(ex1, "C2", [60.0])
    ds = r.validate(ex1, ctl, samples=6, duration=2.0, warmup=1.0, workers=0,
                    lyapunov_samples=50)
    same("validate", ValidationReport.of(ds, ex1, ctl, "prior").to_dict())
