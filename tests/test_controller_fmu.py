"""The designed controller as an FMU (rbrc export controller), checked without our master:

- a Gauss–Seidel loop written here on fmpy's FMU2Slave (structure FMU, controller FMU,
  the ideal actuator's κ = 1) against `rbrc simulate`, noise-free;
- fmpy's own SSP co-simulation (`fmpy.ssp.simulation.simulate_ssp`, a Jacobi master: every
  component steps on the values transferred at the previous communication point, so the
  command u[k] reaches the structure one Δt later) against `rbrc simulate` with a
  computational delay of one Δt;
- quantisation and saturation against the loop's own; bad steps refused with a message.
"""
import json
import types
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.binding import unpack
from rbrc_cosim.cosim.run import simulate
from tests.plant_parts import builtin_parts
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.cosim.controller_fmu import controller_spec, export_controller
from rbrc_cosim.model.parameters import parameter_values


def noise_free(problem, **cosim):
    p = problem.with_noise_std(0.0)
    return p.model_copy(update={"cosim": p.cosim.model_copy(update=cosim)}) if cosim else p


def excitation_csv(path, n=600, seed=3):
    """A ground motion whose first held value is zero (fmpy's connectors start at 0)."""
    a = np.random.default_rng(seed).standard_normal(n)
    a[:2] = 0.0
    t = np.arange(n) * 0.01
    path.write_text("time_s,acceleration_m_s2\n" + "\n".join(f"{x:.2f},{float(y)!r}" for x, y in zip(t, a)))
    return str(path)


def structure_of(problem):
    plant = builtin_parts(problem, parameter_values(problem, "actual"), "controlled")
    assert plant.actuator_params["D[1,1]"] == 1.0          # Example 1: f_c = 1 · u
    return plant


@pytest.fixture(scope="module")
def c3(four_storey):
    return Controller.of(four_storey, "C3")


def fmpy_slave(u, name):
    """fmpy's FMU2Slave of the unpacked FMU ``u``, instantiated and in initialisation mode."""
    from fmpy.fmi2 import FMU2Slave
    s = FMU2Slave(guid=u.guid, unzipDirectory=u.unzipdir, modelIdentifier=u.identifier,
                  instanceName=name)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    return s


def gauss_seidel(p, controller, tmp_path):
    """`rbrc simulate`'s record and a Gauss–Seidel loop on fmpy's FMU2Slave (structure,
    then the exported controller), noise-free: (floors, commands) of each."""
    ds = simulate(p, controller, excitation_csv(tmp_path / "ag.csv"), structure="actual",
                  cases=("controlled",))
    ag = ds["ground_acceleration"].values
    ref = ds["floor_displacement"].sel(case="controlled").values
    cmd = ds["command"].sel(case="controlled").values
    plant = structure_of(p)
    fmu = tmp_path / f"{controller.name}.fmu"
    export_controller(p, controller, fmu)
    s_u = unpack(plant.structure, plant.structure_spec)
    c_u = unpack(fmu, controller_spec(p, controller))

    S, C = fmpy_slave(s_u, "structure"), fmpy_slave(c_u, "controller")
    S.setReal([s_u.vr[k] for k in plant.structure_params],
              [float(v) for v in plant.structure_params.values()])
    S.exitInitializationMode()
    C.exitInitializationMode()
    xs = [s_u.vr[f"x_{i}"] for i in range(1, 5)]
    out, us = np.empty_like(ref), np.empty(len(ag))
    dt = p.dt
    for k in range(len(ag)):
        out[k] = S.getReal(xs)
        C.setReal([c_u.vr["x_4"]], [out[k][3]])
        us[k] = C.getReal([c_u.vr["u"]])[0]
        S.setReal([s_u.vr["ag"], s_u.vr["fc"]], [ag[k], us[k]])
        S.doStep(k * dt, dt)
        C.doStep(k * dt, dt)
    S.terminate(), C.terminate()
    S.freeInstance(), C.freeInstance()
    return (out, us), (ref, cmd)


def test_fmpy_gauss_seidel_loop_equals_rbrc_simulate(four_storey, c3, tmp_path):
    (out, us), (ref, cmd) = gauss_seidel(noise_free(four_storey), c3, tmp_path)
    scale = np.abs(ref).max()
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(us, cmd, rtol=0, atol=1e-9 * np.abs(cmd).max())


def test_an_exported_state_space_controller_equals_rbrc_simulate(tmp_path):
    """A controller with states of its own (issue 27): the FMU's A, B, C, D law, in
    fmpy's loop, against our master's."""
    from tests.dynamic import dynamic_problem
    p = noise_free(dynamic_problem())
    ctl = Controller.of(p, "lowpass")
    (out, us), (ref, cmd) = gauss_seidel(p, ctl, tmp_path)
    assert np.abs(cmd).max() > 0
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_allclose(us, cmd, rtol=0, atol=1e-9 * np.abs(cmd).max())


def ssd(structure_outputs):
    conn = lambda name, kind: (f'<ssd:Connector name="{name}" kind="{kind}">'  # noqa: E731
                               '<ssc:Real/></ssd:Connector>')
    s_conn = [conn("ag", "input"), conn("fc", "input")] + [conn(o, "output")
                                                           for o in structure_outputs]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="loop">
 <ssd:System name="loop">
  <ssd:Connectors>{conn("ag", "input")}</ssd:Connectors>
  <ssd:Elements>
   <ssd:Component name="structure" source="resources/structure.fmu">
    <ssd:Connectors>{"".join(s_conn)}</ssd:Connectors>
   </ssd:Component>
   <ssd:Component name="controller" source="resources/controller.fmu">
    <ssd:Connectors>{conn("x_4", "input")}{conn("u", "output")}</ssd:Connectors>
   </ssd:Component>
  </ssd:Elements>
  <ssd:Connections>
   <ssd:Connection startConnector="ag" endElement="structure" endConnector="ag"/>
   <ssd:Connection startElement="structure" startConnector="x_4" endElement="controller"
     endConnector="x_4"/>
   <ssd:Connection startElement="controller" startConnector="u" endElement="structure"
     endConnector="fc"/>
  </ssd:Connections>
 </ssd:System>
</ssd:SystemStructureDescription>
"""


@pytest.mark.parametrize("name", ["C3", "lowpass"])
def test_fmpys_own_ssp_master_equals_rbrc_simulate_with_one_step_delay(four_storey, name,
                                                                        tmp_path):
    """C3, and a state-space controller with a state of its own (issue 27)."""
    from fmpy.ssp.simulation import simulate_ssp

    from tests.dynamic import dynamic_problem
    p = noise_free(four_storey if name == "C3" else dynamic_problem(), delay=1.0)
    c3 = Controller.of(p, name)
    ds = simulate(p, c3, excitation_csv(tmp_path / "ag.csv"), structure="actual",
                  cases=("controlled",))
    ag = ds["ground_acceleration"].values
    ref = ds["floor_displacement"].sel(case="controlled").values
    plant = structure_of(p)
    fmu = tmp_path / "c3.fmu"
    export_controller(p, c3, fmu)
    outputs = [f"x_{i}" for i in range(1, 5)]
    ssp = tmp_path / "loop.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", ssd(outputs))
        z.write(plant.structure, "resources/structure.fmu")
        z.write(fmu, "resources/controller.fmu")
    params = types.SimpleNamespace(parameters=[
        types.SimpleNamespace(name=f"structure.{k}", value=float(v))
        for k, v in plant.structure_params.items()])
    dt, K = p.dt, len(ag)
    # the system's input reaches the structure one communication step after it is set
    res = simulate_ssp(str(ssp), stop_time=(K - 1.5) * dt, step_size=dt, parameter_set=params,
                       input={"ag": lambda t: ag[min(int(round(t / dt)) + 1, K - 1)]})
    got = np.stack([res[f"structure.{o}"] for o in outputs], axis=1)   # row k: t_{k+1}
    want = ref[1:len(got) + 1]
    assert len(got) >= K - 2
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_quantisation_and_saturation_as_the_loop(four_storey, c3, tmp_path):
    """The FMU's A/D, saturation and D/A equal the loop's (Gauss–Seidel, as above)."""
    p = noise_free(four_storey, measurement_bits=8, measurement_range=0.05, command_limit=0.8,
                   command_bits=6, command_range=1.0)
    ds = simulate(p, c3, excitation_csv(tmp_path / "ag.csv", seed=5), structure="actual",
                  cases=("controlled",))
    x4 = ds["floor_displacement"].sel(case="controlled").values[:, 3]
    cmd = ds["command"].sel(case="controlled").values
    assert np.abs(cmd).max() == pytest.approx(0.8, abs=0.04)         # the limit is reached
    from fmpy.fmi2 import FMU2Slave
    fmu = tmp_path / "c3q.fmu"
    export_controller(p, c3, fmu)
    u = unpack(fmu, controller_spec(p, c3))
    C = FMU2Slave(guid=u.guid, unzipDirectory=u.unzipdir, modelIdentifier=u.identifier,
                  instanceName="c")
    C.instantiate()
    C.setupExperiment(startTime=0.0)
    C.enterInitializationMode()
    C.exitInitializationMode()
    got = np.empty(len(x4))
    for k in range(len(x4)):
        C.setReal([u.vr["x_4"]], [x4[k]])
        got[k] = C.getReal([u.vr["u"]])[0]
        C.doStep(k * p.dt, p.dt)
    with pytest.raises(Exception):
        C.doStep(len(x4) * p.dt, 1.5 * p.dt)            # passes a sampling instant
    C.terminate()
    C.freeInstance()
    np.testing.assert_array_equal(got, cmd)


def test_export_command(tmp_path):
    out = tmp_path / "c3.fmu"
    r = CliRunner().invoke(cli, ["export", "controller", "four-storey", "-c", "C3",
                                 "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["out"] == str(out) and d["inputs"] == ["x_4"] and d["lags"] == 3
    import fmpy
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert starts["G[0,1]"] == 134.58 and starts["G[2,1]"] == -20.98 and starts["dt"] == 0.01
    names = zipfile.ZipFile(out).namelist()
    assert "sources/controller_fmu.c" in names and "sources/config.h" in names
    bad = CliRunner().invoke(cli, ["export", "controller", "four-storey", "-c", "passive",
                                   "--out", str(tmp_path / "p.fmu")])
    assert bad.exit_code == 2 and "no sensor" in bad.output


@pytest.mark.parametrize("argv, words", [
    (["-c", "C1", "--gains", "0,0,0,0"], ["'C1' would command nothing", "(given) are all zero",
                                          "--zero-gains"]),
])
def test_an_all_zero_controller_needs_an_explicit_word(tmp_path, argv, words):
    """A configuration without paper gains exports zeros: an FMU that commands nothing,
    most often a design never applied. Refused without --zero-gains, written with it."""
    out = tmp_path / "c.fmu"
    r = CliRunner().invoke(cli, ["export", "controller", "four-storey", *argv, "--out",
                                 str(out)])
    assert r.exit_code == 2 and all(w in r.output for w in words), r.output
    assert "\n" not in r.output.strip() and not out.exists()
    ok = CliRunner().invoke(cli, ["export", "controller", "four-storey", *argv,
                                  "--zero-gains", "--out", str(out)])
    assert ok.exit_code == 0, ok.output
    assert out.exists()


def test_a_configuration_without_gains_exports_only_with_the_word(tmp_path):
    import rbrc_cosim as r
    from rbrc_cosim.errors import ParameterError
    p = r.load_problem("amd-benchmark")
    name = next(n for n, c in p.controllers.items()
                if not c.paper_gains and r.Controller.of(p, n).layout.n_free)
    ctl = r.Controller.of(p, name)
    assert ctl.source == "zero"
    with pytest.raises(ParameterError, match="neither given nor paper gains"):
        r.export_controller(p, ctl, tmp_path / "z.fmu")
    assert not (tmp_path / "z.fmu").exists()
