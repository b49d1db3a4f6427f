"""What a validated problem implies, derived once and in one place.

The tables of a problem file are checked by their pydantic models (``model/schemas.py``)
and against each other (``model/problem.py``) without reading any file. Then
:func:`derive` works out what the rest of the package reads from them:

- a linear structure's matrices, read from their files, K(θ) checked positive definite at
  the nominal and the actual values, and a modal reduction's basis at the nominal ones;
- each sensor's floor (from its DOF label), each quantity's DOF weights (a drift or an
  acceleration from `storey` or from labels), each actuator's location vector;
- a state-space controller's discrete matrices, read from their files.

It returns a new Problem built from copies of the tables, so the validated one is never
written to. Every fault is a ValueError naming the field, as a validator's would be;
:func:`rbrc_cosim.model.loading.parse_problem` turns it into one ProblemError line.
"""

from __future__ import annotations

import math

from rbrc_cosim.model.kinds import QUANTITY_KINDS
from rbrc_cosim.model.linear import LinearStructure, check_positive
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.schemas import Quantity, Sensor, _storey_weights


def derive(problem: Problem) -> Problem:
    """``problem`` with every derived value set (module docstring)."""
    structure = problem.structure
    linear = isinstance(structure, LinearStructure)
    if linear:
        structure = _linear_structure(problem)
    staged = problem.model_copy(update={"structure": structure})
    extra = sorted(set(problem.excitations) - set(problem.directions))
    if extra:      # after the structure, whose labels a misspelt direction fails first
        raise ValueError(f"[excitations] names {extra}, which are not shaking directions "
                         f"of the structure ({problem.directions}: `structure.ground`)")
    n = structure.storeys
    if linear and problem.amd is not None and problem.amd.dof is not None:
        structure.index(problem.amd.dof, "`amd.dof`")
    top = n + 1 if problem.amd else n
    sensors = []
    for s in problem.sensors:
        s = s.model_copy(update={"floor": _sensor_floor(staged, s, linear, n)})
        if s.floor > top:
            raise ValueError(f"sensor '{s.name}': floor {s.floor} does not exist (1..{top})")
        sensors.append(s)
    quantities = []
    for q in problem.quantities:
        q = q.model_copy()
        if QUANTITY_KINDS[q.kind].needs_storey:
            q._weights = _quantity_weights(staged, q, linear, n)
        quantities.append(q)
    actuators = []
    for a in problem.actuators:
        a = a.model_copy()
        loc = a.location if a.location is not None else {a.dof: 1.0}
        a._vector = tuple((structure.index(k, f"actuator '{a.name}'"), float(c))
                          for k, c in loc.items())
        actuators.append(a)
    controllers = {}
    for name, c in problem.controllers.items():
        if c.kind == "state-space":
            from rbrc_cosim.model.state_space import controller_matrices
            c = c.model_copy()
            c._matrices = controller_matrices(c, f"controllers.{name}", problem.folder,
                                              problem.dt, len(problem.commanded(name)))
        controllers[name] = c
    return staged.model_copy(update={"sensors": sensors, "quantities": quantities,
                                     "actuators": actuators, "controllers": controllers})


def _linear_structure(problem: Problem) -> LinearStructure:
    """A copy of the linear structure with its matrices read and checked, and its
    reduction's basis at the nominal values."""
    st = problem.structure.model_copy()
    st.load(problem.folder)
    for which in ("nominal", "actual"):
        vals = {k: (p.actual if which == "actual" and p.actual is not None else p.nominal)
                for k, p in problem.parameters.items()}
        if all(not isinstance(v, str) or v in vals for _, v in st.scales()):
            resolve = lambda v, vals=vals: vals[v] if isinstance(v, str) else v  # noqa: E731
            check_positive(st, resolve, which)
            if which == "nominal":
                st.set_basis(resolve)
    return st


def _sensor_floor(problem: Problem, s: Sensor, linear: bool, n: int) -> int:
    """A sensor's floor, given or from its `dof` label (a linear structure), so that the
    rest of the package reads one index (N+1: the AMD)."""
    if s.dof is None:
        if s.floor is None:
            raise ValueError(f"sensor '{s.name}': give its `floor`" +
                             (" or its `dof` label" if linear else ""))
        return s.floor
    if not linear:
        raise ValueError(f"sensor '{s.name}': a `dof` label needs a [structure] of kind "
                         "\"linear\"; a shear building's sensors give their `floor`")
    if s.dof == "amd":
        if problem.amd is None:
            raise ValueError(f"sensor '{s.name}': `dof` = \"amd\" needs an [amd]")
        floor = n + 1
    else:
        floor = problem.structure.index(s.dof, f"sensor '{s.name}'") + 1
    if s.floor is not None and s.floor != floor:
        raise ValueError(f"sensor '{s.name}': `floor` = {s.floor} and `dof` = '{s.dof}' "
                         f"(index {floor}) disagree; give one of them")
    return floor


def _quantity_weights(problem: Problem, q: Quantity, linear: bool, n: int) -> tuple:
    """(DOF index, coefficient) of a drift (x_dof − x_below) or a floor's acceleration,
    from ``storey`` (a storey i: floors i and i−1) or from labels."""
    labelled = q.dof is not None or q.combination is not None
    where = f"quantity '{q.name}'"
    if not labelled:
        if q.below is not None:
            raise ValueError(f"{where}: `below` goes with `dof`")
        if q.storey is None or q.storey > n:
            raise ValueError(f"{where}: `storey` must be 1..{n}, got {q.storey}"
                             + (" (or give `dof` labels)" if linear else ""))
        return _storey_weights(q.kind, q.storey)
    if not linear:
        raise ValueError(f"{where}: DOF labels need a [structure] of kind \"linear\"; a "
                         "shear building's quantities give their `storey`")
    if q.storey is not None or (q.dof is not None and q.combination is not None):
        raise ValueError(f"{where}: give one of `storey`, `dof` (with `below`), "
                         "`combination`")
    st = problem.structure
    if q.combination is not None:
        if not q.combination or q.below is not None:
            raise ValueError(f"{where}: `combination` maps DOF labels to coefficients, "
                             "without `below`")
        out = [(st.index(k, f"{where}.combination"), float(c))
               for k, c in q.combination.items()]
        if any(not math.isfinite(c) for _, c in out):
            raise ValueError(f"{where}: a `combination` coefficient is not finite")
        return tuple(out)
    if q.below is not None and q.kind != "drift":
        raise ValueError(f"{where}: `below` is for a drift")
    out = [(st.index(q.dof, where), 1.0)]
    if q.below is not None:
        out.append((st.index(q.below, f"{where}.below"), -1.0))
    return tuple(out)
