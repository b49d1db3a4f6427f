"""The general master: a planned system of FMUs (:mod:`rbrc_cosim.cosim.system_plan`)
stepped at the control period Δt with ``substeps`` communication steps, the sensors, noise,
controller, quantisation, saturation and delay (:mod:`rbrc_cosim.cosim.control_law`)
between the system's sensor outputs and its command input.

One control step k (t_k = kΔt):

1. read the sensors' variables at t_k, with the inputs of the step before (the left
   limit: a reading cannot feel the command it produces);
2. z[k] = readings + noise, A/D quantised; u[k] = Σ_p G_p z[k−p], saturated, D/A quantised;
3. after the computational delay, the command and the ground acceleration ag[k] are the
   system's inputs; for each communication step of length h, at t = kΔt + i·h (never
   accumulated):

   a. the components whose outputs depend directly on their inputs (the model
      descriptions' ``dependencies``) get their inputs and give their outputs at t, in
      evaluation order; the run record's row k is read here (the right limit);
   b. the components are stepped in the Gauss–Seidel order: each gets its inputs from
      the outputs of the components before it in this step as the **mean of their values
      at t and t + h** (the best constant over the step of a smoothly varying signal: a
      second-order coupling) and from the others as their values at t, then steps from t
      to t + h, and its outputs at t + h are read — for a component whose outputs depend
      directly on those inputs and feed others, with the inputs set to their values at
      t + h first (the roof's acceleration at the step's end feels the actuator's force
      there, not the step's mean).

Python plans and instantiates; the steps above run in C (``master_kernel.c``, compiled
on first use like our FMUs, :mod:`rbrc_cosim.cosim.kernel`), which calls the FMUs'
fmi2SetReal / fmi2GetReal / fmi2DoStep through their function pointers: about 1 µs per
control step for Example 1 instead of 15 µs in Python (``bench/cosim_speed.py``). It
performs the same floating-point operations in the same order as the Python loop it
replaced (checked bit for bit on the hydraulic cycle before that loop was removed).
fmi2Warning is counted and logged after the run; any worse status ends the run with the
FMU's log.

With a static-gain actuator (its output depends on the command alone) and one
communication step the coupling is exact, and the system's run equals the exact ZOH of
the closed loop; the tests check it to 1e-9 and check the coupling's second order.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from rbrc_cosim.cosim import binding
from rbrc_cosim.cosim.binding import Port, Slave, fmu_name
from rbrc_cosim.cosim.control_law import ControlLaw, delay_segments
from rbrc_cosim.cosim.kernel import CALLS, Link, Run, Unit, master_run
from rbrc_cosim.cosim.system_plan import SystemPlan
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.problem import Problem


@dataclass
class SystemRun:
    """One case's run of a system: every variable the ``[plant]`` names, one row per
    control step, by its "component.variable" name."""

    values: dict[str, np.ndarray]
    sensor_values: dict[str, np.ndarray]      # the left-limit readings the loop measured
    command: np.ndarray                        # (steps,), or (steps, actuators) for several
    diverged: bool = False
    steps_done: int = 0
    message: str = ""
    quantities: dict[str, np.ndarray] = field(default_factory=dict)


class _Unit:
    """One component's instance and its ports, with the C loop's view of it: input values
    and two buffers of its outputs (at t and at t + h, by parity) at fixed addresses."""

    def __init__(self, slave: Slave, inputs: list[str], outputs: list[str]):
        self.slave = slave
        self.inp: Port = slave.port(inputs)
        self.out: Port = slave.port(outputs)
        self.iv = np.zeros(max(len(inputs), 1))
        self.buf = np.zeros((2, max(len(outputs), 1)))
        self.n_out = len(outputs)
        self.ground: list[int] = []          # inputs fed a ground acceleration
        self.ground_of: list[int] = []       # … and which direction's
        self.command: list[int] = []         # inputs fed a command
        self.command_of: list[int] = []      # … and which actuator's
        self.links: list[tuple] = []         # (input, source unit, output, factor, offset)

    def read(self, parity: int) -> None:
        if self.n_out:
            self.slave.get(self.out, self.buf[parity].ctypes.data)


def _instantiate(plan: SystemPlan) -> list[_Unit]:
    units: list[_Unit] = []
    try:
        for i, c in enumerate(plan.components):
            u = _Unit(Slave(c.unpacked, c.name, c.parameters, index=i), c.inputs, c.outputs)
            units.append(u)
            u.read(0)
            u.read(1)
    except BaseException:
        for u in units:
            u.slave.free()
        raise
    for lk in plan.links:
        u = units[lk.component]
        if lk.source == -1:
            u.ground.append(lk.input)
            u.ground_of.append(max(lk.output, 0))
        elif lk.source == -2:
            u.command.append(lk.input)
            u.command_of.append(max(lk.output, 0))
        else:
            u.links.append((lk.input, lk.source, lk.output, lk.factor, lk.offset))
    return units


def isolated(problem: Problem, plan: SystemPlan) -> bool:
    """Whether the run goes to a process of its own (:mod:`rbrc_cosim.cosim.isolation`):
    ``[cosim] isolation`` "always", or "auto" (the default) with any FMU not ours."""
    mode = problem.cosim.isolation
    return mode == "always" or (mode == "auto"
                                and not all(c.unpacked.ours for c in plan.components))


def run_system(problem: Problem, plan: SystemPlan, controller: Controller | None,
               ag: np.ndarray, noise: dict[str, np.ndarray]) -> SystemRun:
    """Step the system through the ground motion ``ag`` (one value per Δt): here, or for
    a system with FMUs that are not ours in a watched process of its own."""
    if isolated(problem, plan):
        from rbrc_cosim.cosim.isolation import Timeouts, Who, run_isolated
        who = [Who(str(c.unpacked.path), c.unpacked.identifier, c.name)
               for c in plan.components]
        limits = Timeouts(problem.cosim.fmu_timeout,
                          max(problem.cosim.fmu_timeout, problem.cosim.fmu_setup_timeout))
        return run_isolated(_run_here, (problem, plan, controller, ag, noise), who, limits)
    return _run_here(problem, plan, controller, ag, noise)


def _run_here(problem: Problem, plan: SystemPlan, controller: Controller | None,
              ag: np.ndarray, noise: dict[str, np.ndarray]) -> SystemRun:
    units = _instantiate(plan)
    try:
        return _run(problem, plan, units, controller, ag, noise)
    finally:
        for u in units:
            u.slave.free()


def _not_finite(plan: SystemPlan, units: list[_Unit], records: list[np.ndarray],
                row: int, dt: float) -> str:
    """Which FMU's output was not finite at ``row`` (NaN or inf is an FMU's fault, not
    a strong excitation's), or "" if every output was finite there. Our own FMUs'
    outputs overflow only under an absurd excitation, and are not blamed."""
    for c, u, rec in zip(plan.components, units, records):
        if c.unpacked.ours:
            continue
        bad = np.flatnonzero(~np.isfinite(rec[row, :u.n_out]))
        if bad.size:
            value = rec[row, bad[0]]
            return (f"{fmu_name(c.unpacked.path, c.unpacked.identifier, c.name)} gave "
                    f"{value} for its output '{c.outputs[bad[0]]}' at t = {row * dt:.6g} s "
                    "(a NaN or an infinity is the FMU's, not the response's)")
    return ""


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def _i32(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.int32).reshape(-1)


def _run(problem: Problem, plan: SystemPlan, units: list[_Unit],
         controller: Controller | None, ag: np.ndarray, noise: dict) -> SystemRun:
    """Fill the C loop's structures (:mod:`rbrc_cosim.cosim.kernel`) and run it once.

    Long, and kept whole: it fills one C struct field by field (the units, links, delay
    segments, control law), and the arrays it makes must stay alive until the C call
    returns; split, its parts would hand a dozen buffers back and forth."""
    opts = problem.cosim
    dt = problem.dt
    K = len(ag)
    d_whole, segments = delay_segments(opts.delay, dt)
    if len(segments) > 1:
        fixed = [c.unpacked.path for c in plan.components if not c.unpacked.variable_step]
        if fixed:
            raise ProblemError(f"a computational delay of {opts.delay:g} Δt steps the FMUs "
                               f"by fractions of Δt, but '{fixed[0]}' declares "
                               "canHandleVariableCommunicationStepSize=\"false\": use a "
                               "whole number of Δt as the delay")
    law = ControlLaw(opts, controller, max(1, len(problem.actuator_names)))
    fed = list(controller.sensors) if law.n_o else []
    keep = []                                   # every array the C loop points into

    def addr(a: np.ndarray) -> int:
        keep.append(a)
        return a.ctypes.data

    records = [np.full((K, max(u.n_out, 1)), np.nan) for u in units]
    position = {i: p for p, i in enumerate(plan.step_order)}
    # the components whose outputs feel their inputs at once: those feeding another
    # component are evaluated at t before the steps (a); those only recorded are read
    # after their step's inputs are set, at the first communication step of each Δt
    feeding = {lk[1] for u in units for lk in u.links}
    instant = set(plan.eval_order)
    evaluating = [i for i in plan.eval_order if i in feeding]
    c_units = (Unit * len(units))()
    for i, (u, cu) in enumerate(zip(units, c_units)):
        f = u.slave.f
        links = (Link * max(len(u.links), 1))()
        before = False
        for lk, (j, src, o, fac, off) in zip(links, u.links):
            lk.input, lk.source, lk.output = j, src, o
            lk.before = position[src] < position[i]
            before |= bool(lk.before)
            lk.factor, lk.offset = fac, off
        keep.append(links)
        cu.component = u.slave.component
        cu.set_real, cu.get_real, cu.do_step = (_address(f.set_real), _address(f.get_real),
                                                _address(f.do_step))
        cu.in_vr, cu.out_vr = u.inp.vr_addr, u.out.vr_addr
        cu.iv = addr(u.iv)
        cu.buf[0], cu.buf[1] = addr(u.buf[0]), addr(u.buf[1])
        cu.ground, cu.n_ground = addr(_i32(u.ground)), len(u.ground)
        cu.ground_of = addr(_i32(u.ground_of))
        cu.command, cu.n_command = addr(_i32(u.command)), len(u.command)
        cu.command_of = addr(_i32(u.command_of))
        cu.links, cu.n_links = ctypes.addressof(links), len(u.links)
        cu.record = addr(records[i]) if u.n_out else None
        cu.n_in, cu.n_out = u.inp.n, u.n_out
        cu.inputs_set = i in evaluating and not before
        cu.late = i in instant and i not in feeding
        # an instant component that feeds others and gets inputs from components stepped
        # before it: its outputs at t + h are read with those inputs at t + h (the roof's
        # acceleration at the step's end feels the force there, not the step's mean)
        cu.reeval = before and i in instant and i in feeding
    r = Run()
    r.units = ctypes.addressof(c_units)
    r.eval_order, r.n_eval = addr(_i32(evaluating)), len(evaluating)
    r.step_order, r.n_step = addr(_i32(plan.step_order)), len(plan.step_order)
    G = np.ascontiguousarray(law.G if law.n_o else np.zeros((1, law.n_u, 1)))
    r.G, r.n_lags, r.n_o, r.n_u = addr(G), len(G), law.n_o, law.n_u
    r.hist = addr(np.zeros(len(G) * max(law.n_o, 1)))
    r.z, r.u = addr(np.zeros(max(law.n_o, 1))), addr(np.zeros(law.n_u))
    if law.dynamic:
        r.dynamic, r.n_c = True, law.A.shape[0]
        r.Ac, r.Bc, r.Cc, r.Dc = (addr(X) for X in (law.A, law.B, law.C, law.D))
        r.xc, r.xn = addr(np.zeros(max(r.n_c, 1))), addr(np.zeros(max(r.n_c, 1)))
    at = [plan.read[plan.sensors[s]] for s in fed]
    r.sensor_unit, r.sensor_out = addr(_i32([c for c, _ in at])), addr(_i32([o for _, o in at]))
    fl = [plan.read[e] for e in plan.floors]
    r.floor_unit, r.floor_out = addr(_i32([c for c, _ in fl])), addr(_i32([o for _, o in fl]))
    r.n_floors = len(fl)
    ag = np.asarray(ag, dtype=float)
    ag = ag.reshape(len(ag), -1)               # a column per shaking direction
    r.ag, r.n_g = addr(np.ascontiguousarray(ag)), ag.shape[1]
    r.noise = addr(np.ascontiguousarray(np.stack([noise[s] for s in fed], 1) if fed
                                        else np.zeros((K, 1)), dtype=float))
    measured = np.zeros((K, max(len(fed), 1)))
    cmd = np.zeros((K, law.n_u))
    r.measured, r.cmd, r.K, r.dt = addr(measured), addr(cmd), K, dt
    r.n_segments = len(segments)
    for j, (h_seg, lag) in enumerate(segments):
        r.seg_h[j], r.seg_lag[j] = h_seg, lag
    r.d_whole, r.substeps, r.n_units = d_whole, plan.substeps, len(units)
    if law.zq is not None:
        r.zq_on, r.zq_lsb, r.zq_range = True, law.zq.lsb, law.zq.range
    if law.uq is not None:
        r.uq_on, r.uq_lsb, r.uq_range = True, law.uq.lsb, law.uq.range
    r.limit_on = law.limit is not None
    r.limit = law.limit or 0.0
    r.divergence_limit = opts.divergence_limit
    r.trace = ctypes.addressof(binding._TRACE[0]) if binding._TRACE else None
    master_run()(ctypes.byref(r))
    for u, cu in zip(units, c_units):
        if cu.warnings:
            u.slave.warned(cu.warnings, CALLS[cu.warn_call], cu.warn_t)
    if r.err_status:
        units[r.err_unit].slave.status(r.err_status, CALLS[r.err_call], r.err_t)
    done = int(r.done)
    message = ""
    if r.diverged_at >= 0:
        message = _not_finite(plan, units, records, int(r.diverged_at), dt) or (
            f"the response left every plausible bound at t = {r.diverged_at * dt:.3f} "
            f"s (|displacement| > {opts.divergence_limit:g} m)")
    names = list(plan.read)
    values = {n: records[c][:done, o] for n, (c, o) in zip(names, (plan.read[n] for n in names))}
    sensors = {s: measured[:done, j] for j, s in enumerate(fed)}
    command = cmd[:done, 0].copy() if law.n_u == 1 else cmd[:done].copy()
    run = SystemRun(values, sensors, command, bool(message), done, message)
    run.quantities = {name: q.scale * sum(c * values[v] for v, c in q.coefficients().items())
                      for name, q in plan.quantities.items()}
    return run
