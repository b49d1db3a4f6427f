"""The built-in plant is a [plant] system the model layer writes
(:func:`rbrc_cosim.model.builtin_plant.builtin_system`), and `rbrc export plant` writes it
out: appended to the problem file, that section gives the same run record as the problem
without it, for every kind of built-in plant (an ideal or hydraulic AMD, a filtered
accelerometer, a yielding building, a linear structure with braces, a brace with its own
hydraulic actuator)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.loading import builtin_text, load_problem, parse_problem
from rbrc_cosim.model.system import PlantSystem, QuantityVariable
from rbrc_cosim.reliability.discrete import Layout

from .test_cosim import FILTERED_SENSOR, HYDRAULIC
from .test_several_actuators import BRACES, CONTROLLERS, GAINS, PUMPED, linear_text

RECORDED = ("floor_displacement", "floor_acceleration", "measurement", "command",
            "control_force")


def exported(tmp_path, problem_file):
    out = tmp_path / "plant.toml"
    r = CliRunner().invoke(cli, ["export", "plant", str(problem_file), "--out", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    assert info["out"] == str(out) and "structure" in info["components"]
    return out.read_text()


def same_runs(problem, with_plant, controller):
    """The run records of the problem and of the problem with its exported [plant]: the
    same to rounding in every recorded variable and quantity."""
    a = simulate(problem, controller, "white", duration=4.0, seed=4, structure="nominal",
                 cases=("passive", "controlled"))
    b = simulate(with_plant, controller, "white", duration=4.0, seed=4, structure="nominal",
                 cases=("passive", "controlled"))
    assert problem.plant is None and with_plant.plant is not None
    names = [v for v in RECORDED if v in a] + [q.name for q in problem.quantities]
    for v in names + [v for v in ("restoring_force", "hysteretic_energy") if v in a]:
        x, y = a[v].values, b[v].values
        assert np.array_equal(np.isnan(x), np.isnan(y)), v
        scale = np.nanmax(np.abs(x)) if np.isfinite(x).any() else 0.0
        assert np.nanmax(np.abs(x - y), initial=0.0) <= 1e-12 * scale, v
    return a, b


def _four_storey_variant(tmp_path, name, text):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("variant", ["ideal", "hydraulic-filtered", "hysteretic"])
def test_the_exported_shear_building_plant_gives_the_same_run(tmp_path, variant):
    if variant == "ideal":
        text, ctl = builtin_text("four-storey"), "C3"
    elif variant == "hysteretic":
        text, ctl = builtin_text("four-storey-hysteretic"), "C3"
    else:
        text = builtin_text("four-storey")
        start, end = text.index("[actuator]"), text.index("[excitation]")
        text, ctl = text[:start] + HYDRAULIC + "\n" + text[end:] + FILTERED_SENSOR, "CA"
    path = _four_storey_variant(tmp_path, variant, text)
    plant = exported(tmp_path, path)
    p = load_problem(path)
    with_plant = parse_problem(text + "\n" + plant, "with-plant")
    c = Controller.of(p, ctl)
    a, _ = same_runs(p, with_plant, c)
    assert np.nanmax(np.abs(a["command"].sel(case="controlled").values)) > 0
    if variant == "hysteretic":
        assert "[plant.hysteresis]" in plant
    if variant == "hydraulic-filtered":
        assert 'fmu = "builtin:HydraulicActuator"' in plant and "filter-a_4-0" in plant


@pytest.mark.parametrize("extra", ["braces", "pumped"])
def test_the_exported_linear_structure_plant_gives_the_same_run(tmp_path, extra):
    """Example 1 as a linear structure with two braces (a brace's force κu is an output
    row of the structure's state-space FMU) and the AMD; with one brace's own hydraulic
    actuator."""
    text = linear_text(tmp_path) + (BRACES if extra == "braces" else PUMPED) + CONTROLLERS
    path = _four_storey_variant(tmp_path, extra, text)
    plant = exported(tmp_path, path)
    p = load_problem(path)
    with_plant = load_problem(_four_storey_variant(tmp_path, "with-plant", text + "\n" + plant))
    c = Controller("MIMO", Layout.of(p, "MIMO"), GAINS["MIMO"])
    a, _ = same_runs(p, with_plant, c)
    forces = [q.name for q in p.quantities if q.kind == "actuator-force"]
    assert forces and all(np.abs(a[f].sel(case="controlled").values).max() > 0 for f in forces)


def test_a_plant_problem_is_not_exported_again(tmp_path):
    text = builtin_text("four-storey")
    path = tmp_path / "p.toml"
    path.write_text(text)
    (tmp_path / "q.toml").write_text(text + "\n" + exported(tmp_path, path))
    r = CliRunner().invoke(cli, ["export", "plant", str(tmp_path / "q.toml"), "--out",
                                 str(tmp_path / "again.toml")])
    assert r.exit_code == 2 and "already has a [plant]" in r.stderr
    assert "Traceback" not in r.output and not (tmp_path / "again.toml").exists()


def test_a_quantity_is_a_variable_or_terms():
    assert QuantityVariable(variable="a.x", minus="a.y").coefficients() == {"a.x": 1.0,
                                                                           "a.y": -1.0}
    assert QuantityVariable(terms={"a.x": 0.5, "a.y": 2.0}).coefficients() == {
        "a.x": 0.5, "a.y": 2.0}
    for bad, word in (({"variable": "a.x", "terms": {"a.y": 1.0}}, "not both"),
                      ({}, "not both"),
                      ({"terms": {"a.y": 1.0}, "minus": "a.z"}, "coefficient of -1"),
                      ({"terms": {"a.y": float("nan")}}, "finite")):
        with pytest.raises(ValueError, match=word):
            QuantityVariable(**bad)


def test_a_plant_without_command_needs_a_problem_without_actuators():
    """The command may be left out only when nothing is commanded."""
    text = builtin_text("four-storey")
    plant = """
[plant]
ground_acceleration = "structure.ag"
[plant.components.structure]
fmu = "builtin:ShearBuildingAMD_N4"
[plant.sensors]
x_1 = "structure.x_1"
x_2 = "structure.x_2"
x_3 = "structure.x_3"
x_4 = "structure.x_4"
[plant.quantities]
drift_1 = "structure.x_1"
drift_2 = "structure.x_2"
drift_3 = "structure.x_3"
drift_4 = "structure.x_4"
stroke = "structure.stroke"
fcn = "structure.x_1"
"""
    with pytest.raises((ProblemError, ValueError), match="plant.command"):
        parse_problem(text + plant, "no-command")
    assert PlantSystem(ground_acceleration="s.ag", components={"s": {"fmu": "x.fmu"}}).fed(
        "command") == {None: []}
