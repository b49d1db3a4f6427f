"""The FMUs: valid, reproducible, exact against scipy's ZOH, robust over many instances."""
import os
import zipfile

import fmpy
import fmpy.validation
import numpy as np
import pytest
from scipy.signal import cont2discrete

from rbrc_cosim.cosim.binding import Slave, unpack
from rbrc_cosim.fmu.build import build_fmu, model_description, sha256
from rbrc_cosim.fmu.specs import (
    hydraulic_actuator_spec,
    linear_state_space_spec,
    shear_building_spec,
)

SPECS = [shear_building_spec(4, True), shear_building_spec(4, False),
         hydraulic_actuator_spec(), linear_state_space_spec(2, 1, 1)]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.model_name)
def test_every_fmu_validates_and_carries_its_sources(spec):
    path = build_fmu(spec)
    assert fmpy.validation.validate_fmu(str(path)) == []
    names = zipfile.ZipFile(path).namelist()
    assert names == sorted(names)
    assert f"sources/{spec.source}" in names and "sources/lti_fmu.c" in names
    assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zipfile.ZipFile(path).infolist())


def test_build_is_reproducible(tmp_path):
    spec = shear_building_spec(4, True)
    a = build_fmu(spec, tmp_path / "a", use_cache=False)
    b = build_fmu(spec, tmp_path / "b", use_cache=False)
    assert sha256(a) == sha256(b)
    assert "guid=" in model_description(spec, "{x}")


def _step_response(spec, params, inputs, h, steps):
    u = unpack(build_fmu(spec), spec)
    s = Slave(u, "t", params)
    try:
        inp = s.port([v.name for v in spec.inputs])
        out = s.port([v.name for v in spec.outputs])
        inp.values[:] = inputs
        s.set(inp)
        ys = []
        for k in range(steps):
            s.get(out)
            ys.append(out.values.copy())
            s.f.do_step(s.component, k * h, h, 1)
        return np.array(ys)
    finally:
        s.free()


def test_linear_state_space_against_scipy_zoh():
    A = np.array([[0.0, 1.0], [-400.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[3.0, 0.5]])
    D = np.array([[0.25]])
    params = {}
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        for (i, j), v in np.ndenumerate(M):
            params[f"{name}[{i + 1},{j + 1}]"] = v
    h = 0.01
    y = _step_response(linear_state_space_spec(2, 1, 1), params, [1.0], h, 50)[:, 0]
    Ad, Bd, *_ = cont2discrete((A, B, C, D), h, method="zoh")
    x = np.zeros(2)
    ref = []
    for _ in range(50):
        ref.append(C @ x + D[:, 0])
        x = Ad @ x + Bd[:, 0]
    np.testing.assert_allclose(y, np.array(ref)[:, 0], rtol=1e-12, atol=1e-14)


def test_hydraulic_actuator_first_order_exact():
    p = {"beta": 2.0, "k_a": 50.0, "k_q": 500.0, "V": 1.0, "A": 0.1}
    Af, Bfu, Bf = -2 * 2 * 50 / 1, 2 * 2 * 0.1 * 500 / 1, -2 * 2 * 0.01 / 1
    h = 0.001
    y = _step_response(hydraulic_actuator_spec(), p, [0.3, 0.1], h, 30)[:, 0]
    t = np.arange(30) * h
    exact = (Bfu * 0.3 + Bf * 0.1) / -Af * (1 - np.exp(Af * t))
    np.testing.assert_allclose(y, exact, rtol=1e-12, atol=1e-15)


@pytest.mark.skipif(os.environ.get("RBRC_SANITIZE") == "1",
                    reason="AddressSanitizer keeps freed memory in quarantine (up to 256 MB), "
                    "so RSS says nothing of leaks there; the plain run checks it")
def test_thousand_instantiate_run_free_cycles_bounded_memory():
    spec = shear_building_spec(4, True)
    unpacked = unpack(build_fmu(spec), spec)

    def rss_kb():
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith("VmRSS"))

    def cycle(i):
        s = Slave(unpacked, f"c{i}", {"k_1": 1250.0 + i % 7})
        inp = s.port(["ag", "fc"])
        out = s.port(["x_1"])
        inp.values[:] = [1.0, 0.0]
        s.set(inp)
        for k in range(10):
            s.f.do_step(s.component, k * 0.01, 0.01, 1)
        s.get(out)
        s.free()
        return out.values[0]

    results = [cycle(i) for i in range(100)]
    before = rss_kb()
    results += [cycle(i) for i in range(100, 1000)]
    grown = rss_kb() - before
    assert grown < 20_000, f"RSS grew by {grown} kB over 900 cycles"
    # every instance starts fresh: the same parameters give the same numbers
    assert all(results[i] == results[i % 7] for i in range(1000))
    assert len(set(results[:7])) == 7


def test_model_description_has_units_feedthrough_and_a_default_experiment():
    md = fmpy.read_model_description(str(build_fmu(shear_building_spec(4, True))))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["x_1"] == "m" and units["k_1"] == "N/m" and units["fc"] == "N"
    assert {u.name for u in md.unitDefinitions} >= {"m", "m/s", "m/s2", "N", "kg"}
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["x_4"] == [] and deps["stroke"] == [] and deps["a_3"] == []
    assert deps["a_4"] == ["fc"] and deps["amd_a"] == ["fc"]    # the force acts at once
    assert float(md.defaultExperiment.stepSize) == 0.01
    lss = fmpy.read_model_description(str(build_fmu(linear_state_space_spec(2, 1, 1))))
    assert all(u.dependencies is None or u.dependencies for u in lss.outputs)  # D: all


def test_instance_name_is_copied_not_borrowed():
    """fmpy passes the instance name as a temporary: the FMU's later log messages must
    carry the name given, not whatever reused that memory."""
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free

    spec = shear_building_spec(4, True)
    u = unpack(build_fmu(spec), spec)
    names = []

    def logger(env, instance, status, category, message):
        names.append(instance.decode() if instance else None)

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    s = FMU2Slave(guid=u.guid, unzipDirectory=u.unzipdir, modelIdentifier=u.identifier,
                  instanceName="storey-instance-0123456789")
    s.instantiate(callbacks=cb, loggingOn=True)
    junk = [("x" * 26).encode() for _ in range(2000)]          # reuse the freed memory
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([u.vr["m_1"]], [-1.0])                           # invalid: logs an error
    with pytest.raises(Exception):
        s.exitInitializationMode()
    del junk
    s.freeInstance()
    assert names and set(names) == {"storey-instance-0123456789"}, names
