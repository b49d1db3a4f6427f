"""The built-in plant written as a ``[plant]`` system (:mod:`rbrc_cosim.model.system`):
the co-simulation then has one path, a system of FMUs stepped by one master, whether the
plant is a user's or ours.

The system one case runs (``uncontrolled``, ``passive`` or ``controlled``):

- ``actuator``: the AMD's actuator (the HydraulicActuator FMU of eqs. 6-7, or a static
  gain f_c = κu as a LinearStateSpace_1x1x1), listed first, so that it steps first in the
  cycle it forms with a hydraulic actuator's stroke-velocity input;
- ``actuator-<brace>``: a brace's own HydraulicActuator, if it has dynamics (a brace
  without them has its κ folded into the structure's input matrix);
- ``structure``: our ShearBuilding or Bouc–Wen FMU, or, for a structure given by its
  matrices (``kind = "linear"`` or ``"matrices"``), a LinearStateSpace FMU of eq. (1) in
  physical coordinates (never reduced: the co-simulation plays the full model);
- ``filter-<sensor>-<c>``: one LinearStateSpace_2x1x1 per filter stage between the
  structure and a sensor's reading (:func:`rbrc_cosim.model.stages.sensor_stages`).

Parameter values are numbers at the run's θ. Every performance quantity is a linear
combination of the system's variables (:meth:`QuantityKind.terms`); the linear
structure gives a brace's force κ_j u_j as an output of its own, ``brace_f_<j>``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.specs import (
    FmuSpec,
    bouc_wen_building_spec,
    hydraulic_actuator_spec,
    linear_state_space_spec,
    shear_building_spec,
)
from rbrc_cosim.model.kinds import QUANTITY_KINDS, Outputs, sensor_source
from rbrc_cosim.model.parameters import ParameterValues, resolve
from rbrc_cosim.model.plant import amd_mass, amd_properties, structure_model
from rbrc_cosim.model.problem import (HydraulicActuator, Problem, ShearBuilding,
                                      check_hysteresis)
from rbrc_cosim.model.stages import sensor_stages
from rbrc_cosim.model.system import (BUILTIN, Component, Connection, Floors, Hysteresis,
                                     PlantSystem, QuantityVariable)

CASES = ("uncontrolled", "passive", "controlled")
BUILT_IN = "the built-in plant"        # where a built-in system's messages say it came from


def brace_actuator(name: str) -> str:
    """The system component that is brace ``name``'s own actuator (it has dynamics)."""
    return f"actuator-{name}"


def structure_state_space(M, C, K, Tc, n_floors: int, r=None, attach: int | None = None,
                          has_amd: bool | None = None, brace_gains=(), pumped=()):
    """A, B, C, D and output names of eq. (1) in the ShearBuilding FMU's conventions
    (inputs ag, fc, then one command per brace; outputs x_i, v_i, a_i, then amd_x, amd_v,
    amd_a, stroke, stroke_velocity), for a structure given by its matrices (a
    LinearStateSpace FMU): ``r`` the ground's influence on each DOF (default 1),
    ``attach`` the DOF the AMD acts on (default the last floor). T_c's columns: the AMD's
    (if ``has_amd``, default when it has one column), then the braces', whose inputs are
    their commands (``brace_gains``: κ_j, folded into B, with an output ``brace_f_<j+1>``
    = κ_j u_j, the brace's force), or for a brace with actuator dynamics (``pumped[j]``)
    its force, with an output ``brace_v_<j+1>``: the velocity along its location (its
    actuator's ẋ_a)."""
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
    for j in range(len(pumped) if pumped else 0):
        col = ng + int(has_amd) + j
        if pumped[j]:
            c = np.zeros(2 * nd)
            c[nd:] = Tc[:, int(has_amd) + j]
            out(f"brace_v_{j + 1}", c, np.zeros(B.shape[1]))
        else:
            d = np.zeros(B.shape[1])
            d[col] = brace_gains[j]
            out(f"brace_f_{j + 1}", np.zeros(2 * nd), d)
    Cm = np.array([r[0] for r in rows])
    Dm = np.array([r[1] for r in rows])
    return A, B, Cm, Dm, names


def _matrix_parameters(A, B, C, D) -> dict:
    p = {}
    for name, X in (("A", A), ("B", B), ("C", C), ("D", D)):
        for (i, j), v in np.ndenumerate(X):
            if v != 0.0:                     # the FMU's parameters start at 0
                p[f"{name}[{i + 1},{j + 1}]"] = float(v)
    return p


def structure_parameters(problem: Problem, values: ParameterValues, with_amd: bool) -> dict:
    """The ShearBuilding FMU's masses, stiffnesses and damping coefficients at θ."""
    st = problem.structure
    p = {}
    for i, m in enumerate(st.floor_mass, start=1):
        p[f"m_{i}"] = m
        p[f"k_{i}"] = resolve(st.stiffness_per_mass[i - 1], values) * m
        p[f"c_{i}"] = resolve(st.damping_per_mass[i - 1], values) * m
    if with_amd:
        p["m_amd"], p["k_amd"], p["c_amd"] = amd_properties(problem, values)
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


def hydraulic_parameters(act: HydraulicActuator, values: ParameterValues) -> dict:
    """The HydraulicActuator FMU's parameters (eqs. 6-7)."""
    return {"beta": resolve(act.bulk_modulus, values), "k_a": resolve(act.k_a, values),
            "k_q": resolve(act.k_q, values), "V": resolve(act.volume, values),
            "A": resolve(act.area, values)}


def _hydraulic_substeps(p: dict, dt: float) -> int:
    tau = p["V"] / (2.0 * p["beta"] * p["k_a"]) if p["k_a"] > 0 else math.inf
    return int(max(1, math.ceil(20.0 * dt / tau))) if math.isfinite(tau) else 10


def sensor_cutoffs(problem: Problem, values: ParameterValues) -> dict[str, float]:
    """Each filtered sensor's ω0 (rad/s) at θ."""
    return {s.name: float(resolve(s.cutoff, values)) for s in problem.sensors
            if s.cutoff is not None}


def default_substeps(problem: Problem, values: ParameterValues, case: str) -> int:
    """Communication steps per Δt: 1 for a static actuator and no sensor filters (exact);
    with a hydraulic actuator, enough that a step is at most 1/20 of its time constant
    1/|A_f| (eq. 7); with filter stages between the structure and a sensor's reading
    (:func:`sensor_stages`: the accelerometers' dynamics, anti-aliasing, H_i or H_d), at
    least 20 per period of the fastest."""
    dt = problem.dt
    n = 1
    if case != "uncontrolled":
        if problem.amd is not None and isinstance(problem.actuator, HydraulicActuator):
            n = _hydraulic_substeps(hydraulic_parameters(problem.actuator, values), dt)
        for a in problem.actuators:
            if a.dynamics is not None:
                n = max(n, _hydraulic_substeps(hydraulic_parameters(a.dynamics, values), dt))
    cutoffs = sensor_cutoffs(problem, values)
    for sensor in problem.sensors:
        for stage in sensor_stages(problem, sensor, cutoffs):
            n = max(n, math.ceil(20.0 * dt * stage.frequency))
    return n


def _structure(problem: Problem, values: ParameterValues, with_amd: bool, actuated: bool
               ) -> tuple[FmuSpec, dict, list[str], list[str], list[str]]:
    """The structure FMU's spec and parameters, its inputs (an ag per direction, then the
    AMD's force, then each brace's command or force) and its outputs, as FMU variable
    names and as logical names (x_1, …, stroke, brace_f_1)."""
    st = problem.structure
    n = st.storeys
    if isinstance(st, ShearBuilding):
        params = structure_parameters(problem, values, with_amd)
        if st.hysteresis:
            spec = bouc_wen_building_spec(n)
            params |= hysteresis_parameters(problem, values)
            if not with_amd:
                # no AMD: a free mass, joined to nothing (k = c = 0), leaves the building
                params |= {"m_amd": 1.0, "k_amd": 0.0, "c_amd": 0.0}
            ins = ["ag", "fc"] if with_amd else ["ag"]
        else:
            spec = shear_building_spec(n, with_amd)
            ins = [v.name for v in spec.inputs]
        names = [v.name for v in spec.outputs]
        return spec, params, ins, names, names
    s = structure_model(problem, values, actuated)           # the whole model, unreduced
    A, B, Cm, Dm, names = structure_state_space(
        s.M, s.C, s.K, s.Tc, n, s.influences, problem.amd_dof, with_amd,
        [a.force_per_command if a.dynamics is None else 1.0 for a in problem.actuators],
        [a.dynamics is not None for a in problem.actuators] if actuated else ())
    spec = linear_state_space_spec(A.shape[0], B.shape[1], Cm.shape[0])
    return (spec, _matrix_parameters(A, B, Cm, Dm), [v.name for v in spec.inputs],
            [v.name for v in spec.outputs], names)


def _simplest(scale: float, terms: dict[str, float]) -> str | QuantityVariable:
    """A quantity in the plainest form a [plant] file writes: "component.variable", or
    a variable minus another, or scaled terms."""
    items = list(terms.items())
    if scale == 1.0 and len(items) == 1 and items[0][1] == 1.0:
        return items[0][0]
    if scale == 1.0 and len(items) == 2 and [c for _, c in items] == [1.0, -1.0]:
        return QuantityVariable(variable=items[0][0], minus=items[1][0])
    return QuantityVariable(terms=terms, scale=scale)


def _component(path: str | None, spec: FmuSpec, parameters: dict) -> Component:
    """Our built-in FMU ``spec``, or the file ``path`` that must implement it."""
    if path is None:
        return Component(fmu=BUILTIN + spec.model_name, parameters=parameters)
    return Component(fmu=path, implements=BUILTIN + spec.model_name, parameters=parameters)


def builtin_system(problem: Problem, values: ParameterValues, case: str, *,
                   fed_back: set[str] = frozenset(), sensors: set[str] | None = None,
                   fmus: dict | None = None, substeps: int | None = None) -> PlantSystem:
    """One case's built-in plant as a system (module docstring), at the parameter values
    ``values``: filter stages on every reading that is recorded (``sensors``, default
    all) or fed back (``fed_back``). ``fmus`` replaces our structure or AMD actuator FMU
    by a file ("structure", "structure_uncontrolled", "actuator", "actuator_hydraulic").

    Long, and kept whole: it is the wiring diagram of one case, component by component
    and connection by connection in the order the master steps them; split, each part
    would need the names every other part gives its components."""
    if case not in CASES:
        raise ProblemError(f"unknown case '{case}'; allowed: {', '.join(CASES)}")
    fmus = {k: str(Path(v).resolve()) for k, v in (fmus or {}).items()}   # the cwd's
    for k, v in fmus.items():
        if not Path(v).is_file():
            raise ProblemError(f"the {k.replace('_', ' ')} FMU '{v}' does not exist")
    with_amd = case != "uncontrolled" and problem.amd is not None
    actuated = case != "uncontrolled" and bool(problem.actuator_names)   # AMD or braces
    comps: dict[str, Component] = {}
    conns: list[Connection] = []
    command: dict[str, list[str]] = {}

    def connect(a: str, b: str):
        conns.append(Connection(start=a, end=b))

    hydraulic = with_amd and isinstance(problem.actuator, HydraulicActuator)
    if with_amd:
        if hydraulic:
            spec, params = hydraulic_actuator_spec(), hydraulic_parameters(problem.actuator,
                                                                            values)
            command["amd"], amd_force = ["actuator.u"], "actuator.fc"
        else:                                  # a static gain: f_c = κ u
            spec = linear_state_space_spec(1, 1, 1)
            params = {"D[1,1]": problem.actuator.force_per_command}
            command["amd"], amd_force = ["actuator.u_1"], "actuator.y_1"
        comps["actuator"] = _component(fmus.get("actuator"), spec, params)
    pumps = {}
    if actuated:
        for a in problem.actuators:
            if a.dynamics is not None:
                pumps[a.name] = brace_actuator(a.name)
                comps[pumps[a.name]] = _component(
                    fmus.get("actuator_hydraulic"), hydraulic_actuator_spec(),
                    hydraulic_parameters(a.dynamics, values))
    sspec, sparams, ins, outs, logical = _structure(problem, values, with_amd, actuated)
    comps["structure"] = _component(
        fmus.get("structure" if actuated else "structure_uncontrolled"), sspec, sparams)
    var = {name: f"structure.{v}" for name, v in zip(logical, outs)}
    directions = problem.directions
    ground = {d: [f"structure.{ins[i]}"] for i, d in enumerate(directions)}
    forces: dict[str, str] = {}
    if with_amd:
        connect(amd_force, f"structure.{ins[len(directions)]}")
        forces["amd"] = amd_force
        if hydraulic:
            connect(var["stroke_velocity"], "actuator.xdot_a")
    if actuated:
        first = len(directions) + int(with_amd)
        for j, a in enumerate(problem.actuators):
            into = f"structure.{ins[first + j]}"
            if a.name in pumps:
                comp = pumps[a.name]
                command[a.name] = [f"{comp}.u"]
                connect(f"{comp}.fc", into)
                connect(var[f"brace_v_{j + 1}"], f"{comp}.xdot_a")
                forces[a.name] = f"{comp}.fc"
            else:
                command[a.name] = [into]
                forces[a.name] = var[f"brace_f_{j + 1}"]
    wanted = None if sensors is None else set(sensors) | set(fed_back)
    cutoffs = sensor_cutoffs(problem, values)
    readings: dict[str, str] = {}
    n = problem.structure.storeys
    for sen in problem.sensors:
        src = sensor_source(sen, n)
        if src not in var or (wanted is not None and sen.name not in wanted):
            continue
        out = var[src]
        for c, stage in enumerate(sensor_stages(problem, sen, cutoffs)):
            name = f"filter-{sen.name}-{c}"
            comps[name] = Component(fmu=BUILTIN + linear_state_space_spec(2, 1, 1).model_name,
                                    parameters=stage.fmu_parameters())
            connect(out, f"{name}.u_1")
            out = f"{name}.y_1"
        readings[sen.name] = out
    where = Outputs(var, forces, amd_mass(problem, values) if with_amd else math.nan)
    quantities = {}
    for q in problem.quantities:
        kind = QUANTITY_KINDS[q.kind]
        if (kind.needs_amd and not with_amd) or (q.actuator is not None
                                                 and q.actuator not in forces):
            continue
        quantities[q.name] = _simplest(*kind.terms(where, q))
    yielding = isinstance(problem.structure, ShearBuilding) and problem.structure.hysteresis
    floors = Floors(displacement=[var[f"x_{i}"] for i in range(1, n + 1)],
                    acceleration=[var[f"a_{i}"] for i in range(1, n + 1)])
    hysteresis = Hysteresis(
        restoring=[var[f"f_{i}"] for i in range(1, n + 1)],
        energy=[var[f"energy_{i}"] for i in range(1, n + 1)],
        yield_drift=[sparams[f"dy_{i}"] for i in range(1, n + 1)]) if yielding else Hysteresis()
    return PlantSystem(
        components=comps, connections=conns,
        ground_acceleration=ground if len(directions) > 1 else ground[directions[0]],
        command=(command if len(command) > 1 else next(iter(command.values()))) if command
        else [],
        control_force=forces.get("amd"), sensors=readings, quantities=quantities,
        floors=floors, hysteresis=hysteresis,
        substeps=substeps or problem.cosim.substeps or default_substeps(problem, values,
                                                                        case))
