"""The built-in plant (:mod:`~rbrc_cosim.cosim.wiring`: our structure FMU, the actuator,
one LinearStateSpace FMU per filter stage on a sensor's reading) as a system of FMUs,
stepped by the general master (:mod:`rbrc_cosim.cosim.master`): one loop for every
plant.

The system: the actuator (listed first, so that it steps first in the cycle it forms with
a hydraulic actuator's stroke-velocity input), the structure, and the filter stages; the
ground acceleration into the structure, the command into the actuator, the actuator's
force into the structure, the structure's outputs into the first stage of each filtered
reading and each stage into the next. With an ideal actuator (a static gain) and one
communication step the coupling is exact; with actuator dynamics or filter stages the
master's mean coupling is second order in the communication step. The tests measure the
error against the exact monolithic discretisation.

Its run is the master's own record (:class:`~rbrc_cosim.cosim.master.SystemRun`), as a
``[plant]`` system's is: the plan names the floors, floor accelerations, sensors' readings,
control force and (a yielding building) the storeys' restoring forces and energies; the
performance quantities are computed from the structure's outputs here (a ``[plant]``
system names a variable for each). The run record is then assembled one way for every
plant (:func:`rbrc_cosim.cosim.run.run_dataset`).
"""

from __future__ import annotations

import numpy as np

from rbrc_cosim.cosim.binding import unpack
from rbrc_cosim.cosim.master import SystemRun, run_system
from rbrc_cosim.cosim.system_plan import Link, PlannedComponent, SystemPlan, finish_plan
from rbrc_cosim.cosim.wiring import FmuPlant, default_substeps
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.fmu.specs import hydraulic_actuator_spec, linear_state_space_spec
from rbrc_cosim.model.kinds import QUANTITY_KINDS, Columns, sensor_source
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.stages import sensor_stages


def brace_actuator(name: str) -> str:
    """The system component that is brace ``name``'s own actuator (it has dynamics)."""
    return f"actuator-{name}"


def builtin_plan(problem: Problem, plant: FmuPlant, controller: Controller | None,
                 sensors: set[str] | None, substeps: int) -> SystemPlan:
    """The case's FMUs as a system (module docstring): filter stages on every reading that
    is recorded (``sensors``, default all) or fed back."""
    comps: list[PlannedComponent] = []
    links: list[Link] = []
    conns: list[tuple] = []
    names = list(plant.output_names)
    fmu_out = dict(zip(names, plant.outputs))      # logical name -> the FMU's variable
    if plant.has_amd:
        spec = hydraulic_actuator_spec() if plant.hydraulic else linear_state_space_spec(1, 1, 1)
        ins, out = (["u", "xdot_a"], "fc") if plant.hydraulic else (["u_1"], "y_1")
        comps.append(PlannedComponent("actuator", unpack(plant.actuator, spec),
                                      plant.actuator_params, ins, [out]))
    pumped = {}                             # a brace with dynamics: its actuator's index
    for j, p in enumerate(plant.pumps):
        if p is not None:
            pumped[j] = len(comps)
            comps.append(PlannedComponent(brace_actuator(problem.actuators[j].name),
                                          unpack(plant.pump_fmu, hydraulic_actuator_spec()),
                                          p, ["u", "xdot_a"], ["fc"]))
            links.append(Link(len(comps) - 1, 0, -2, int(plant.has_amd) + j))
    structure = len(comps)
    ng = plant.n_ground                     # an ag input per shaking direction
    comps.append(PlannedComponent("structure", unpack(plant.structure, plant.structure_spec),
                                  plant.structure_params, list(plant.inputs[:ng]),
                                  list(plant.outputs)))
    links += [Link(structure, d, -1, d) for d in range(ng)]
    if plant.has_amd:
        comps[structure].inputs.append(plant.inputs[ng])
        links += [Link(0, 0, -2), Link(structure, ng, 0, 0)]
        conns.append((("actuator", comps[0].outputs[0]), ("structure", plant.inputs[ng])))
        if plant.hydraulic:
            sv = names.index("stroke_velocity")
            links.append(Link(0, 1, structure, sv))
            conns.append((("structure", plant.outputs[sv]), ("actuator", "xdot_a")))
    for j in range(len(plant.braces)):      # a brace's command (or force) is an input
        fmu_input = plant.inputs[ng + int(plant.has_amd) + j]
        comps[structure].inputs.append(fmu_input)
        at = len(comps[structure].inputs) - 1
        if j not in pumped:
            links.append(Link(structure, at, -2, int(plant.has_amd) + j))
            continue
        a = pumped[j]
        links.append(Link(structure, at, a, 0))
        conns.append(((comps[a].name, "fc"), ("structure", fmu_input)))
        v = names.index(f"brace_v_{j + 1}")
        links.append(Link(a, 1, structure, v))
        conns.append((("structure", plant.outputs[v]), (comps[a].name, "xdot_a")))
    read = {f"structure.{v}": (structure, i) for i, v in enumerate(plant.outputs)}
    if plant.has_amd:
        read["actuator.force"] = (0, 0)
    for j, a in pumped.items():
        read[f"{comps[a].name}.force"] = (a, 0)
    fed_back = set(controller.sensors) if controller is not None else set()
    wanted = None if sensors is None else set(sensors) | fed_back
    fspec = linear_state_space_spec(2, 1, 1)
    reads: dict[str, str] = {}
    n = plant.n_storeys
    for sen in problem.sensors:
        src = sensor_source(sen, n)
        if src not in names or (wanted is not None and sen.name not in wanted):
            continue
        source, out = (structure, names.index(src)), f"structure.{fmu_out[src]}"
        for c, stage in enumerate(sensor_stages(problem, sen, plant.filters)):
            name = f"filter-{sen.name}-{c}"
            comps.append(PlannedComponent(name, unpack(plant.filter_fmu, fspec),
                                          stage.fmu_parameters(), ["u_1"], ["y_1"]))
            links.append(Link(len(comps) - 1, 0, *source))
            conns.append(((comps[source[0]].name, comps[source[0]].outputs[source[1]]),
                          (name, "u_1")))
            source, out = (len(comps) - 1, 0), f"{name}.y_1"
            read[out] = source
        reads[sen.name] = out
    def per_floor(prefix):
        return [f"structure.{fmu_out[f'{prefix}_{i}']}" for i in range(1, n + 1)]
    yielding = bool(plant.yield_drift)
    return finish_plan(comps, links, conns, read, "the built-in plant", substeps=substeps,
                       sensors=reads, floors=per_floor("x"),
                       floor_accelerations=per_floor("a"),
                       control_force="actuator.force" if plant.has_amd else None,
                       sha256=plant.sha256, paths=plant.paths,
                       commanded=plant.has_amd or bool(plant.braces),
                       restoring=per_floor("f") if yielding else [],
                       energy=per_floor("energy") if yielding else [],
                       yield_drift=tuple(plant.yield_drift or ()))


def run_case(problem: Problem, plant: FmuPlant, controller: Controller | None,
             ag: np.ndarray, noise: dict[str, np.ndarray], substeps: int | None = None,
             sensors: set[str] | None = None) -> tuple[SystemRun, SystemPlan]:
    """Step one case through the whole ground motion ``ag`` (one value per Δt): the run of
    its system (module docstring) with the performance quantities, and the plan.

    ``sensors``: the sensors whose filters are simulated (default all; the controller's
    own are always included). The others' filtered readings are not recorded.
    """
    n_sub = substeps or problem.cosim.substeps or default_substeps(problem, plant)
    plan = builtin_plan(problem, plant, controller, sensors, n_sub)
    run = run_system(problem, plan, controller, ag, noise)
    run.quantities = performance_quantities(problem, run, plant)
    return run, plan


def performance_quantities(problem: Problem, run: SystemRun,
                           plant: FmuPlant) -> dict[str, np.ndarray]:
    """The true performance quantities q (eq. 21, without m) of a built-in plant's run,
    from the structure's outputs and the actuators' forces; those the case has no AMD for
    are left out."""
    m = run.steps_done
    outputs = (np.column_stack([run.values[f"structure.{v}"] for v in plant.outputs])
               if m else np.zeros((0, len(plant.outputs))))
    force = run.values["actuator.force"] if plant.has_amd else np.zeros(m)
    cols = Columns(outputs, list(plant.output_names), force, plant.m_amd,
                   actuator_forces(problem, run, plant, force))
    return {q.name: QUANTITY_KINDS[q.kind].extract(cols, q) for q in problem.quantities
            if (plant.has_amd or not QUANTITY_KINDS[q.kind].needs_amd)
            and (q.actuator is None or q.actuator in cols.forces)}


def actuator_forces(problem: Problem, run: SystemRun, plant: FmuPlant,
                    force: np.ndarray) -> dict[str, np.ndarray]:
    """Each actuator's force in one case's run: the AMD's from its actuator, a brace's
    from its own actuator's FMU if it has dynamics, else κ_j u_j from its command; none in
    the uncontrolled case."""
    out = {"amd": force} if plant.has_amd else {}
    if plant.braces:
        u = run.command.reshape(len(run.command), -1)
        first = int(plant.has_amd)
        for j, (a, kappa, pump) in enumerate(zip(problem.actuators, plant.braces,
                                                 plant.pumps)):
            out[a.name] = (run.values[f"{brace_actuator(a.name)}.force"] if pump is not None
                           else kappa * u[:, first + j])
    return out
