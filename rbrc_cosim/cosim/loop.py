"""The closed-loop co-simulation's stepping loop: the FMUs of one case
(:mod:`~rbrc_cosim.cosim.wiring`) stepped at the control period Δt, with sensors, noise,
the controller (eq. 12), computational delay, D/A and A/D quantisation and saturation
between them.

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
of its force at the step's ends (a trapezoidal coupling, error O(h²)); the accelerations
read at the step's end feel the force there. Filter stages see the mean of their input
over each communication step. The tests measure the error against the exact monolithic
discretisation.

:func:`wire` instantiates the FMUs and connects their ports (which FMUs, ports and
stages); :func:`run_case` steps them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rbrc_cosim.cosim.binding import Port, Slave, unpack
from rbrc_cosim.cosim.control_law import delay_segments, quantiser
from rbrc_cosim.cosim.wiring import FmuPlant, default_substeps
from rbrc_cosim.design.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.specs import hydraulic_actuator_spec, linear_state_space_spec
from rbrc_cosim.model.kinds import sensor_source
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.stages import sensor_stages


class Diverged(RuntimeError):
    """The response left every plausible bound; carries the step where it happened."""

    def __init__(self, step: int, message: str):
        super().__init__(message)
        self.step = step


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


@dataclass(slots=True)
class Stage:
    """One filter-stage FMU on a sensor's reading: it reads the structure's output
    ``source`` (its first stage) or the stage ``previous`` before it."""

    source: int
    previous: int
    slave: Slave
    inp: Port
    out: Port


@dataclass
class Wiring:
    """The instantiated FMUs of one case and their ports."""

    structure: Slave
    structure_in: Port           # ag (and fc)
    structure_out: Port          # every output, in ``output_names`` order
    output_names: list[str]
    actuator: Slave | None = None
    actuator_in: Port | None = None     # u (and the stroke velocity, hydraulic)
    actuator_out: Port | None = None    # f_c
    stroke_velocity: int = -1           # its index among the structure's outputs
    stages: list[Stage] = field(default_factory=list)
    filtered: list[tuple[str, int]] = field(default_factory=list)  # sensor, its last stage
    reads: list[tuple[bool, int]] = field(default_factory=list)    # the controller's sensors:
    #                                     (from a filter stage?, structure output or stage)

    @property
    def slaves(self) -> list[Slave]:
        return [self.structure] + ([self.actuator] if self.actuator else []) + [
            s.slave for s in self.stages]

    def free(self) -> None:
        for s in self.slaves:
            s.free()


def wire(problem: Problem, plant: FmuPlant, controller: Controller | None,
         sensors: set[str] | None = None) -> Wiring:
    """Instantiate the case's FMUs with their parameters and connect them: structure,
    actuator, and one LinearStateSpace FMU per filter stage (:func:`sensor_stages`) on
    every reading that is recorded (``sensors``, default all) or fed back."""
    S = Slave(unpack(plant.structure, plant.structure_spec), "structure", plant.structure_params)
    out_names = list(plant.output_names)
    w = Wiring(S, S.port(list(plant.inputs)), S.port(list(plant.outputs)), out_names)
    try:
        if plant.has_amd:
            spec = (hydraulic_actuator_spec() if plant.hydraulic
                    else linear_state_space_spec(1, 1, 1))
            w.actuator = Slave(unpack(plant.actuator, spec), "actuator", plant.actuator_params)
            w.actuator_in = w.actuator.port(["u", "xdot_a"] if plant.hydraulic else ["u_1"])
            w.actuator_out = w.actuator.port(["fc"] if plant.hydraulic else ["y_1"])
            w.stroke_velocity = out_names.index("stroke_velocity")
        fspec = linear_state_space_spec(2, 1, 1)
        fed_back = set(controller.sensors) if controller is not None else set()
        wanted = None if sensors is None else set(sensors) | fed_back
        n = plant.n_storeys
        for sen in problem.sensors:
            src = sensor_source(sen, n)
            if src not in out_names or (wanted is not None and sen.name not in wanted):
                continue
            chain = sensor_stages(problem, sen, plant.filters)
            for c, stage in enumerate(chain):
                F = Slave(unpack(plant.filter_fmu, fspec), f"filter-{sen.name}-{c}",
                          stage.fmu_parameters())
                first = c == 0
                w.stages.append(Stage(out_names.index(src) if first else -1,
                                      -1 if first else len(w.stages) - 1, F,
                                      F.port(["u_1"]), F.port(["y_1"])))
            if chain:
                w.filtered.append((sen.name, len(w.stages) - 1))
        if controller is not None and controller.G.size:
            column = {name: j for j, (name, _) in enumerate(w.filtered)}
            w.reads = [(True, column[s]) if s in column else
                       (False, out_names.index(sensor_source(problem.sensor(s), n)))
                       for s in controller.sensors]
    except BaseException:
        w.free()
        raise
    return w


def _first_divergence(rec: np.ndarray, start: int, stop: int, n: int,
                      limit: float) -> int | None:
    """The first step of rec[start:stop] whose outputs are not finite or whose
    displacements exceed ``limit``: the loop checks blocks of 256 steps, the record is cut
    at the step itself."""
    blk = rec[start:stop]
    bad = ~np.all(np.isfinite(blk), axis=1) | np.any(np.abs(blk[:, :n]) > limit, axis=1)
    return start + int(np.argmax(bad)) if bad.any() else None


def run_case(problem: Problem, plant: FmuPlant, controller: Controller | None,
             ag: np.ndarray, noise: dict[str, np.ndarray], substeps: int | None = None,
             sensors: set[str] | None = None) -> CaseRun:
    """Step one case through the whole ground motion ``ag`` (one value per Δt).

    ``sensors``: the sensors whose filters are simulated (default all; the controller's
    own are always included). The others' filtered readings are not recorded.
    """
    w = wire(problem, plant, controller, sensors)
    try:
        return _step(problem, plant, w, controller, ag, noise,
                     substeps or problem.cosim.substeps or default_substeps(problem, plant))
    finally:
        w.free()


def _step(problem: Problem, plant: FmuPlant, w: Wiring, controller: Controller | None,
          ag: np.ndarray, noise: dict[str, np.ndarray], n_sub: int) -> CaseRun:
    """The hot loop (module docstring): no allocation and no Python-level FMU wrapper
    inside a step."""
    opts = problem.cosim
    dt = problem.dt
    K = len(ag)
    n = plant.n_storeys
    S, A = w.structure, w.actuator
    y_port, s_in = w.structure_out, w.structure_in
    a_in, a_out, i_sv = w.actuator_in, w.actuator_out, w.stroke_velocity
    stages, filters, read = w.stages, w.filtered, w.reads
    out_names = w.output_names
    rec = np.zeros((K, len(out_names)))
    ends = (np.zeros(len(out_names)), np.zeros(len(out_names)))
    cmd = np.zeros(K)
    force = np.zeros(K)
    row_bytes = rec.strides[0]
    base = rec.ctypes.data
    feeds = {st.previous for st in stages if st.previous >= 0}
    y_start = np.zeros(len(stages))
    y_end = np.zeros(len(stages))
    filt = np.zeros((K, len(filters)))
    # the structure's outputs at every communication point: the actuator needs its
    # velocity, the filters their input
    read_ends = bool(stages) or plant.hydraulic
    d_whole, segments = delay_segments(opts.delay, dt)
    frac = opts.delay - d_whole
    if len(segments) > 1:
        fixed = [s.unpacked.path for s in w.slaves if not s.unpacked.variable_step]
        if fixed:
            raise ProblemError(f"a computational delay of {opts.delay:g} Δt steps the FMUs "
                               f"by {frac:g} Δt and {1 - frac:g} Δt in turn, but "
                               f"'{fixed[0]}' declares canHandleVariableCommunicationStepSize"
                               "=\"false\": use a whole number of Δt as the delay")
    if read:
        G = controller.G
        n_p = G.shape[0] - 1
        z_noise = np.stack([noise[s] for s in controller.sensors], 1)
        zq = quantiser(opts.measurement_bits, opts.measurement_range)
    else:
        G, n_p = np.zeros((1, 0)), 0
    n_o = len(read)
    uq = quantiser(opts.command_bits, opts.command_range)
    ulim = opts.command_limit
    hist = [[0.0] * n_o for _ in range(n_p + 1)]
    applied = [0.0] * (d_whole + 2)     # commands waiting out the delay
    limit = opts.divergence_limit
    s_vals = s_in.values
    a_vals = a_in.values if A is not None else None
    do_s = S.f.do_step
    try:
        for k in range(K):
            S.get(y_port, base + k * row_bytes)
            row = rec[k]
            frow = filt[k]
            for j, st in enumerate(stages):
                st.slave.get(st.out)
                y_start[j] = st.out.values[0]
            for j, (_, last) in enumerate(filters):
                frow[j] = y_start[last]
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
            t_seg = k * dt                   # times as k·Δt + i·h, never accumulated: a
            for h_seg, lag in segments:      # fixed-step FMU sees exactly its steps
                u_now = applied[d_whole + lag]
                h = h_seg / n_sub
                for i_sub in range(n_sub):
                    t = t_seg + i_sub * h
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
                            if st := A.f.do_step(A.component, t, h, 1):
                                A.status(st, "fmi2DoStep", t)
                            A.get(a_out)
                            s_vals[1] = 0.5 * (f0 + a_out.values[0])
                        else:
                            s_vals[1] = f0
                    S.set(s_in)
                    if st := do_s(S.component, t, h, 1):
                        S.status(st, "fmi2DoStep", t)
                    if A is not None and not plant.hydraulic and (
                            st := A.f.do_step(A.component, t, h, 1)):
                        A.status(st, "fmi2DoStep", t)
                    if read_ends:
                        end = ends[0] if now is not ends[0] else ends[1]
                        if plant.hydraulic:
                            # the accelerations at the substep's end feel the force there,
                            # not the step's mean (a first-order lag in h otherwise)
                            s_vals[1] = a_out.values[0]
                            S.set(s_in)
                        S.get(y_port, end.ctypes.data)
                        # filters see the mean of their input over the step (trapezoid)
                        for j, st in enumerate(stages):
                            st.inp.values[0] = (0.5 * (now[st.source] + end[st.source])
                                                if st.source >= 0 else
                                                0.5 * (y_start[st.previous] + y_end[st.previous]))
                            st.slave.set(st.inp)
                            if code := st.slave.f.do_step(st.slave.component, t, h, 1):
                                st.slave.status(code, "fmi2DoStep", t)
                            if j in feeds:
                                st.slave.get(st.out)
                                y_end[j] = st.out.values[0]
                        if feeds:
                            y_start[:] = y_end
                        now = end
                    first = False
                t_seg += h_seg
            if (k & 255) == 255 or k == K - 1:
                first = _first_divergence(rec, max(0, k - 255), k + 1, n, limit)
                if first is not None:
                    raise Diverged(first, f"the response left every plausible bound at "
                                          f"t = {first * dt:.3f} s (|displacement| > "
                                          f"{limit:g} m or not finite)")
        return CaseRun(rec, out_names, cmd, force,
                       {name: filt[:, j] for j, (name, _) in enumerate(filters)}, False, K)
    except Diverged as e:
        m = e.step + 1
        return CaseRun(rec[:m], out_names, cmd[:m], force[:m],
                       {name: filt[:m, j] for j, (name, _) in enumerate(filters)}, True, m,
                       str(e))
