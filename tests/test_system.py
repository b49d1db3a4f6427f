"""The evaluation plant as a system of FMUs ([plant], TOML or SSP) stepped by the general
master, against the built-in loop on the same FMUs and against the exact ZOH of the
closed loop; its checks of what a system file can get wrong."""
import json
import math
import shutil
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.master import run_system
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.cosim.system_plan import plan_system
from tests.plant_parts import builtin_parts
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.loading import builtin_text, load_problem, parse_problem
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.reliability.discrete import Layout, zoh

from .conftest import paper_gains
from .test_cosim import HYDRAULIC, numpy_closed_loop, rel_rms

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
EXAMPLE = (ROOT / "docs/examples/four-storey-system.toml.plant").read_text()
INTERFACE = EXAMPLE[EXAMPLE.index("[plant.sensors]"):]


def system_problem(tmp_path, plant=EXAMPLE, base=None, name="p.toml"):
    path = tmp_path / name
    path.write_text((base or builtin_text("four-storey")) + "\n" + plant)
    return load_problem(path)


def white(K, seed=5, dt=0.01):
    return np.random.default_rng(seed).standard_normal(K) * math.sqrt(2 * math.pi * 0.01 / dt)


@pytest.fixture(scope="module")
def c3(four_storey):
    return Controller.of(four_storey, "C3")


def test_system_of_our_fmus_equals_the_built_in_loop(four_storey, c3, tmp_path):
    sysp = system_problem(tmp_path)
    ref = simulate(four_storey, c3, "elcentro", cases=("passive", "controlled"), seed=4)
    got = simulate(sysp, c3, "elcentro", seed=4)
    assert list(got["case"].values) == ["passive", "controlled"]
    assert "uncontrolled case is not run" in got.attrs["notes"]
    for v in ("floor_displacement", "command", "control_force", "measurement", "drift_1",
              "drift_3", "stroke", "fcn"):
        scale = np.abs(ref[v].values).max() or 1.0
        assert np.abs(got[v].values - ref[v].values).max() <= 1e-12 * scale, v
    # both record the roof's absolute acceleration with the step's force applied (the
    # right limit, as the design model's q = P v + D u; the hand-written loop recorded it
    # before the command, −Δf_c / M_4 away)
    a_sys = got["floor_acceleration"].sel(case="controlled").values
    a_ref = ref["floor_acceleration"].sel(case="controlled").values
    assert np.abs(a_sys - a_ref).max() < 1e-12
    assert set(json.loads(got.attrs["fmu_sha256"])) == {"ShearBuildingAMD_N4",
                                                        "LinearStateSpace_1x1x1"}


def test_system_equals_the_exact_zoh_with_delay(four_storey, tmp_path):
    """A fractional delay (1.3 Δt, C4) through the system: the master's segments against
    the exact monolithic discretisation of the same closed loop."""
    sysp = system_problem(tmp_path)
    sysp = sysp.model_copy(update={"cosim": sysp.cosim.model_copy(update={"delay": 1.3})})
    theta = parameter_values(sysp, "actual")
    layout, gains = Layout.of(sysp, "C4"), paper_gains(sysp, "C4")
    K = 3000
    ag = white(K)
    noise = {s.name: s.noise_std * np.random.default_rng(6).standard_normal(K)
             for s in sysp.sensors}
    run = run_system(sysp, plan_system(sysp, theta, sysp.dt), Controller("C4", layout, gains),
                     ag, noise)
    drifts = np.column_stack([run.quantities[f"drift_{i}"] for i in range(1, 5)])
    ref = numpy_closed_loop(sysp, theta, True, gains, layout, ag, noise, 1.3)
    assert np.all(rel_rms(drifts, ref) < 1e-9), rel_rms(drifts, ref)


HYDRAULIC_PLANT = """
[plant]
ground_acceleration = "building.ag"
command = "actuator.u"
control_force = "actuator.fc"
substeps = SUBSTEPS

[plant.components.actuator]          # listed first: it steps first (the cycle's order)
fmu = "builtin:HydraulicActuator"
parameters = { beta = 2.0, k_a = 50.0, k_q = 500.0, V = 1.0, A = 0.1 }

[plant.components.building]
fmu = "builtin:ShearBuildingAMD_N4"
parameters = { m_1 = 1.0, m_2 = 1.0, m_3 = 1.0, m_4 = 1.0, k_1 = "k_1", k_2 = "k_2", k_3 = "k_3", k_4 = "k_4", c_1 = "c_1", c_2 = "c_2", c_3 = "c_3", c_4 = "c_4", m_amd = 0.04, k_amd = 6.4, c_amd = 0.08 }

[[plant.connections]]
from = "actuator.fc"
to = "building.fc"
[[plant.connections]]
from = "building.stroke_velocity"
to = "actuator.xdot_a"
""" + INTERFACE.replace("actuator.y_1", "actuator.fc")


def hydraulic_base():
    text = builtin_text("four-storey")
    start, end = text.index("[actuator]"), text.index("[excitation]")
    return text[:start] + HYDRAULIC + "\n" + text[end:]


def test_roof_acceleration_is_the_right_limit_of_the_exact_zoh(tmp_path):
    """The recorded roof acceleration at row k is the absolute acceleration at t_k with the
    step's force applied (the right limit). Independent route: the design model's
    continuous equation of motion, ẍ = (A v + B ag + B_c f_c)[roof] + ag, at the exact ZOH's
    state v[k] with ag[k] and the command u[k] (ideal actuator, no delay)."""
    sysp = system_problem(tmp_path)
    theta = parameter_values(sysp, "actual")
    layout, gains = Layout.of(sysp, "C3"), paper_gains(sysp, "C3")
    K = 2000
    ag = white(K, seed=8)
    noise = {s.name: np.zeros(K) for s in sysp.sensors}
    run = run_system(sysp, plan_system(sysp, theta, sysp.dt), Controller("C3", layout, gains),
                     ag, noise)
    plant = build_plant(sysp, theta)
    d = zoh(plant, sysp.dt)
    s0 = math.sqrt(sysp.excitation.S0)
    L0 = np.vstack([plant.rows[s][0] for s in layout.sensors])
    G = layout.gain_matrices(gains)[:, 0, :]
    v, hist, acc, cmd = np.zeros(plant.n), [np.zeros(1)] * G.shape[0], [], []
    roof = plant.n_wf + plant.n_dof + 3          # states: filter, displacements, velocities
    for k in range(K):
        hist = [L0 @ v] + hist[:-1]
        u = float(sum(G[p] @ hist[p] for p in range(G.shape[0])))
        xdd = plant.A[roof] @ v + plant.B[roof, 0] / s0 * ag[k] + plant.Bc[roof, 0] * u
        acc.append(xdd + ag[k])
        cmd.append(u)
        v = d.Ad @ v + d.Bd[:, 0] / s0 * ag[k] + d.Bcd[:, 0] * u
    acc = np.array(acc)
    assert np.abs(run.command - cmd).max() < 1e-9 * np.abs(cmd).max()
    assert np.abs(run.values["building.a_4"] - acc).max() < 1e-9 * np.abs(acc).max()
    # the left limit (before the step's command) is measurably different: the check can fail
    left = acc - plant.Bc[roof, 0] * np.array(cmd)
    assert np.abs(run.values["building.a_4"] - left).max() > 1e-3 * np.abs(acc).max()


def test_hydraulic_system_converges_to_the_exact_zoh(tmp_path):
    """Structure and hydraulic actuator feed each other (a cycle, no algebraic loop): the
    Gauss–Seidel coupling's error against the exact ZOH falls as h² (measured: 8.5e-3,
    2.1e-3, 5.3e-4 at 2, 4, 8 steps per Δt),
    and at the built-in loop's default number of steps it is as small as the built-in's."""
    base = hydraulic_base()
    theta_p = parse_problem(base, "h")
    theta = parameter_values(theta_p, "actual")
    layout, gains = Layout.of(theta_p, "C3"), paper_gains(theta_p, "C3")
    K = 2000
    ag = white(K)
    noise = {s.name: np.zeros(K) for s in theta_p.sensors}
    ref = numpy_closed_loop(theta_p, theta, True, gains, layout, ag, noise)
    errs = {}
    for n in (2, 4, 8):
        p = system_problem(tmp_path, HYDRAULIC_PLANT.replace("SUBSTEPS", str(n)), base,
                           f"h{n}.toml")
        run = run_system(p, plan_system(p, theta, p.dt), Controller("C3", layout, gains), ag,
                         noise)
        d = np.column_stack([run.quantities[f"drift_{i}"] for i in range(1, 5)])
        errs[n] = rel_rms(d, ref).max()
    assert errs[4] < errs[2] / 3.5 and errs[8] < errs[4] / 3.5, errs   # second order
    from rbrc_cosim.cosim.run import run_plant
    from rbrc_cosim.model.builtin_plant import default_substeps
    n = default_substeps(theta_p, theta, "controlled")
    r, bp = run_plant(theta_p, theta, "controlled", Controller("C3", layout, gains), ag, noise)
    x = np.column_stack([r.values[e] for e in bp.floors])
    e_builtin = rel_rms(np.column_stack([x[:, 0], np.diff(x, axis=1)]), ref).max()
    p = system_problem(tmp_path, HYDRAULIC_PLANT.replace("SUBSTEPS", str(n)), base, "hn.toml")
    run = run_system(p, plan_system(p, theta, p.dt), Controller("C3", layout, gains), ag, noise)
    d = np.column_stack([run.quantities[f"drift_{i}"] for i in range(1, 5)])
    assert rel_rms(d, ref).max() < 1e-3 and rel_rms(d, ref).max() < 2 * e_builtin


def ssp_archive(tmp_path, four_storey, *, extra_element="", mapping=""):
    """Example 1's plant as an SSP: FMUs under resources/, the building's parameters in an
    .ssv, the actuator's inline, a connection with a LinearTransformation (actuator gain
    2, factor 0.5), the ground acceleration through a system connector."""
    plant = builtin_parts(four_storey, parameter_values(four_storey, "actual"), "controlled")
    ssv = ('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameter'
           'Values" version="1.0" name="building"><ssv:Parameters>'
           + "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                     for k, v in plant.structure_params.items())
           + "</ssv:Parameters></ssv:ParameterSet>")
    real = '<ssc:Real/>'
    ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="ex1">
 <ssd:System name="loop">
  <ssd:Connectors><ssd:Connector name="ag" kind="input">{real}</ssd:Connector></ssd:Connectors>
  <ssd:Elements>
   <ssd:Component name="building" source="resources/building.fmu">
    <ssd:Connectors><ssd:Connector name="ag" kind="input">{real}</ssd:Connector>
     <ssd:Connector name="fc" kind="input">{real}</ssd:Connector></ssd:Connectors>
    <ssd:ParameterBindings><ssd:ParameterBinding source="resources/building.ssv"/>
    </ssd:ParameterBindings>
   </ssd:Component>
   <ssd:Component name="actuator" source="resources/actuator.fmu">
    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
     <ssv:ParameterSet version="1.0" name="gain"><ssv:Parameters>
      <ssv:Parameter name="D[1,1]"><ssv:Real value="2.0"/></ssv:Parameter>
     </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>{mapping}</ssd:ParameterBinding>
    </ssd:ParameterBindings>
   </ssd:Component>{extra_element}
  </ssd:Elements>
  <ssd:Connections>
   <ssd:Connection startConnector="ag" endElement="building" endConnector="ag"/>
   <ssd:Connection startElement="actuator" startConnector="y_1" endElement="building"
     endConnector="fc"><ssc:LinearTransformation factor="0.5" offset="0.0"/></ssd:Connection>
  </ssd:Connections>
 </ssd:System>
</ssd:SystemStructureDescription>"""
    path = tmp_path / "plant.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr("resources/building.ssv", ssv)
        z.write(plant.structure, "resources/building.fmu")
        z.write(plant.actuator, "resources/actuator.fmu")
    return path


SSP_PLANT = """
[plant]
ssp = "plant.ssp"
ground_acceleration = "loop.ag"
command = "actuator.u_1"
control_force = "actuator.y_1"
""" + INTERFACE.replace('"actuator.y_1", scale = 25.0', '"actuator.y_1", scale = 12.5')


def test_ssp_archive_equals_the_built_in_loop(four_storey, c3, tmp_path):
    ssp_archive(tmp_path, four_storey)
    sysp = system_problem(tmp_path, SSP_PLANT)
    ref = simulate(four_storey, c3, "elcentro", cases=("controlled",), seed=1)
    got = simulate(sysp, c3, "elcentro", cases=("controlled",), seed=1)
    for v in ("floor_displacement", "command", "drift_2", "stroke", "fcn"):
        scale = np.abs(ref[v].values).max()
        assert np.abs(got[v].values - ref[v].values).max() <= 1e-12 * scale, v
    # the actuator gives 2 u and the connection halves it: the recorded force is 2 u
    np.testing.assert_allclose(got["control_force"].values, 2 * ref["control_force"].values)


def test_toml_parameters_reach_the_fmu_without_a_rebuild(tmp_path, c3):
    """A [parameters] reference in the system: another θ changes the run, the FMU file
    (sha256) is the same."""
    sysp = system_problem(tmp_path)
    a = simulate(sysp, c3, "elcentro", cases=("controlled",), structure="actual", duration=5)
    b = simulate(sysp, c3, "elcentro", cases=("controlled",), structure="nominal", duration=5)
    assert a.attrs["fmu_sha256"] == b.attrs["fmu_sha256"]
    assert np.abs(a["drift_1"].values - b["drift_1"].values).max() > 1e-4


@pytest.mark.parametrize("change,message", [
    (('to = "building.fc"', 'to = "building.fcc"'), "has no variable 'fcc'; did you mean fc"),
    (('to = "building.fc"', 'to = "building.x_1"'), "'building.x_1' has causality 'output'"),
    (('from = "actuator.y_1"', 'from = "actuator.u_1"'), "has causality 'input'"),
    (('x_4 = "building.x_4"', 'x_4 = "roof.x_4"'), "no component 'roof'"),
    (('command = "actuator.u_1"', 'command = ["actuator.u_1", "building.fc"]'),
     "'building.fc' is already fed by actuator.y_1"),
    (('fmu = "builtin:ShearBuildingAMD_N4"', 'fmu = "frame.fmu"'), "FMU file 'frame.fmu' not "
     "found"),
    (('fmu = "builtin:ShearBuildingAMD_N4"', 'fmu = "builtin:Frame"'), "no built-in FMU 'Frame'"),
    (('k_1 = "k_1"', 'k_1 = "k_9"'), "refers to parameter 'k_9'"),
    (('m_1 = 1.0,', 'mass_1 = 1.0,'), "has no variable 'mass_1'"),
    (('x_4 = "building.x_4"\n', ''), "missing: ['x_4']"),
])
def test_system_file_errors_name_what_is_wrong(tmp_path, c3, change, message):
    plant = EXAMPLE.replace(*change)
    assert plant != EXAMPLE
    try:
        sysp = system_problem(tmp_path, plant)
        simulate(sysp, c3, "elcentro", cases=("controlled",), duration=1)
    except ProblemError as e:
        assert message in str(e), str(e)
    else:
        pytest.fail("no error")


LOOP = """
[plant]
ground_acceleration = "building.ag"
command = "building.fc"

[plant.components.building]
fmu = "builtin:ShearBuildingAMD_N4"

[plant.components.gain_a]
fmu = "builtin:LinearStateSpace_1x1x1"
parameters = { "D[1,1]" = 0.5 }
[plant.components.gain_b]
fmu = "builtin:LinearStateSpace_1x1x1"
parameters = { "D[1,1]" = 0.5 }

[[plant.connections]]
from = "gain_a.y_1"
to = "gain_b.u_1"
[[plant.connections]]
from = "gain_b.y_1"
to = "gain_a.u_1"
"""


def test_algebraic_loop_is_refused_with_its_variables(tmp_path):
    """Two static gains feeding each other (the LinearStateSpace FMU's outputs depend on
    every input, its D being general): an algebraic loop, named."""
    plant = LOOP + INTERFACE.replace('{ variable = "actuator.y_1", scale = 25.0 }',
                                     '"gain_a.y_1"')
    sysp = system_problem(tmp_path, plant)
    with pytest.raises(ProblemError, match=r"algebraic loop.*gain_a\.y_1 -> gain_b\.u_1 -> "
                       r"gain_b\.y_1 -> gain_a\.u_1 -> gain_a\.y_1"):
        plan_system(sysp, parameter_values(sysp, "actual"), sysp.dt)


@pytest.mark.parametrize("element,mapping,message", [
    ('<ssd:System name="inner"/>', "", "element 'inner' is a System"),
    ("", '<ssd:ParameterMapping source="m.ssm"/>', "parameter mappings (.ssm) are not "
     "supported"),
])
def test_ssp_features_we_do_not_support_are_named(tmp_path, four_storey, element, mapping,
                                                  message):
    ssp_archive(tmp_path, four_storey, extra_element=element, mapping=mapping)
    sysp = system_problem(tmp_path, SSP_PLANT)
    with pytest.raises(ProblemError, match=message.replace("(", r"\(").replace(")", r"\)")):
        plan_system(sysp, parameter_values(sysp, "actual"), sysp.dt)


def test_invalid_ssd_is_refused_by_the_schema(tmp_path, four_storey):
    path = ssp_archive(tmp_path, four_storey)
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.namelist():
            data = src.read(item)
            if item == "SystemStructure.ssd":
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
            dst.writestr(item, data)
    shutil.move(broken, path)
    sysp = system_problem(tmp_path, SSP_PLANT)
    with pytest.raises(ProblemError, match="not a valid SSP 1.0 file"):
        plan_system(sysp, parameter_values(sysp, "actual"), sysp.dt)


def test_cli_runs_a_system_and_reports_errors_in_one_line(tmp_path):
    system_problem(tmp_path)
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "p.toml"), "-c", "C3", "-e",
                                 "elcentro", "--duration", "2", "--out",
                                 str(tmp_path / "run.nc")])
    assert r.exit_code == 0, r.output
    assert "note: the uncontrolled case is not run" in r.output
    assert "linear model in the loop (not the [plant] system's FMUs)" in r.output
    system_problem(tmp_path, EXAMPLE.replace('to = "building.fc"', 'to = "building.fcc"'),
                   name="bad.toml")
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "bad.toml"), "-c", "C3", "-e",
                                 "elcentro", "--out", str(tmp_path / "bad.nc")])
    assert r.exit_code == 2
    assert "Traceback" not in r.output and "did you mean fc" in r.output


def test_bare_ssd_beside_its_fmus(four_storey, c3, tmp_path):
    """The same SSP unpacked: a SystemStructure.ssd with resources/ beside it."""
    path = ssp_archive(tmp_path, four_storey)
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path / "unpacked")
    sysp = system_problem(tmp_path, SSP_PLANT.replace('ssp = "plant.ssp"',
                                                      'ssp = "unpacked/SystemStructure.ssd"'))
    ref = simulate(four_storey, c3, "elcentro", cases=("controlled",), seed=1, duration=5)
    got = simulate(sysp, c3, "elcentro", cases=("controlled",), seed=1, duration=5)
    np.testing.assert_allclose(got["drift_1"].values, ref["drift_1"].values, rtol=0,
                               atol=1e-15)


def test_a_variable_of_another_type_is_refused(four_storey, tmp_path):
    """A user's FMU whose fc is an Integer: the connection that feeds it says so."""
    plant = builtin_parts(four_storey, parameter_values(four_storey, "actual"), "controlled")
    src, dst = plant.structure, tmp_path / "frame.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "modelDescription.xml":
                text = data.decode()
                i = text.index('name="fc"')
                j = text.index("<Real", i)
                k = text.index("/>", j)
                data = (text[:j] + "<Integer" + text[j + 5:k].replace('unit="N"', "")
                        + "/>" + text[k + 2:]).encode()
            zout.writestr(item, data)
    sysp = system_problem(tmp_path, EXAMPLE.replace('fmu = "builtin:ShearBuildingAMD_N4"',
                                                    'fmu = "frame.fmu"'))
    with pytest.raises(ProblemError, match=r"'building\.fc' is of type Integer"):
        plan_system(sysp, parameter_values(sysp, "actual"), sysp.dt)
