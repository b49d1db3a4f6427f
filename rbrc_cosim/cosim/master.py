"""The closed-loop co-simulation master: the structure and actuator FMUs stepped at the
control period Δt, with sensors, noise, controller (eq. 12), computational delay, D/A and
A/D quantisation and saturation between them.

One control step k (t_k = kΔt):

1. read the structure's outputs at t_k (written straight into the record's row k);
2. measure: z[k] = sensor outputs + Gaussian noise, A/D quantised;
3. command: u[k] = Σ_p G_p z[k-p], saturated, D/A quantised;
4. apply it after the computational delay (whole steps d and a fraction δ of Δt: the
   previous command is held for the first δΔt), stepping structure and actuator with
   ``substeps`` communication steps per segment; the actuator force and the actuator
   velocity are exchanged at every communication step (explicit coupling).

With an ideal actuator (a static gain) the coupling is exact at one communication step.
With actuator dynamics the actuator is stepped first and the structure receives the mean
of its force at the step's ends (a trapezoidal coupling, error O(h²)); the default number
of communication steps makes h ≤ τ/20, τ the actuator's time constant (at least 10 per
Δt). The tests measure the error against the exact monolithic discretisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.build import build_fmu, sha256
from rbrc_cosim.fmu.specs import hydraulic_actuator_spec, linear_state_space_spec, shear_building_spec
from rbrc_cosim.fmu.specs import FmuSpec
from rbrc_cosim.model.plant import amd_mass, resolve, structure_mck
from rbrc_cosim.model.problem import HydraulicActuator, Problem, ShearBuilding
from rbrc_cosim.cosim.binding import Slave, unpack

CASES = ("uncontrolled", "passive", "controlled")


class Diverged(RuntimeError):
    """The response left every plausible bound; carries the step where it happened."""

    def __init__(self, step: int, message: str):
        super().__init__(message)
        self.step = step


@dataclass
class Plant:
    """The FMUs of one case, with their parameter values for θ."""

    structure: str            # path of the structure FMU
    structure_params: dict
    actuator: str | None
    actuator_params: dict
    hydraulic: bool
    n_storeys: int
    has_amd: bool
    m_amd: float = float("nan")
    sha256: dict = field(default_factory=dict)
    structure_spec: FmuSpec | None = None
    # the FMU's variable names behind the logical inputs (ag, fc) and outputs (x_1, ...)
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    filters: dict = field(default_factory=dict)   # sensor name -> filter ω0 (rad/s) at θ
    filter_fmu: str | None = None                  # the LinearStateSpace FMU they run on


def structure_state_space(M, C, K, Tc, n_floors: int):
    """A, B, C, D and output names of eq. (1) in the ShearBuilding FMU's conventions
    (inputs ag, fc; outputs x_i, v_i, a_i, then amd_x, amd_v, amd_a, stroke,
    stroke_velocity), for a structure given by its matrices (a LinearStateSpace FMU)."""
    nd = M.shape[0]
    has_amd = Tc.shape[1] == 1
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    B = np.zeros((2 * nd, 1 + has_amd))
    B[nd:, 0] = -1.0
    if has_amd:
        B[nd:, 1] = (Minv @ Tc)[:, 0]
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
                d[0] = 0.0                          # absolute: ẍ + ẍ_g
            out(f"{kind}_{i + 1}", c, d)
    if has_amd:
        s = nd - 1
        for name, c in (("amd_x", np.eye(2 * nd)[s]), ("amd_v", np.eye(2 * nd)[nd + s])):
            out(name, c, np.zeros(B.shape[1]))
        d = B[nd + s].copy()
        d[0] = 0.0
        out("amd_a", A[nd + s].copy(), d)
        c = np.zeros(2 * nd)
        c[s], c[s - 1] = 1.0, -1.0
        out("stroke", c, np.zeros(B.shape[1]))
        c = np.zeros(2 * nd)
        c[nd + s], c[nd + s - 1] = 1.0, -1.0
        out("stroke_velocity", c, np.zeros(B.shape[1]))
    Cm = np.array([r[0] for r in rows])
    Dm = np.array([r[1] for r in rows])
    return A, B, Cm, Dm, names


def _matrix_parameters(A, B, C, D) -> dict:
    p = {}
    for name, X in (("A", A), ("B", B), ("C", C), ("D", D)):
        for (i, j), v in np.ndenumerate(X):
            p[f"{name}[{i + 1},{j + 1}]"] = float(v)
    return p


def structure_parameters(problem: Problem, theta: dict, with_amd: bool) -> dict:
    st = problem.structure
    p = {}
    for i, m in enumerate(st.floor_mass, start=1):
        p[f"m_{i}"] = m
        p[f"k_{i}"] = resolve(st.stiffness_per_mass[i - 1], theta) * m
        p[f"c_{i}"] = resolve(st.damping_per_mass[i - 1], theta) * m
    if with_amd:
        ms = amd_mass(problem, theta)
        p["m_amd"] = ms
        p["k_amd"] = resolve(problem.amd.stiffness_per_mass, theta) * ms
        p["c_amd"] = resolve(problem.amd.damping_per_mass, theta) * ms
    bad = [k for k, v in p.items() if not (math.isfinite(v) and v >= 0)]
    if bad:
        raise ProblemError(f"structure parameters must be finite and ≥ 0: {bad}")
    return p


def plant_for(problem: Problem, theta: dict, case: str, fmus: dict | None = None) -> Plant:
    """The FMUs (built or taken from the cache, or given in ``fmus``) for one case."""
    fmus = fmus or {}
    n = problem.structure.storeys
    with_amd = case != "uncontrolled" and problem.amd is not None
    if isinstance(problem.structure, ShearBuilding):
        sspec = shear_building_spec(n, with_amd)
        params = structure_parameters(problem, theta, with_amd)
        names = tuple(v.name for v in sspec.outputs)
        fmu_in = ("ag", "fc") if with_amd else ("ag",)
        fmu_out = names
    else:
        M, C, K, Tc = structure_mck(problem, theta, with_amd)
        A, B, Cm, Dm, names = structure_state_space(M, C, K, Tc, n)
        sspec = linear_state_space_spec(A.shape[0], B.shape[1], Cm.shape[0])
        params = _matrix_parameters(A, B, Cm, Dm)
        names = tuple(names)
        fmu_in = tuple(v.name for v in sspec.inputs)
        fmu_out = tuple(v.name for v in sspec.outputs)
    spath = fmus.get("structure" if with_amd else "structure_uncontrolled") or build_fmu(sspec)
    unpack(spath, sspec)
    plant = Plant(str(spath), params, None, {}, False, n, with_amd, structure_spec=sspec,
                  inputs=fmu_in, outputs=fmu_out, output_names=names)
    plant.sha256[sspec.model_name] = sha256(spath)
    plant.filters = {s.name: float(resolve(s.cutoff, theta)) for s in problem.sensors
                     if s.cutoff is not None}
    if plant.filters or any(sensor_stages(problem, s, {}) for s in problem.sensors):
        fspec = linear_state_space_spec(2, 1, 1)
        plant.filter_fmu = str(build_fmu(fspec))
        plant.sha256[fspec.model_name] = sha256(plant.filter_fmu)
    if not with_amd:
        return plant
    plant.m_amd = amd_mass(problem, theta)
    act = problem.actuator
    if isinstance(act, HydraulicActuator):
        aspec = hydraulic_actuator_spec()
        params = {"beta": resolve(act.bulk_modulus, theta), "k_a": resolve(act.k_a, theta),
                  "k_q": resolve(act.k_q, theta), "V": resolve(act.volume, theta),
                  "A": resolve(act.area, theta)}
        plant.hydraulic = True
    else:
        aspec = linear_state_space_spec(1, 1, 1)   # a static gain: f_c = κ u
        params = {"A[1,1]": 0.0, "B[1,1]": 0.0, "C[1,1]": 0.0, "D[1,1]": act.force_per_command}
    apath = fmus.get("actuator") or build_fmu(aspec)
    unpack(apath, aspec)
    plant.actuator, plant.actuator_params = str(apath), params
    plant.sha256[aspec.model_name] = sha256(apath)
    return plant


def default_substeps(problem: Problem, plant: Plant) -> int:
    """Communication steps per Δt: 1 for a static actuator and no sensor filters (exact);
    with a hydraulic actuator, enough that a step is at most 1/20 of its time constant
    1/|A_f| (eq. 7); with filter stages between the structure and a sensor's reading
    (:func:`sensor_stages`: the accelerometers' dynamics, anti-aliasing, H_i or H_d), at
    least 20 per period of the fastest."""
    dt = problem.dt
    n = 1
    if plant.hydraulic:
        p = plant.actuator_params
        tau = p["V"] / (2.0 * p["beta"] * p["k_a"]) if p["k_a"] > 0 else math.inf
        n = int(max(1, math.ceil(20.0 * dt / tau))) if math.isfinite(tau) else 10
    for sensor in problem.sensors:
        for stage in sensor_stages(problem, sensor, plant.filters):
            w = math.sqrt(-stage["A[2,1]"])      # ω0² (filter_parameters)
            n = max(n, math.ceil(20.0 * dt * w / (2 * math.pi)))
    return n


@dataclass
class Controller:
    """u[k] = Σ_p G_p z[k-p] (eq. 12) over the named sensors."""

    sensors: tuple[str, ...]
    G: np.ndarray              # (N_p + 1, N_o)

    @classmethod
    def of(cls, layout, gains) -> "Controller":
        return cls(tuple(layout.sensors), layout.gain_matrices(np.asarray(gains, float))[:, 0, :])


def _quantiser(bits, rng_):
    if bits is None:
        return None
    lsb = 2.0 * rng_ / 2**bits
    return lambda x: min(max(round(x / lsb) * lsb, -rng_), rng_)


def sensor_output(problem: Problem, name: str, n: int) -> str:
    """The structure FMU output a sensor reads (before its filter, if it has one; a
    differentiator reads the velocity)."""
    s = problem.sensor(name)
    dof = "amd" if s.floor == n + 1 else str(s.floor)
    prefix = {"displacement": "x", "velocity": "v", "acceleration": "a"}[s.kind]
    if s.filter == "differentiator":
        prefix = "v"
    return f"amd_{prefix}" if dof == "amd" else f"{prefix}_{dof}"


def filter_parameters(cutoff: float, kind: str = "low-pass",
                      damping: float = 1.0 / math.sqrt(2.0)) -> dict:
    """H_i(s) = ω0²/(s² + 2ζω0 s + ω0²), or H_d(s) = ω0² s/(…), as a LinearStateSpace_2x1x1
    FMU (eq. 4; ζ = 1/√2 there)."""
    w = cutoff
    c = (0.0, 1.0) if kind == "differentiator" else (1.0, 0.0)
    return {"A[1,1]": 0.0, "A[1,2]": 1.0, "A[2,1]": -w * w, "A[2,2]": -2.0 * damping * w,
            "B[1,1]": 0.0, "B[2,1]": w * w, "C[1,1]": c[0], "C[1,2]": c[1], "D[1,1]": 0.0}


def sensor_stages(problem: Problem, sensor, filters: dict) -> list[dict]:
    """The filter stages between the structure and a sensor's reading, in signal order:
    an accelerometer's own dynamics ([cosim] accelerometer, ω_a²/(s² + 2ζ_aω_a s + ω_a²),
    acceleration sensors only), the data acquisition's anti-aliasing filter ([cosim]
    anti_aliasing) — both in the co-simulation only, not in the design model — then the
    sensor's own filter H_i or H_d (eq. 4), which the design model has too."""
    opts = problem.cosim
    chain = []
    if opts.accelerometer is not None and sensor.kind == "acceleration":
        chain.append(filter_parameters(opts.accelerometer, damping=opts.accelerometer_damping))
    if opts.anti_aliasing is not None:
        chain.append(filter_parameters(opts.anti_aliasing))
    if sensor.name in filters:
        chain.append(filter_parameters(filters[sensor.name], sensor.filter))
    return chain


@dataclass
class CaseRun:
    """The arrays of one case's run, one row per control step."""

    outputs: np.ndarray        # structure outputs (steps, n_outputs)
    output_names: list[str]
    command: np.ndarray
    force: np.ndarray
    filtered: dict = field(default_factory=dict)   # sensor name -> filter output (steps,)
    diverged: bool = False
    steps_done: int = 0
    message: str = ""


def run_case(problem: Problem, plant: Plant, controller: Controller | None,
             ag: np.ndarray, noise: dict[str, np.ndarray], substeps: int | None = None,
             sensors: set[str] | None = None) -> CaseRun:
    """Step one case through the whole ground motion ``ag`` (one value per Δt).

    ``sensors``: the sensors whose filters are simulated (default all; the controller's
    own are always included). The others' filtered readings are not recorded.
    """
    opts = problem.cosim
    dt = problem.dt
    K = len(ag)
    n = plant.n_storeys
    S = Slave(unpack(plant.structure, plant.structure_spec), "structure", plant.structure_params)
    slaves = [S]
    try:
        out_names = list(plant.output_names)
        y_port = S.port(list(plant.outputs))
        rec = np.zeros((K, len(out_names)))
        ends = (np.zeros(len(out_names)), np.zeros(len(out_names)))
        cmd = np.zeros(K)
        force = np.zeros(K)
        row_bytes = rec.strides[0]
        base = rec.ctypes.data
        A = None
        s_in = S.port(list(plant.inputs))
        if plant.has_amd:
            au = unpack(plant.actuator, hydraulic_actuator_spec() if plant.hydraulic
                        else linear_state_space_spec(1, 1, 1))
            A = Slave(au, "actuator", plant.actuator_params)
            slaves.append(A)
            a_in = A.port(["u", "xdot_a"] if plant.hydraulic else ["u_1"])
            a_out = A.port(["fc"] if plant.hydraulic else ["y_1"])
            i_sv = out_names.index("stroke_velocity")
        # sensor filters, one LinearStateSpace FMU per stage (sensor_stages); a stage
        # reads the structure or the stage before it
        fspec = linear_state_space_spec(2, 1, 1)
        stages = []            # (struct source index or -1, previous stage or -1, slave, in, out)
        final = {}             # sensor -> its last stage
        wanted = None if sensors is None else set(sensors) | set(
            controller.sensors if controller is not None else ())
        for sen in problem.sensors:
            src = sensor_output(problem, sen.name, n)
            if src not in out_names or (wanted is not None and sen.name not in wanted):
                continue
            chain = sensor_stages(problem, sen, plant.filters)
            for c, params in enumerate(chain):
                F = Slave(unpack(plant.filter_fmu, fspec), f"filter-{sen.name}-{c}", params)
                slaves.append(F)
                first_stage = c == 0
                stages.append((out_names.index(src) if first_stage else -1,
                               -1 if first_stage else len(stages) - 1, F,
                               F.port(["u_1"]), F.port(["y_1"])))
            if chain:
                final[sen.name] = len(stages) - 1
        feeds = {prev for _, prev, _, _, _ in stages if prev >= 0}
        filters = [(name, j) for name, j in final.items()]
        y_start = np.zeros(len(stages))
        y_end = np.zeros(len(stages))
        filt = np.zeros((K, len(filters)))
        n_sub = substeps or opts.substeps or default_substeps(problem, plant)
        # the structure's outputs at every communication point: the actuator needs its
        # velocity, the filters their input
        read_ends = bool(stages) or plant.hydraulic
        d_whole = int(math.floor(opts.delay + 1e-12))
        frac = opts.delay - d_whole
        segments = ([(frac * dt, 1), ((1.0 - frac) * dt, 0)] if frac > 1e-12 else [(dt, 0)])
        # controller: where each of its sensors is read (structure row or filter output)
        if controller is not None and controller.G.size:
            fidx = {name: j for j, (name, _) in enumerate(filters)}
            read = [(True, fidx[s]) if s in fidx else
                    (False, out_names.index(sensor_output(problem, s, n)))
                    for s in controller.sensors]
            G = controller.G
            n_p = G.shape[0] - 1
            z_noise = np.stack([noise[s] for s in controller.sensors], 1)
            zq = _quantiser(opts.measurement_bits, opts.measurement_range)
        else:
            read, G, n_p = [], np.zeros((1, 0)), 0
        n_o = len(read)
        uq = _quantiser(opts.command_bits, opts.command_range)
        ulim = opts.command_limit
        hist = [[0.0] * n_o for _ in range(n_p + 1)]
        applied = [0.0] * (d_whole + 2)     # commands waiting out the delay
        limit = opts.divergence_limit
        s_vals = s_in.values
        a_vals = a_in.values if A is not None else None
        do_s = S.f.do_step
        t = 0.0
        for k in range(K):
            S.get(y_port, base + k * row_bytes)
            row = rec[k]
            frow = filt[k]
            for j, (_, _, F, _, fo) in enumerate(stages):
                F.get(fo)
                y_start[j] = fo.values[0]
            for j, (_, st) in enumerate(filters):
                frow[j] = y_start[st]
            # measurement and command (eq. 12)
            u = 0.0
            if n_o:
                z = [(frow[i] if f else row[i]) + z_noise[k, j] for j, (f, i) in enumerate(read)]
                if zq is not None:
                    z = [zq(x) for x in z]
                hist.pop()
                hist.insert(0, z)
                for p in range(n_p + 1):
                    gp, zp = G[p], hist[p]
                    for j in range(n_o):
                        u += gp[j] * zp[j]
                if ulim is not None:
                    u = min(max(u, -ulim), ulim)
                if uq is not None:
                    u = uq(u)
            cmd[k] = u
            applied.pop()
            applied.insert(0, u)
            s_vals[0] = ag[k]
            now = row                        # structure outputs at the substep's start
            first = True
            for h_seg, lag in segments:
                u_now = applied[d_whole + lag]
                h = h_seg / n_sub
                for _ in range(n_sub):
                    if A is not None:
                        a_vals[0] = u_now
                        if plant.hydraulic:
                            a_vals[1] = now[i_sv]
                        A.set(a_in)
                        A.get(a_out)
                        f0 = a_out.values[0]
                        if first:
                            force[k] = f0
                        if plant.hydraulic:
                            # actuator first; the structure gets the step's mean force
                            # (trapezoid: second-order coupling instead of first-order)
                            if A.f.do_step(A.component, t, h, 1):
                                raise RuntimeError("fmi2DoStep failed in the actuator FMU")
                            A.get(a_out)
                            s_vals[1] = 0.5 * (f0 + a_out.values[0])
                        else:
                            s_vals[1] = f0
                    S.set(s_in)
                    if do_s(S.component, t, h, 1):
                        raise RuntimeError("fmi2DoStep failed in the structure FMU")
                    if A is not None and not plant.hydraulic and A.f.do_step(A.component, t, h, 1):
                        raise RuntimeError("fmi2DoStep failed in the actuator FMU")
                    if read_ends:
                        end = ends[0] if now is not ends[0] else ends[1]
                        if plant.hydraulic:
                            # the accelerations at the substep's end feel the force there,
                            # not the step's mean (a first-order lag in h otherwise)
                            s_vals[1] = a_out.values[0]
                            S.set(s_in)
                        S.get(y_port, end.ctypes.data)
                        # filters see the mean of their input over the step (trapezoid)
                        for j, (src, prev, F, fi, fo) in enumerate(stages):
                            fi.values[0] = (0.5 * (now[src] + end[src]) if src >= 0 else
                                            0.5 * (y_start[prev] + y_end[prev]))
                            F.set(fi)
                            if F.f.do_step(F.component, t, h, 1):
                                raise RuntimeError("fmi2DoStep failed in a sensor filter FMU")
                            if j in feeds:
                                F.get(fo)
                                y_end[j] = fo.values[0]
                        if feeds:
                            y_start[:] = y_end
                        now = end
                    t += h
                    first = False
            if (k & 255) == 255 or k == K - 1:
                blk = rec[max(0, k - 255):k + 1]
                if not np.all(np.isfinite(blk)) or np.abs(blk[:, :n]).max() > limit:
                    raise Diverged(k, f"the response diverged at t = {k * dt:.3f} s "
                                      f"(|displacement| > {limit:g} m or not finite): the "
                                      "closed loop is unstable")
        return CaseRun(rec, out_names, cmd, force,
                       {name: filt[:, j] for j, (name, _) in enumerate(filters)}, False, K)
    except Diverged as e:
        m = e.step + 1
        return CaseRun(rec[:m], out_names, cmd[:m], force[:m],
                       {name: filt[:m, j] for j, (name, _) in enumerate(filters)}, True, m,
                       str(e))
    finally:
        for sl in slaves:
            sl.free()
