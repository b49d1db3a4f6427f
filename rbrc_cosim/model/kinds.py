"""The registry of sensor and performance-quantity kinds: what each kind measures in the
design model (its output row q = P v + D u of eq. 8-9, or z of eq. 11), where the
co-simulation finds it among the structure FMU's outputs, and its unit. A new kind is one
entry here.

Output rows are built on a :class:`Rows` of the plant being assembled; in the
co-simulation a quantity is a linear combination of the built-in system's variables,
named by an :class:`Outputs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, Protocol


class Quantity(Protocol):
    """What a kind reads of a [[quantities]] entry (model/schemas.py's ``Quantity``)."""

    kind: str
    storey: int | None
    dof: str | None
    below: str | None
    combination: dict | None
    actuator: str | None

    @property
    def weights(self) -> tuple[tuple[int, float], ...]: ...


class Sensor(Protocol):
    """What a kind reads of a [[sensors]] entry (model/schemas.py's ``Sensor``)."""

    kind: str
    floor: int | None
    filter: str

State = Literal["x", "v", "a"]   # displacement, velocity, absolute acceleration of a DOF


class Rows:
    """The output rows of one plant under assembly (state v = [w_f, x, ẋ, y_f], eq. 8):
    a degree of freedom's displacement, velocity and absolute acceleration, and each
    actuator's force f = P v + D u (the AMD's is f_c of eq. 1)."""

    def __init__(self, n: int, n_dof: int, ix: int, iv: int, dtype, accel, n_u: int,
                 m_amd, attach: int, psi=None, forces=None, static=None):
        self.n, self.n_dof, self.ix, self.iv, self.dtype = n, n_dof, ix, iv, dtype
        self.static = static          # (S_v, S_u): a reduction's static correction of each
                                      # physical DOF's displacement, S_v v + S_u u
        self._accel = accel
        self.n_u, self.m_amd = n_u, m_amd   # u's width; the AMD's mass
        self.forces = forces or {}    # actuator name -> (P, D) of its force
        self.attach = attach          # the DOF the AMD acts on
        self.psi = psi                # physical DOFs from the coordinates (None: the same)

    def _unit(self, offset: int, dof: int):
        import numpy as np
        P = np.zeros((1, self.n), self.dtype)
        if self.psi is None:
            P[0, offset + dof] = 1.0
        else:
            P[0, offset:offset + self.psi.shape[1]] = self.psi[dof]
        return P, np.zeros((1, self.n_u), self.dtype)

    def state(self, state: State, dof: int):
        """(P, D) of a DOF's displacement, velocity or absolute acceleration."""
        if state == "x" and self.static is not None:
            P, D = self._unit(self.ix, dof)
            return P + self.static[0][[dof]], D + self.static[1][[dof]]
        if state == "x":
            return self._unit(self.ix, dof)
        if state == "v":
            return self._unit(self.iv, dof)
        return self._accel(dof)

    def combination(self, state: State, weights):
        """(P, D) of Σ c · (the DOF's state) over (DOF, c) in ``weights``."""
        P, D = 0.0, 0.0
        for dof, c in weights:
            p, d = self.state(state, dof)
            P, D = P + c * p, D + c * d
        return P, D

    def relative(self, state: State, dof: int, below: int | None):
        """(P, D) of DOF ``dof`` relative to DOF ``below`` (None: the ground)."""
        P, D = self.state(state, dof)
        if below is not None:
            Pb, Db = self.state(state, below)
            P, D = P - Pb, D - Db
        return P, D


class Outputs:
    """Where a built-in plant's system (:mod:`rbrc_cosim.model.builtin_plant`) has each
    logical output of its structure (x_i, v_i, a_i, amd_x, amd_v, amd_a, stroke,
    stroke_velocity, brace_f_j) as a "component.variable", each actuator's force, and
    the AMD's mass."""

    def __init__(self, variables: dict[str, str], forces: dict[str, str], m_amd: float):
        self._var = variables
        self.forces = forces          # actuator name -> the variable of its force
        self.m_amd = m_amd

    def one(self, name: str) -> tuple[float, dict[str, float]]:
        """(scale, terms) of the structure's output ``name``."""
        return 1.0, {self._var[name]: 1.0}

    def combination(self, prefix: str, weights) -> tuple[float, dict[str, float]]:
        """(scale, terms) of Σ c · (output PREFIX_{DOF+1}) over (DOF, c) in ``weights``."""
        terms: dict[str, float] = {}
        for dof, c in weights:
            v = self._var[f"{prefix}_{dof + 1}"]
            terms[v] = terms.get(v, 0.0) + float(c)
        return 1.0, terms


@dataclass(frozen=True)
class QuantityKind:
    """A performance quantity's kind (the ``kind`` of a [[quantities]] entry)."""

    name: str
    unit: str
    needs_amd: bool
    needs_storey: bool
    row: Callable[[Rows, Quantity], tuple]          # design model: (P, D)
    terms: Callable[[Outputs, Quantity], tuple]    # co-simulation: (scale, terms)
    needs_actuator: bool = False                      # names one of the problem's actuators

    def describe(self, q: Quantity) -> str:
        if self.needs_actuator:
            return f"{self.name} {q.actuator}"
        where = (f" {q.storey}" if q.storey else f" {q.dof}" + (f"−{q.below}" if q.below
                 else "") if q.dof else " (combination)" if q.combination else "")
        return self.name + where


# a drift and a floor's acceleration are combinations of DOFs (q.weights: a storey's two
# floors, or a linear structure's labelled DOFs); `needs_storey` says a kind needs them
QUANTITY_KINDS: dict[str, QuantityKind] = {k.name: k for k in (
    QuantityKind("drift", "m", False, True, lambda r, q: r.combination("x", q.weights),
                 lambda o, q: o.combination("x", q.weights)),
    QuantityKind("floor-acceleration", "m/s2", False, True,
                 lambda r, q: r.combination("a", q.weights),
                 lambda o, q: o.combination("a", q.weights)),
    QuantityKind("stroke", "m", True, False,
                 lambda r, q: r.relative("x", r.n_dof - 1, r.attach),
                 lambda o, q: o.one("stroke")),
    QuantityKind("force-per-actuator-mass", "m/s2", True, False,
                 lambda r, q: tuple(X / r.m_amd for X in r.forces["amd"]),
                 lambda o, q: (1.0 / o.m_amd, {o.forces["amd"]: 1.0})),
    QuantityKind("actuator-acceleration", "m/s2", True, False,
                 lambda r, q: r.state("a", r.n_dof - 1), lambda o, q: o.one("amd_a")),
    QuantityKind("actuator-force", "N", False, False, lambda r, q: r.forces[q.actuator],
                 lambda o, q: (1.0, {o.forces[q.actuator]: 1.0}), needs_actuator=True),
)}


@dataclass(frozen=True)
class SensorKind:
    """A sensor's kind (the ``kind`` of a [[sensors]] entry)."""

    name: str
    unit: str
    state: State


SENSOR_KINDS: dict[str, SensorKind] = {k.name: k for k in (
    SensorKind("displacement", "m", "x"),
    SensorKind("velocity", "m/s", "v"),
    SensorKind("acceleration", "m/s2", "a"),
)}


def measured_state(sensor: Sensor) -> State:
    """What reaches the sensor's filter (or its reading): the differentiator H_d reads the
    velocity (eq. 4, an approximate relative acceleration), every other sensor its kind's
    state."""
    return "v" if sensor.filter == "differentiator" else SENSOR_KINDS[sensor.kind].state


def sensor_source(sensor: Sensor, n_storeys: int) -> str:
    """The structure FMU output a sensor reads (floor N+1 is the AMD)."""
    prefix = measured_state(sensor)
    return f"amd_{prefix}" if sensor.floor == n_storeys + 1 else f"{prefix}_{sensor.floor}"


def sensor_units(problem, sensors=None) -> list[str]:
    """Each sensor's unit as records write it (UDUNITS: :func:`~rbrc_cosim.io.records
    .udunits`), in the order of ``sensors`` (default: the problem's)."""
    from rbrc_cosim.io.records import udunits
    names = [s.name for s in problem.sensors] if sensors is None else list(sensors)
    return [udunits(SENSOR_KINDS[problem.sensor(s).kind].unit) for s in names]
