"""A ``[plant]`` system (:mod:`rbrc_cosim.model.system`) made ready to step: its FMUs
found, built (``builtin:``) and read, its parameter values resolved at the run's θ, every
variable it names checked against the FMUs' model descriptions (exists, is Real, has the
causality its role needs), the components ordered and algebraic loops refused.

Order (documented for the master, :mod:`rbrc_cosim.cosim.master`):

- **stepping order** (Gauss–Seidel): a topological order of the connection graph
  (component A before B when an output of A feeds an input of B); where the graph has a
  cycle (a structure and a hydraulic actuator feed each other) the cycle is broken in the
  order the components are listed.
- **evaluation order** at an instant (after the inputs change, the outputs that depend
  directly on them, per the model description's ``dependencies``): the same rule on the
  graph of connections into inputs that some output depends on directly.
- an **algebraic loop** is a cycle of variables through connections and direct
  feedthrough (output depends on input); it is refused with the variables in it.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path

from rbrc_cosim.cosim.binding import Unpacked, unpack
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.build import build_fmu, sha256
from rbrc_cosim.fmu.specs import (
    FmuSpec,
    bouc_wen_building_spec,
    hydraulic_actuator_spec,
    linear_state_space_spec,
    shear_building_spec,
)
from rbrc_cosim.model.parameters import ParameterValues
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.system import (BUILTIN, PlantSystem, QuantityVariable, Reference,
                                     split_endpoint)

# our FMUs' model names: (pattern, how the error message shows it, the spec it makes)
_BUILTINS = (
    (r"ShearBuildingAMD_N(\d+)", "ShearBuildingAMD_N<n>",
     lambda n: shear_building_spec(int(n), True)),
    (r"ShearBuilding_N(\d+)", "ShearBuilding_N<n>",
     lambda n: shear_building_spec(int(n), False)),
    (r"BoucWenBuildingAMD_N(\d+)", "BoucWenBuildingAMD_N<n>",
     lambda n: bouc_wen_building_spec(int(n))),
    (r"HydraulicActuator", "HydraulicActuator", hydraulic_actuator_spec),
    (r"LinearStateSpace_(\d+)x(\d+)x(\d+)", "LinearStateSpace_<nx>x<nu>x<ny>",
     lambda a, b, c: linear_state_space_spec(int(a), int(b), int(c))),
)


def builtin_spec(name: str, where: str) -> FmuSpec:
    """The spec of ``builtin:NAME`` (our FMUs' model names: ShearBuildingAMD_N4, ...)."""
    for pattern, _, make in _BUILTINS:
        m = re.fullmatch(pattern, name)
        if m:
            try:
                return make(*m.groups())
            except ValueError as e:
                raise ProblemError(f"{where}: {e}") from None
    raise ProblemError(f"{where}: no built-in FMU '{name}'; built-in: "
                       f"{', '.join(shown for _, shown, _ in _BUILTINS)}")


@dataclass
class PlannedComponent:
    name: str
    unpacked: Unpacked
    parameters: dict[str, float]
    inputs: list[str] = field(default_factory=list)    # connected inputs, in port order
    outputs: list[str] = field(default_factory=list)   # outputs read, in port order


@dataclass(frozen=True)
class Link:
    """The value of an input: factor · (source output) + offset, or a system input."""

    component: int
    input: int                    # index in the component's ``inputs``
    source: int = -1              # component index; -1: the ground acceleration,
    output: int = -1              # -2: the command
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class SystemPlan:
    components: list[PlannedComponent]
    links: list[Link]
    step_order: list[int]
    eval_order: list[int]          # components whose outputs feel their inputs at once
    read: dict[str, tuple[int, int]]   # "component.variable" -> (component, output index)
    substeps: int                  # communication steps per Δt
    sensors: dict[str, str]        # sensor name -> "component.variable" it reads
    floors: list[str] = field(default_factory=list)   # floor displacements (divergence)
    quantities: dict[str, QuantityVariable] = field(default_factory=dict)
    control_force: str | None = None
    floor_accelerations: list[str] = field(default_factory=list)
    sha256: dict[str, str] = field(default_factory=dict)
    paths: dict[str, str] = field(default_factory=dict)
    source: str = ""               # the [plant] or the SSP file it came from
    commanded: bool = True         # False: no actuator (the uncontrolled case)
    restoring: list[str] = field(default_factory=list)   # a yielding storey's force, energy
    energy: list[str] = field(default_factory=list)
    yield_drift: tuple = ()        # and its yield drifts (the hysteresis records)


def _resolve_fmu(problem: Problem, where: str, fmu: str,
                 implements: str | None = None) -> tuple[Path, FmuSpec | None]:
    if fmu.startswith(BUILTIN):
        spec = builtin_spec(fmu[len(BUILTIN):], where)
        return Path(build_fmu(spec)), spec
    spec = builtin_spec(implements[len(BUILTIN):], where) if implements else None
    path = Path(fmu)
    if not path.is_absolute():
        path = Path(problem.folder or ".") / path
    if not path.is_file():
        raise ProblemError(f"{where}: FMU file '{fmu}' not found (looked at {path}; a "
                           "path is relative to the problem file)")
    return path, spec


def _value(setting, values: ParameterValues, where: str) -> float:
    if isinstance(setting, Reference):
        return float(values[setting.parameter]) * setting.scale
    if isinstance(setting, str):
        return float(values[setting])
    return float(setting)


def _variable(comp: PlannedComponent, var: str, where: str, roles: tuple[str, ...]):
    have = comp.unpacked.variables
    if var not in have:
        close = difflib.get_close_matches(var, list(have), 3)
        raise ProblemError(f"{where}: component '{comp.name}' ({comp.unpacked.path.name}) "
                           f"has no variable '{var}'"
                           + (f"; did you mean {', '.join(close)}?" if close else ""))
    v = have[var]
    if v.type != "Real" and not (v.type == "Integer" and roles == ("parameter",)):
        raise ProblemError(f"{where}: '{comp.name}.{var}' is of type {v.type}; the "
                           "co-simulation exchanges Real variables only")
    if v.causality not in roles:
        raise ProblemError(f"{where}: '{comp.name}.{var}' has causality '{v.causality}'; "
                           f"this role needs {' or '.join(roles)}")
    return v


def _order(n: int, edges: set[tuple[int, int]]) -> list[int]:
    """Kahn's topological order; ties and cycles broken by the listed order."""
    left = list(range(n))
    order = []
    while left:
        ready = [c for c in left if not any(a in left and a != c and b == c
                                            for a, b in edges)]
        pick = ready[0] if ready else left[0]
        order.append(pick)
        left.remove(pick)
    return order


def _algebraic_loop(comps: list[PlannedComponent], conns: list[tuple]) -> list[str] | None:
    """A cycle of variables through connections and direct feedthrough, or None."""
    succ: dict[str, list[str]] = {}
    for (sc, so), (ec, ei) in conns:
        succ.setdefault(f"{sc}.{so}", []).append(f"{ec}.{ei}")
    connected = {f"{ec}.{ei}" for _, (ec, ei) in conns}
    for c in comps:
        for o, deps in c.unpacked.dependencies.items():
            ins = [i for i in c.inputs if deps is None or i in deps]
            for i in ins:
                if f"{c.name}.{i}" in connected:
                    succ.setdefault(f"{c.name}.{i}", []).append(f"{c.name}.{o}")
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        path.append(v)
        for w in succ.get(v, ()):
            if state.get(w) == 1:
                return path[path.index(w):] + [w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        state[v] = 2
        path.pop()
        return None

    for v in list(succ):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return None


def plan_system(problem: Problem, values: ParameterValues, dt: float,
                system: PlantSystem | None = None, source: str = "[plant]") -> SystemPlan:
    """Resolve, read and check a system at the parameter values: the problem's
    ``[plant]``, or ``system`` (the built-in plant the model layer wrote,
    :func:`rbrc_cosim.model.builtin_plant.builtin_system`), named ``source`` in
    messages.

    Long, and kept whole: each check refers to what the ones before resolved (the FMUs'
    variables, the aliases, the connections), and a message names the system's own words;
    the resolution is one pass over the system description."""
    from rbrc_cosim.cosim.ssp import read_ssp
    system = problem.plant if system is None else system
    described: dict[str, tuple[str, dict]] = {}      # name -> (fmu, parameter settings)
    conns: list[tuple] = []                          # ((comp, out), (comp, in), factor, offset)
    aliases: dict[str, list[str]] = {}
    if system.ssp:
        ssp_path = Path(system.ssp)
        if not ssp_path.is_absolute():
            ssp_path = Path(problem.folder or ".") / ssp_path
        ssp = read_ssp(ssp_path)
        source = str(ssp_path)
        described = {n: (c.fmu, dict(c.parameters)) for n, c in ssp.components.items()}
        conns = list(ssp.connections)
        aliases = ssp.aliases
        for n, c in ssp.components.items():
            mine = system.components.get(n)
            if c.outside and (mine is None or mine.fmu is None):
                raise ProblemError(
                    f"{source}: component '{n}' loads its FMU from '{c.outside}', outside "
                    "the SSP file (an archive's or an .ssd's FMUs must be inside it); to "
                    f"use that file, name it in the problem: [plant.components.{n}] fmu = "
                    f"\"{c.outside}\"")
    for name, c in system.components.items():
        where = f"plant.components.{name}"
        if name not in described and c.fmu is None:
            raise ProblemError(f"{where}: the SSP file '{system.ssp}' has no component "
                               f"'{name}' (it has: {', '.join(described)})")
        fmu, params = described.get(name, (c.fmu, {}))
        described[name] = (c.fmu or fmu, params | dict(c.parameters))
    for i, cn in enumerate(system.connections):
        conns.append((split_endpoint(cn.start, ""), split_endpoint(cn.end, ""), 1.0, 0.0))

    comps: list[PlannedComponent] = []
    plan_sha, plan_paths = {}, {}
    for name, (fmu, settings) in described.items():
        where = f"plant.components.{name}"
        mine = system.components.get(name)
        path, spec = _resolve_fmu(problem, where, fmu, mine.implements if mine else None)
        u = unpack(path, spec)
        params = {k: _value(v, values, f"{where}.parameters.{k}") for k, v in settings.items()}
        comp = PlannedComponent(name, u, params)
        for k in params:
            v = _variable(comp, k, f"{where}.parameters.{k}", ("parameter",))
            if v.type == "Integer" and params[k] != int(params[k]):
                raise ProblemError(f"{where}.parameters.{k}: '{name}.{k}' is an Integer "
                                   f"parameter, got {params[k]:g}")
        if not u.variable_step and u.default_step and abs(
                dt / system.substeps / u.default_step
                - round(dt / system.substeps / u.default_step)) > 1e-9:
            raise ProblemError(f"{where}: the FMU cannot vary its communication step "
                               "(canHandleVariableCommunicationStepSize=\"false\") and its "
                               f"step is {u.default_step:g} s; Δt / substeps = "
                               f"{dt / system.substeps:g} s is not a whole number of them")
        comps.append(comp)
        plan_sha[u.identifier] = sha256(path)
        plan_paths[u.identifier] = str(path.resolve())
    index = {c.name: i for i, c in enumerate(comps)}

    def comp_of(cname: str, where: str) -> PlannedComponent:
        if cname not in index:
            raise ProblemError(f"{where}: no component '{cname}' (components: "
                               f"{', '.join(index)})")
        return comps[index[cname]]

    def expand(text: str, where: str) -> list[tuple[str, str]]:
        if text in aliases:
            return [split_endpoint(t, where) for t in aliases[text]]
        return [split_endpoint(text, where)]

    fed: dict[tuple[str, str], str] = {}

    def feed(c: str, v: str, by: str, where: str):
        comp = comp_of(c, where)
        _variable(comp, v, where, ("input",))
        if (c, v) in fed:
            raise ProblemError(f"{where}: input '{c}.{v}' is already fed by {fed[(c, v)]}")
        fed[(c, v)] = by
        if v not in comp.inputs:
            comp.inputs.append(v)

    def reads(c: str, v: str, where: str, roles=("output",)) -> tuple[int, int]:
        comp = comp_of(c, where)
        _variable(comp, v, where, roles)
        if v not in comp.outputs:
            comp.outputs.append(v)
        return index[c], comp.outputs.index(v)

    links: list[Link] = []
    pending = []
    for (sc, so), (ec, ei), factor, offset in conns:
        where = f"connection {sc}.{so} -> {ec}.{ei} ({source})"
        feed(ec, ei, f"{sc}.{so}", where)
        src = reads(sc, so, where)
        pending.append((ec, ei, src, factor, offset))
    # the ground acceleration of each direction and each actuator's command (source -1
    # and -2, output: the direction's or the actuator's index)
    for name, source, by, order in (("ground_acceleration", -1, "the ground acceleration",
                                     problem.directions),
                                    ("command", -2, "the command", problem.actuator_names)):
        for key, texts in system.fed(name).items():
            where = f"plant.{name}" + (f".{key}" if key is not None else "")
            for text in texts:
                for c, v in expand(text, where):
                    feed(c, v, by if key is None else f"{by} of '{key}'", where)
                    pending.append((c, v, (source, 0 if key is None else order.index(key)),
                                    1.0, 0.0))
    read = {}
    for where, text in system.endpoints():
        if where.startswith(("plant.ground_acceleration", "plant.command")):
            continue
        c, v = expand(text, where)[0]
        read[text] = reads(c, v, where, ("output", "local"))
    for c, v, (s, o), factor, offset in pending:
        ci = index[c]
        links.append(Link(ci, comps[ci].inputs.index(v), s, o, factor, offset))

    return finish_plan(comps, links, [(a, b) for a, b, _, _ in conns], read, source,
                       substeps=system.substeps, sensors=dict(system.sensors),
                       floors=list(system.floors.displacement),
                       quantities={k: system.quantity(k) for k in system.quantities},
                       control_force=system.control_force,
                       floor_accelerations=list(system.floors.acceleration),
                       sha256=plan_sha, paths=plan_paths,
                       commanded=any(system.fed("command").values()),
                       restoring=list(system.hysteresis.restoring),
                       energy=list(system.hysteresis.energy),
                       yield_drift=tuple(system.hysteresis.yield_drift))


def finish_plan(comps: list[PlannedComponent], links: list[Link], conns: list[tuple],
                read: dict, source: str, **fields) -> SystemPlan:
    """Refuse algebraic loops, order the components (module docstring), and make the
    plan."""
    loop = _algebraic_loop(comps, conns)
    if loop:
        raise ProblemError(f"{source}: an algebraic loop (outputs that depend directly on "
                           "inputs they feed, per the model descriptions' dependencies): "
                           + " -> ".join(loop))
    edges = {(lk.source, lk.component) for lk in links if lk.source >= 0}
    step_order = _order(len(comps), edges)

    def instant(c: PlannedComponent) -> bool:
        deps = c.unpacked.dependencies        # an output not listed: assume it may depend
        return bool(c.inputs) and any((d := deps.get(o)) is None or set(d) & set(c.inputs)
                                      for o in c.outputs)
    ft = {(lk.source, lk.component) for lk in links
          if lk.source >= 0 and instant(comps[lk.component])}
    eval_order = [i for i in _order(len(comps), ft) if instant(comps[i])]
    return SystemPlan(comps, links, step_order, eval_order, read, source=source, **fields)
