"""Which FMUs a co-simulation case runs and with what parameters: the structure (our
ShearBuilding FMU, or a LinearStateSpace FMU for a structure given by its matrices), the
actuator (the HydraulicActuator FMU of eqs. 6-7, or a static gain), and the
LinearStateSpace_2x1x1 FMU the sensors' filter stages run on; the number of communication
steps per control period they need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rbrc_cosim.cosim.binding import unpack
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.build import build_fmu, sha256
from rbrc_cosim.fmu.specs import (
    FmuSpec,
    bouc_wen_building_spec,
    hydraulic_actuator_spec,
    linear_state_space_spec,
    shear_building_spec,
)
from rbrc_cosim.model.parameters import ParameterValues, resolve
from rbrc_cosim.model.plant import amd_mass, structure_model
from rbrc_cosim.model.problem import (HydraulicActuator, Problem, ShearBuilding,
                                      check_hysteresis)
from rbrc_cosim.model.stages import evaluation_stages, sensor_stages

CASES = ("uncontrolled", "passive", "controlled")


@dataclass
class FmuPlant:
    """The FMUs of one case (structure, actuator, filter stages), with their parameter
    values at the run's parameters."""

    structure: str            # path of the structure FMU
    structure_params: dict
    actuator: str | None
    actuator_params: dict
    hydraulic: bool
    n_storeys: int
    has_amd: bool
    m_amd: float = float("nan")
    sha256: dict = field(default_factory=dict)   # model name -> sha256 of its FMU file
    paths: dict = field(default_factory=dict)    # model name -> the FMU file's path
    structure_spec: FmuSpec | None = None
    # the FMU's variable names behind the logical inputs (ag, fc) and outputs (x_1, ...)
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    filters: dict = field(default_factory=dict)   # sensor name -> its filter's ω0 (rad/s)
    filter_fmu: str | None = None                  # the LinearStateSpace FMU they run on
    yield_drift: tuple[float, ...] = ()            # δ_y per storey of Bouc–Wen storeys
    braces: tuple[float, ...] = ()                 # κ_j of each [[actuators]] entry, whose
                                                   # command is a structure input
    n_ground: int = 1                              # ag inputs: one per shaking direction
    pumps: tuple = ()                              # a brace's HydraulicActuator parameters
    pump_fmu: str | None = None                    # (None: an ideal brace) and its FMU


def structure_state_space(M, C, K, Tc, n_floors: int, r=None, attach: int | None = None,
                          has_amd: bool | None = None, brace_gains=(), pumped=()):
    """A, B, C, D and output names of eq. (1) in the ShearBuilding FMU's conventions
    (inputs ag, fc, then one command per brace; outputs x_i, v_i, a_i, then amd_x, amd_v,
    amd_a, stroke, stroke_velocity), for a structure given by its matrices (a
    LinearStateSpace FMU): ``r`` the ground's influence on each DOF (default 1),
    ``attach`` the DOF the AMD acts on (default the last floor). T_c's columns: the AMD's
    (if ``has_amd``, default when it has one column), then the braces', whose inputs are
    their commands (``brace_gains``: κ_j, folded into B), or for a brace with actuator
    dynamics (``pumped[j]``) its force, with an output ``brace_v_<j+1>``: the velocity
    along its location (its actuator's ẋ_a)."""
    nd = M.shape[0]
    has_amd = Tc.shape[1] == 1 if has_amd is None else has_amd
    nb = Tc.shape[1] - int(has_amd)
    R = np.ones((nd, 1)) if r is None else np.asarray(r, dtype=float).reshape(nd, -1)
    ng = R.shape[1]                       # an ag input per shaking direction
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    B = np.zeros((2 * nd, ng + Tc.shape[1]))
    B[nd:, :ng] = -R
    if Tc.shape[1]:
        B[nd:, ng:] = Minv @ Tc
    if nb:
        B[nd:, ng + int(has_amd):] *= np.asarray(brace_gains, dtype=float)
    rows, names = [], []

    def out(name, c, d):
        names.append(name)
        rows.append((c, d))

    for kind in ("x", "v", "a"):
        for i in range(n_floors):
            c, d = np.zeros(2 * nd), np.zeros(B.shape[1])
            if kind == "x":
                c[i] = 1.0
            elif kind == "v":
                c[nd + i] = 1.0
            else:
                c, d = A[nd + i].copy(), B[nd + i].copy()
                d[:ng] = 0.0                        # absolute: ẍ + Σ r_d ẍ_g,d
            out(f"{kind}_{i + 1}", c, d)
    if has_amd:
        s = nd - 1
        for name, c in (("amd_x", np.eye(2 * nd)[s]), ("amd_v", np.eye(2 * nd)[nd + s])):
            out(name, c, np.zeros(B.shape[1]))
        d = B[nd + s].copy()
        d[:ng] = 0.0
        out("amd_a", A[nd + s].copy(), d)
        a = s - 1 if attach is None else attach
        c = np.zeros(2 * nd)
        c[s], c[a] = 1.0, -1.0
        out("stroke", c, np.zeros(B.shape[1]))
        c = np.zeros(2 * nd)
        c[nd + s], c[nd + a] = 1.0, -1.0
        out("stroke_velocity", c, np.zeros(B.shape[1]))
    for j, pump in enumerate(pumped):
        if pump:
            c = np.zeros(2 * nd)
            c[nd:] = Tc[:, int(has_amd) + j]
            out(f"brace_v_{j + 1}", c, np.zeros(B.shape[1]))
    Cm = np.array([r[0] for r in rows])
    Dm = np.array([r[1] for r in rows])
    return A, B, Cm, Dm, names


def _matrix_parameters(A, B, C, D) -> dict:
    p = {}
    for name, X in (("A", A), ("B", B), ("C", C), ("D", D)):
        for (i, j), v in np.ndenumerate(X):
            p[f"{name}[{i + 1},{j + 1}]"] = float(v)
    return p


def structure_parameters(problem: Problem, values: ParameterValues, with_amd: bool) -> dict:
    st = problem.structure
    p = {}
    for i, m in enumerate(st.floor_mass, start=1):
        p[f"m_{i}"] = m
        p[f"k_{i}"] = resolve(st.stiffness_per_mass[i - 1], values) * m
        p[f"c_{i}"] = resolve(st.damping_per_mass[i - 1], values) * m
    if with_amd:
        ms = amd_mass(problem, values)
        p["m_amd"] = ms
        p["k_amd"] = resolve(problem.amd.stiffness_per_mass, values) * ms
        p["c_amd"] = resolve(problem.amd.damping_per_mass, values) * ms
    bad = [k for k, v in p.items() if not (math.isfinite(v) and v >= 0)]
    if bad:
        raise ProblemError(f"structure parameters must be finite and ≥ 0: {bad}")
    return p


def hysteresis_parameters(problem: Problem, values: ParameterValues) -> dict:
    """The Bouc–Wen FMU's per-storey parameters from ``[structure.hysteresis]``."""
    st = problem.structure
    names = {"yield_drift": "dy", "alpha": "alpha", "A": "A", "beta": "beta",
             "gamma": "gamma", "n": "n"}
    p = {}
    for key, short in names.items():
        for i, v in enumerate(st.hysteresis.per_storey(key, st.storeys)):
            x = float(resolve(v, values))
            try:
                check_hysteresis(f"structure.hysteresis.{key}[{i}]", key, x)
            except ValueError as e:
                raise ProblemError(f"{e} (parameter '{v}')" if isinstance(v, str)
                                   else str(e)) from None
            p[f"{short}_{i + 1}"] = x
    for i in range(1, st.storeys + 1):
        if not p[f"beta_{i}"] + p[f"gamma_{i}"] > 0:
            raise ProblemError(f"structure.hysteresis: storey {i} needs beta + gamma > 0 (a "
                               "bounded loop)")
    return p


def plant_for(problem: Problem, values: ParameterValues, case: str,
              fmus: dict | None = None) -> FmuPlant:
    """The FMUs (built or taken from the cache, or given in ``fmus``) for one case."""
    fmus = fmus or {}
    n = problem.structure.storeys
    with_amd = case != "uncontrolled" and problem.amd is not None
    actuated = case != "uncontrolled" and bool(problem.actuator_names)   # AMD or braces
    yield_drift = ()
    if isinstance(problem.structure, ShearBuilding) and problem.structure.hysteresis:
        sspec = bouc_wen_building_spec(n)
        params = structure_parameters(problem, values, with_amd)
        params |= hysteresis_parameters(problem, values)
        if not with_amd:
            # no AMD: a free mass, joined to nothing (k = c = 0), leaves the building alone
            params |= {"m_amd": 1.0, "k_amd": 0.0, "c_amd": 0.0}
        yield_drift = tuple(params[f"dy_{i}"] for i in range(1, n + 1))
        names = tuple(v.name for v in sspec.outputs)
        fmu_in, fmu_out = ("ag", "fc"), names
    elif isinstance(problem.structure, ShearBuilding):
        sspec = shear_building_spec(n, with_amd)
        params = structure_parameters(problem, values, with_amd)
        names = tuple(v.name for v in sspec.outputs)
        fmu_in = ("ag", "fc") if with_amd else ("ag",)
        fmu_out = names
    else:
        s = structure_model(problem, values, actuated)       # the whole model, unreduced
        A, B, Cm, Dm, names = structure_state_space(
            s.M, s.C, s.K, s.Tc, n, s.influences, problem.amd_dof, with_amd,
            [a.force_per_command if a.dynamics is None else 1.0 for a in problem.actuators],
            [a.dynamics is not None for a in problem.actuators] if actuated else ())
        sspec = linear_state_space_spec(A.shape[0], B.shape[1], Cm.shape[0])
        params = _matrix_parameters(A, B, Cm, Dm)
        names = tuple(names)
        fmu_in = tuple(v.name for v in sspec.inputs)
        fmu_out = tuple(v.name for v in sspec.outputs)
    spath = fmus.get("structure" if actuated else "structure_uncontrolled") or build_fmu(sspec)
    unpack(spath, sspec)
    plant = FmuPlant(str(spath), params, None, {}, False, n, with_amd, structure_spec=sspec,
                     inputs=fmu_in, outputs=fmu_out, output_names=names,
                     yield_drift=yield_drift)
    plant.sha256[sspec.model_name] = sha256(spath)
    plant.paths[sspec.model_name] = str(Path(spath).resolve())
    plant.filters = {s.name: float(resolve(s.cutoff, values)) for s in problem.sensors
                     if s.cutoff is not None}
    if plant.filters or any(evaluation_stages(problem, s) for s in problem.sensors):
        fspec = linear_state_space_spec(2, 1, 1)
        plant.filter_fmu = str(build_fmu(fspec))
        plant.sha256[fspec.model_name] = sha256(plant.filter_fmu)
        plant.paths[fspec.model_name] = str(Path(plant.filter_fmu).resolve())
    plant.n_ground = len(problem.directions)
    if case != "uncontrolled":
        plant.braces = tuple(a.force_per_command for a in problem.actuators)
        plant.pumps = tuple(None if a.dynamics is None else
                            hydraulic_parameters(a.dynamics, values) for a in problem.actuators)
        if any(plant.pumps):
            hspec = hydraulic_actuator_spec()
            plant.pump_fmu = str(fmus.get("actuator_hydraulic") or build_fmu(hspec))
            unpack(plant.pump_fmu, hspec)
            plant.sha256[hspec.model_name] = sha256(plant.pump_fmu)
            plant.paths[hspec.model_name] = str(Path(plant.pump_fmu).resolve())
    if not with_amd:
        return plant
    plant.m_amd = amd_mass(problem, values)
    act = problem.actuator
    if isinstance(act, HydraulicActuator):
        aspec = hydraulic_actuator_spec()
        params = hydraulic_parameters(act, values)
        plant.hydraulic = True
    else:
        aspec = linear_state_space_spec(1, 1, 1)   # a static gain: f_c = κ u
        params = {"A[1,1]": 0.0, "B[1,1]": 0.0, "C[1,1]": 0.0, "D[1,1]": act.force_per_command}
    apath = fmus.get("actuator") or build_fmu(aspec)
    unpack(apath, aspec)
    plant.actuator, plant.actuator_params = str(apath), params
    plant.sha256[aspec.model_name] = sha256(apath)
    plant.paths[aspec.model_name] = str(Path(apath).resolve())
    return plant


def hydraulic_parameters(act: HydraulicActuator, values: ParameterValues) -> dict:
    """The HydraulicActuator FMU's parameters (eqs. 6-7)."""
    return {"beta": resolve(act.bulk_modulus, values), "k_a": resolve(act.k_a, values),
            "k_q": resolve(act.k_q, values), "V": resolve(act.volume, values),
            "A": resolve(act.area, values)}


def _hydraulic_substeps(p: dict, dt: float) -> int:
    tau = p["V"] / (2.0 * p["beta"] * p["k_a"]) if p["k_a"] > 0 else math.inf
    return int(max(1, math.ceil(20.0 * dt / tau))) if math.isfinite(tau) else 10


def default_substeps(problem: Problem, plant: FmuPlant) -> int:
    """Communication steps per Δt: 1 for a static actuator and no sensor filters (exact);
    with a hydraulic actuator, enough that a step is at most 1/20 of its time constant
    1/|A_f| (eq. 7); with filter stages between the structure and a sensor's reading
    (:func:`sensor_stages`: the accelerometers' dynamics, anti-aliasing, H_i or H_d), at
    least 20 per period of the fastest."""
    dt = problem.dt
    n = 1
    if plant.hydraulic:
        n = _hydraulic_substeps(plant.actuator_params, dt)
    for p in plant.pumps:
        if p is not None:
            n = max(n, _hydraulic_substeps(p, dt))
    for sensor in problem.sensors:
        for stage in sensor_stages(problem, sensor, plant.filters):
            n = max(n, math.ceil(20.0 * dt * stage.frequency))
    return n
