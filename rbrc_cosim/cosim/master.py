"""The general master: a planned system of FMUs (:mod:`rbrc_cosim.cosim.system_plan`)
stepped at the control period Δt with ``substeps`` communication steps, the sensors, noise,
controller, quantisation, saturation and delay (:mod:`rbrc_cosim.cosim.control_law`)
between the system's sensor outputs and its command input.

One control step k (t_k = kΔt), as in the built-in loop (:mod:`rbrc_cosim.cosim.loop`):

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

With a static-gain actuator (its output depends on the command alone) and one
communication step the coupling is exact, and the system's run equals the exact ZOH of
the closed loop; the tests check it to 1e-9 and check the coupling's second order.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from rbrc_cosim.cosim.binding import Port, Slave
from rbrc_cosim.cosim.control_law import ControlLaw, delay_segments
from rbrc_cosim.cosim.system_plan import SystemPlan
from rbrc_cosim.design.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.problem import Problem


@dataclass
class SystemRun:
    """One case's run of a system: every variable the ``[plant]`` names, one row per
    control step, by its "component.variable" name."""

    values: dict[str, np.ndarray]
    sensor_values: dict[str, np.ndarray]      # the left-limit readings the loop measured
    command: np.ndarray
    diverged: bool = False
    steps_done: int = 0
    message: str = ""
    quantities: dict[str, np.ndarray] = field(default_factory=dict)


class _Unit:
    """One component's instance, its ports, and two buffers of its outputs (at t and at
    t + h, by parity), ctypes arrays at fixed addresses: the hot loop passes addresses
    to fmi2GetReal / fmi2SetReal and indexes Python floats."""

    def __init__(self, slave: Slave, inputs: list[str], outputs: list[str]):
        self.slave = slave
        self.inp: Port = slave.port(inputs)
        self.out: Port = slave.port(outputs)
        n_i, n_o = max(len(inputs), 1), max(len(outputs), 1)
        self.iv = (ctypes.c_double * n_i)()
        self.iv_addr = ctypes.addressof(self.iv)
        self.buf = ((ctypes.c_double * n_o)(), (ctypes.c_double * n_o)())
        self.addr = tuple(ctypes.addressof(b) for b in self.buf)
        self.n_out = len(outputs)
        self.ground: list[int] = []          # inputs fed the ground acceleration
        self.command: list[int] = []         # inputs fed the command
        self.links: list[tuple] = []         # (input, source unit, output, factor, offset)

    def read(self, parity: int) -> None:
        s = self.slave
        if self.n_out and (st := s.f.get_real(s.component, self.out.vr_addr, self.n_out,
                                              self.addr[parity])):
            s.status(st, "fmi2GetReal")


def _instantiate(plan: SystemPlan) -> list[_Unit]:
    units: list[_Unit] = []
    try:
        for c in plan.components:
            u = _Unit(Slave(c.unpacked, c.name, c.parameters), c.inputs, c.outputs)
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
        elif lk.source == -2:
            u.command.append(lk.input)
        else:
            u.links.append((lk.input, units[lk.source], lk.output, lk.factor, lk.offset))
    return units


def run_system(problem: Problem, plan: SystemPlan, controller: Controller | None,
               ag: np.ndarray, noise: dict[str, np.ndarray]) -> SystemRun:
    """Step the system through the ground motion ``ag`` (one value per Δt)."""
    units = _instantiate(plan)
    try:
        return _run(problem, plan, units, controller, ag, noise)
    finally:
        for u in units:
            u.slave.free()


def _run(problem: Problem, plan: SystemPlan, units: list[_Unit],
         controller: Controller | None, ag: np.ndarray, noise: dict) -> SystemRun:
    """The hot loop (module docstring): no allocation and no FMU wrapper inside a step."""
    opts = problem.cosim
    dt = problem.dt
    K = len(ag)
    n_sub = plan.substeps
    d_whole, segments = delay_segments(opts.delay, dt)
    if len(segments) > 1:
        fixed = [c.unpacked.path for c in plan.components if not c.unpacked.variable_step]
        if fixed:
            raise ProblemError(f"a computational delay of {opts.delay:g} Δt steps the FMUs "
                               f"by fractions of Δt, but '{fixed[0]}' declares "
                               "canHandleVariableCommunicationStepSize=\"false\": use a "
                               "whole number of Δt as the delay")
    law = ControlLaw(opts, controller)
    fed = list(controller.sensors) if law.n_o else []
    sensor_at = [(units[c].buf, o) for c, o in (plan.read[plan.sensors[s]]
                                                for s in fed)]
    z_noise = (np.stack([noise[s] for s in fed], 1) if fed else np.zeros((K, 0))).tolist()
    measured = [[0.0] * len(fed) for _ in range(K)]
    cmd = [0.0] * K
    records = [np.full((K, max(u.n_out, 1)), np.nan) for u in units]
    rec_rows = [(r.ctypes.data, r.strides[0], u.addr, 8 * u.n_out)
                for r, u in zip(records, units) if u.n_out]
    applied = [0.0] * (d_whole + 2)
    names = list(plan.read)
    floors = [plan.read[e] for e in plan.floors]
    limit = opts.divergence_limit
    position = {i: p for p, i in enumerate(plan.step_order)}
    # per unit in stepping order, the links from units stepped before it in this step
    # (mean of their two values) and from the others (their value at t)
    stepping = []
    for i in plan.step_order:
        u = units[i]
        before = [lk for lk in u.links if position[units.index(lk[1])] < position[i]]
        after = [lk for lk in u.links if lk not in before]
        s = u.slave
        stepping.append((u, s.f.set_real, s.f.do_step, s.component, u.inp.vr_addr,
                         u.inp.n, u.iv, u.iv_addr, u.ground, u.command, before, after))
    # the components whose outputs feel their inputs at once: those feeding another
    # component are evaluated at t before the steps (a); those only recorded are read
    # after their step's inputs are set, at the first communication step of each Δt
    feeding = {id(lk[1]) for u in units for lk in u.links}
    evaluating = [units[i] for i in plan.eval_order if id(units[i]) in feeding]
    recorded_late = {id(units[i]) for i in plan.eval_order if id(units[i]) not in feeding}
    rows = {id(u): (r.ctypes.data, r.strides[0]) for r, u in zip(records, units)}
    # an instant component that feeds others and gets inputs from components stepped
    # before it: its outputs at t + h are read with those inputs at t + h (the roof's
    # acceleration at the step's end feels the force there, not the step's mean)
    instant = {id(units[i]) for i in plan.eval_order}
    stepping = [st + (id(st[0]) in {id(e) for e in evaluating} and not st[10],
                      rows[id(st[0])] if id(st[0]) in recorded_late else None,
                      bool(st[10]) and id(st[0]) in instant and id(st[0]) in feeding)
                for st in stepping]
    memmove = ctypes.memmove
    p = 0                               # buffers at t: buf[p]; at t + h: buf[1 - p]
    message, done = "", K
    for k in range(K):
        # 1-2: measure (left limit) and command
        if fed:
            z = measured[k]
            zn = z_noise[k]
            for j, (buf, o) in enumerate(sensor_at):
                z[j] = buf[p][o]
            u_k = law([a + b for a, b in zip(z, zn)])
        else:
            u_k = law(())
        cmd[k] = u_k
        applied.pop()
        applied.insert(0, u_k)
        g = float(ag[k])
        t_seg = k * dt
        first = True
        for h_seg, lag in segments:
            u_now = applied[d_whole + lag]
            h = h_seg / n_sub
            for i_sub in range(n_sub):
                t = t_seg + i_sub * h
                q = 1 - p
                # a: the outputs at t that feel the inputs at t
                for unit in evaluating:
                    iv = unit.iv
                    for j in unit.ground:
                        iv[j] = g
                    for j in unit.command:
                        iv[j] = u_now
                    for j, src, o, f, off in unit.links:
                        iv[j] = f * src.buf[p][o] + off
                    s = unit.slave
                    if st := s.f.set_real(s.component, unit.inp.vr_addr, unit.inp.n,
                                          unit.iv_addr):
                        s.status(st, "fmi2SetReal")
                    unit.read(p)
                if first:
                    for addr, stride, bufs, nbytes in rec_rows:
                        memmove(addr + k * stride, bufs[p], nbytes)
                # b: Gauss–Seidel steps
                for (unit, set_real, do_step, comp, vr, n_in, iv, iv_addr, ground, command,
                     before, after, evaluated, late, reeval) in stepping:
                    if not evaluated:
                        for j in ground:
                            iv[j] = g
                        for j in command:
                            iv[j] = u_now
                        for j, src, o, f, off in before:
                            b = src.buf
                            iv[j] = f * 0.5 * (b[p][o] + b[q][o]) + off
                        for j, src, o, f, off in after:
                            iv[j] = f * src.buf[p][o] + off
                        if n_in and (st := set_real(comp, vr, n_in, iv_addr)):
                            unit.slave.status(st, "fmi2SetReal")
                        if first and late is not None:
                            if st := unit.slave.f.get_real(comp, unit.out.vr_addr,
                                                           unit.n_out, late[0] + k * late[1]):
                                unit.slave.status(st, "fmi2GetReal")
                    if st := do_step(comp, t, h, 1):
                        unit.slave.status(st, "fmi2DoStep", t)
                    if reeval:
                        for j, src, o, f, off in before:
                            iv[j] = f * src.buf[q][o] + off
                        if st := set_real(comp, vr, n_in, iv_addr):
                            unit.slave.status(st, "fmi2SetReal")
                    unit.read(q)
                p = q
                first = False
            t_seg += h_seg
        if (k & 255) == 255 or k == K - 1:
            lo = max(0, k - 255)
            bad = np.zeros(k + 1 - lo, dtype=bool)
            for r in records:
                bad |= ~np.all(np.isfinite(r[lo:k + 1]), axis=1)
            for c, o in floors:
                bad |= np.abs(records[c][lo:k + 1, o]) > limit
            if bad.any():
                first_bad = lo + int(np.argmax(bad))
                done = first_bad + 1
                message = (f"the response left every plausible bound at t = "
                           f"{first_bad * dt:.3f} s (|displacement| > {limit:g} m or not "
                           "finite)")
                break
    values = {n: records[c][:done, o] for n, (c, o) in zip(names, (plan.read[n] for n in names))}
    meas = np.array(measured[:done]).reshape(done, len(fed))
    sensors = {s: meas[:, j] for j, s in enumerate(fed)}
    run = SystemRun(values, sensors, np.array(cmd[:done]), bool(message), done, message)
    run.quantities = {name: q.scale * (values[q.variable]
                                       - (values[q.minus] if q.minus else 0.0))
                      for name, q in plan.quantities.items()}
    return run
