"""Identification-only inputs (issue 24): a bare building (no AMD, controllers or
quantities) with floor accelerometers, generated, co-simulated without a controller and
identified from its record, with no command column needed; and the commands that need
quantities or a controller refuse it in one line."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.loading import parse_problem


def test_the_bare_generator_writes_chosen_sensors_and_no_quantities():
    text = shear_building_toml(ShearBuildingSpec(3, amd=False, sensor_kind="acceleration",
                                                 sensor_floors=(1, 3)))
    p = parse_problem(text, "bare")
    assert p.amd is None and not p.controllers and not p.quantities
    assert [(s.name, s.kind, s.floor) for s in p.sensors] == [
        ("a_1", "acceleration", 1), ("a_3", "acceleration", 3)]
    # with an AMD the controllers' roof displacement is kept beside the chosen sensors
    q = parse_problem(shear_building_toml(ShearBuildingSpec(
        3, sensor_kind="acceleration", sensor_floors=(1,))), "amd")
    assert [s.name for s in q.sensors] == ["a_1", "x_roof"]


@pytest.mark.parametrize("args, message", [
    (["--floors", "0"], "distinct floors from 1 to 3"),
    (["--floors", "1,1"], "distinct floors"),
    (["--floors", "a"], "separated by commas"),
])
def test_bad_sensor_floors(args, message):
    r = CliRunner().invoke(cli, ["example", "new", "shear-building", "--storeys", "3", *args])
    assert r.exit_code == 2 and message in r.output


def test_a_bare_building_is_identified_from_its_record(tmp_path):
    runner = CliRunner()
    r = runner.invoke(cli, ["example", "new", "shear-building", "--storeys", "3", "--bare",
                            "--sensors", "acceleration", "--floors", "1,2,3"])
    assert r.exit_code == 0, r.output
    prob = tmp_path / "bare.toml"
    prob.write_text(r.stdout)
    run = tmp_path / "run.nc"
    r = runner.invoke(cli, ["simulate", str(prob), "-e", "white", "--duration", "10",
                            "--seed", "3", "--out", str(run)])
    assert r.exit_code == 0, r.output             # no --controller: nothing feeds back
    post = tmp_path / "post.nc"
    r = runner.invoke(cli, ["identify", str(run), "--problem", str(prob), "--case",
                            "uncontrolled", "--steps", "300", "--out", str(post), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    p = parse_problem(prob.read_text(), "bare")
    for name in ("k_1", "k_2", "k_3"):
        v = d["parameters"][name]
        assert abs(v["mean"] - p.parameters[name].actual) < 4 * v["sd"] + 1e-3 * v["mean"]
    for cmd in (["evaluate", str(prob)], ["design", str(prob), "-c", "C0"],
                ["validate", str(prob), "--out", str(tmp_path / "v.nc")]):
        r = runner.invoke(cli, cmd)
        assert r.exit_code == 2 and "\n" not in r.output.strip(), (cmd, r.output)
    assert np.isfinite(d["map"]["log_posterior"])
