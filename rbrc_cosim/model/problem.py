"""Problem descriptions: a TOML file read into validated plain objects.

A problem states the structure, the AMD and actuator, the excitation model, the uncertain
parameters and their priors, the sensors, the performance quantities with their thresholds,
T and Δt, and named controller configurations (which sensors, which lags p have free G_p in
eq. 12). Numbers may be replaced by the name of an entry of ``[parameters]``; the models
resolve such references against a parameter vector θ.

Built-in problems are TOML files shipped in :mod:`rbrc_cosim.examples`.
"""

from __future__ import annotations

import math
from typing import Annotated, Union

from pydantic import Field, field_validator, model_validator

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.kinds import QUANTITY_KINDS
from rbrc_cosim.model.linear import LinearStructure
from rbrc_cosim.model.system import PlantSystem
from rbrc_cosim.model.schemas import (  # noqa: F401 - the tables, named here too
    _finite_positive,
    _Strict,
    Prior,
    DesignRange,
    Parameter,
    HYSTERESIS_FIELDS,
    Hysteresis,
    ShearBuilding,
    check_hysteresis,
    Matrices,
    AMD,
    IdealActuator,
    HydraulicActuator,
    ForceActuator,
    MAX_ACTUATORS,
    WhiteNoise,
    KanaiTajimi,
    Sensor,
    Quantity,
    MAX_LAG,
    Value,
    _storey_weights,
    ControllerConfig,
    Cosim,
    Benchmark,
)


class Problem(_Strict):
    title: str = ""
    dt: float
    duration: float
    structure: Annotated[Union[ShearBuilding, Matrices, LinearStructure],
                         Field(discriminator="kind")]
    amd: AMD | None = None
    actuator: Annotated[Union[IdealActuator, HydraulicActuator],
                        Field(discriminator="kind")] = IdealActuator(kind="ideal")
    actuators: list[ForceActuator] = Field([], max_length=MAX_ACTUATORS - 1)
    excitation: Annotated[Union[WhiteNoise, KanaiTajimi], Field(discriminator="kind")]
    excitations: dict[str, Annotated[Union[WhiteNoise, KanaiTajimi],
                                     Field(discriminator="kind")]] = Field(
        {}, description="a shaking direction's own excitation (a [structure] `ground` list),"
        " by direction; a direction without one has `[excitation]`")
    parameters: dict[str, Parameter] = {}
    sensors: list[Sensor] = []
    quantities: list[Quantity] = []   # none: a problem only to identify from
    controllers: dict[str, ControllerConfig] = {}
    cosim: Cosim = Cosim()
    benchmark: Benchmark | None = None
    plant: PlantSystem | None = None   # the evaluation plant as a system of FMUs
    paper: dict = {}
    name: str = ""
    folder: str = ""    # the problem file's folder: what a [plant]'s file paths are relative to
    # the values the file marks "# ASSUMED" (a placeholder `rbrc import` wrote): "key (line n)"
    placeholders: tuple[str, ...] = ()

    @field_validator("dt", "duration")
    @classmethod
    def _pos(cls, v, info):
        return _finite_positive(info.field_name, v)

    @model_validator(mode="after")
    def _times(self):
        if self.dt >= self.duration:
            raise ValueError(f"`dt` ({self.dt} s) must be below `duration` ({self.duration} s)")
        if self.duration / self.dt > MAX_STEPS:
            raise ValueError(f"`duration` / `dt` = {self.duration / self.dt:.3g} steps; at "
                             f"most {MAX_STEPS:.0e} are supported")
        return self

    @model_validator(mode="after")
    def _reduction(self):
        st = self.structure
        if isinstance(st, LinearStructure) and st.reduction is not None and \
                st.reduction.static:
            white = [d for d in self.directions
                     if self.excitation_for(d).kind == "white-noise"]
            if white:
                raise ValueError(
                    "`structure.reduction.static`: the correction carries the ground "
                    "acceleration straight into the displacements, and white-noise ground "
                    f"motion (direction {', '.join(white)}) has no finite variance there; "
                    "give the excitation a filter (kind = \"kanai-tajimi\") or drop `static`")
        return self

    @model_validator(mode="after")
    def _references(self):
        """What the tables say of each other, in this order: the parameters' references
        and values, unique names, where sensors, quantities and actuators are, the
        controllers, the [plant] system. What needs the structure's matrices (DOF labels,
        floors, K(θ) positive) is checked where it is derived, in
        :func:`rbrc_cosim.model.derivation.derive`."""
        params = self._check_parameters()
        sensor_names, names = self._check_names()
        self._check_kinds()
        self._check_controllers(sensor_names)
        if self.controllers and not self.actuator_names:
            raise ValueError("controllers need an actuator to act through: an [amd] or "
                             "[[actuators]]")
        if self.plant is not None:
            self._check_plant(params, sensor_names, names)
        return self

    def _check_parameters(self) -> set[str]:
        """Every reference names a parameter, every positive field is a well-scaled
        number, every parameter is used (a linear structure's) and its values and prior
        are valid."""
        params = set(self.parameters)
        for path, v in _values(self):
            if isinstance(v, str) and v != "eq31" and v not in params:
                raise ValueError(f"`{path}` refers to parameter '{v}', which [parameters] "
                                 f"does not define (defined: {sorted(params)})")
        for path, v in _values(self):
            key = path.split(".")[-1].split("[")[0]
            if isinstance(v, (int, float)) and key in _POSITIVE and not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"`{path}` = {v}: must be a finite number > 0")
            if isinstance(v, (int, float)) and key in _POSITIVE and not (
                    SMALLEST <= v <= LARGEST):
                raise ValueError(f"`{path}` = {v}: must lie between {SMALLEST:g} and "
                                 f"{LARGEST:g}, where the model's matrices stay well scaled")
        used = {v for _, v in _values(self) if isinstance(v, str)}
        used |= {ref for _, ref in self.plant.references()} if self.plant else set()
        idle = [k for k in self.parameters if k not in used]
        if idle and isinstance(self.structure, LinearStructure):   # a substructure's scale
            raise ValueError(f"parameter '{idle[0]}' is used by no field (it scales nothing "
                             "and sets nothing): refer to it, or remove it from [parameters]")
        for name, p in self.parameters.items():
            _check_parameter_value(self, name, p.nominal, "nominal")
            if p.actual is not None:
                _check_parameter_value(self, name, p.actual, "actual")
            p.check_prior(name)
        return params

    def _check_names(self) -> tuple[list[str], list[str]]:
        """Sensor and quantity names: unique, and not shared between the two."""
        sensor_names = [s.name for s in self.sensors]
        if len(set(sensor_names)) != len(sensor_names):
            raise ValueError(f"sensor names must be unique, got {sensor_names}")
        names = [q.name for q in self.quantities]
        if len(set(names)) != len(names):
            raise ValueError(f"quantity names must be unique, got {names}")
        both = sorted(set(names) & set(sensor_names))
        if both:
            raise ValueError(f"a quantity and a sensor may not share a name: {both}")
        return sensor_names, names

    def _check_kinds(self) -> None:
        """What each quantity's kind needs, where the AMD's DOF and the actuators may be
        given."""
        linear = isinstance(self.structure, LinearStructure)
        if self.amd is not None and self.amd.dof is not None and not linear:
            raise ValueError("`amd.dof` needs a [structure] of kind \"linear\" (a shear "
                             "building's AMD is on its roof)")
        for q in self.quantities:
            kind = QUANTITY_KINDS[q.kind]
            if kind.needs_amd and self.amd is None:
                raise ValueError(f"quantity '{q.name}' ({q.kind}) needs an [amd]")
            if kind.needs_actuator != (q.actuator is not None):
                raise ValueError(f"quantity '{q.name}': `actuator` goes with kind "
                                 "\"actuator-force\", which needs it")
            if kind.needs_actuator and q.actuator not in self.actuator_names:
                raise ValueError(f"quantity '{q.name}': unknown actuator '{q.actuator}' "
                                 f"(actuators: {self.actuator_names})")
        names = [a.name for a in self.actuators]
        if self.actuators and not linear:
            raise ValueError("[[actuators]] need a [structure] of kind \"linear\" (their "
                             "locations are DOF labels); a shear building has its [amd]")
        if len(set(names)) != len(names) or "amd" in names:
            raise ValueError(f"actuator names must be unique and not \"amd\" (the AMD's "
                             f"own), got {names}")
    def _check_controllers(self, sensor_names: list[str]) -> None:
        """Each controller configuration against the sensors, actuators and parameters
        (a state-space one's matrices are read in the derivation)."""
        for cname, c in self.controllers.items():
            _check_commands(self, cname, c)
            for s in c.sensors:
                if s not in sensor_names:
                    raise ValueError(f"controller '{cname}': unknown sensor '{s}' "
                                     f"(sensors: {sensor_names})")
            if c.kind == "output-feedback" and bool(c.sensors) != bool(c.lags):
                raise ValueError(f"controller '{cname}': give both `sensors` and `lags`, "
                                 "or neither (passive)")
            for k in c.paper_parameters:
                if k not in self.parameters or self.parameters[k].design is None:
                    raise ValueError(f"controller '{cname}': `paper_parameters` sets '{k}', "
                                     "which is not a design parameter")
            free = sum(map(sum, free_pattern(self, cname))) * len(c.lags)
            if c.paper_gains is not None and len(c.paper_gains) != free:
                more = (f" (it commands {', '.join(self.commanded(cname))}: name its "
                        "`actuators`)" if len(self.commanded(cname)) > 1 else "")
                raise ValueError(f"controller '{cname}': `paper_gains` has "
                                 f"{len(c.paper_gains)} values, the configuration {free}"
                                 + more)

    @property
    def directions(self) -> list[str]:
        """The ground's shaking directions: a linear structure's `ground`, else one."""
        st = self.structure
        return st.directions if isinstance(st, LinearStructure) else ["x"]

    def excitation_for(self, direction: str):
        """The excitation model of one shaking direction."""
        return self.excitations.get(direction, self.excitation)

    @property
    def actuator_names(self) -> list[str]:
        """The actuators a controller can command, in the order of u: \"amd\" (if there
        is an [amd]), then the [[actuators]] in file order."""
        return (["amd"] if self.amd is not None else []) + [a.name for a in self.actuators]

    def commanded(self, controller: str) -> list[str]:
        """The actuators ``controller`` commands (its `actuators`, default all)."""
        c = self.controller_config(controller)
        return list(c.actuators) if c.actuators is not None else self.actuator_names

    def _check_plant(self, params: set, sensor_names: list, quantity_names: list) -> None:
        pl = self.plant
        for name, have, what in (("command", self.actuator_names, "actuator"),
                                 ("ground_acceleration", self.directions,
                                  "shaking direction")):
            fed = pl.fed(name)
            if have and not any(fed.values()):
                raise ValueError(f"`plant.{name}`: name the input(s) it feeds "
                                 "(\"component.variable\"); the problem has "
                                 f"{what}s {', '.join(have)}")
            if not have and any(fed.values()):
                raise ValueError(f"`plant.{name}` feeds {fed}, but the problem has no "
                                 f"{what} ([amd] or [[actuators]])")
            if None in fed and len(have) > 1:
                raise ValueError(f"`plant.{name}`: the problem has {len(have)} {what}s "
                                 f"({', '.join(have)}); give a table, {what} = input(s)")
            if None not in fed:
                _same_names(f"plant.{name}", list(fed), have, f"the problem's {what}s",
                            f"must feed an input of each of the problem's {what}s")
        for where, ref in pl.references():
            if ref not in params:
                raise ValueError(f"`{where}` refers to parameter '{ref}', which [parameters] "
                                 f"does not define (defined: {sorted(params)})")
        for group, have, given in (("sensors", sensor_names, pl.sensors),
                                   ("quantities", quantity_names, pl.quantities)):
            _same_names(f"plant.{group}", list(given), have, f"the problem's [[{group}]]",
                        f"must say which variable gives each of the problem's {group}")

    # -- convenience -------------------------------------------------------------------
    @property
    def amd_dof(self) -> int:
        """The index of the DOF the AMD acts on (its own DOF comes after the structure's)."""
        st = self.structure
        if isinstance(st, LinearStructure) and self.amd is not None:
            return st.index(self.amd.dof, "`amd.dof`") if self.amd.dof else st.default_amd_dof
        return st.storeys - 1

    @property
    def uncertain(self) -> list[str]:
        """Names of the parameters with a prior, in file order: the θ of eq. (25)."""
        return [k for k, p in self.parameters.items() if p.prior is not None]

    def controller_config(self, name: str) -> ControllerConfig:
        if name not in self.controllers:
            raise ProblemError(f"unknown controller '{name}'; this problem defines: "
                               f"{', '.join(self.controllers) or 'none'}")
        return self.controllers[name]

    def sensor(self, name: str) -> Sensor:
        return next(s for s in self.sensors if s.name == name)

    @property
    def designed(self) -> list[str]:
        """Names of the design parameters (optimised with the gains), in file order."""
        return [k for k, p in self.parameters.items() if p.design is not None]

    def designed_for(self, controller: str) -> list[str]:
        """The design parameters that ``controller``'s design model depends on: those
        referenced outside the sensors, or by a sensor the controller reads (C1 of
        Example 2 reads unfiltered accelerations, so the filter's ω_c is not among its)."""
        used = set(self.controller_config(controller).sensors)

        def read(path: str) -> bool:
            if not path.startswith("sensors["):
                return True
            return self.sensors[int(path[len("sensors["):path.index("]")])].name in used

        refs = {v for path, v in _values(self) if isinstance(v, str) and read(path)}
        return [k for k in self.designed if k in refs]

    def with_values(self, values: dict[str, float]) -> "Problem":
        """A copy with the named parameters fixed at the given values (nominal and actual):
        how a design's chosen design parameters are applied."""
        if not values:
            return self
        params = dict(self.parameters)
        for k, v in values.items():
            if k not in params:
                raise ProblemError(f"the design sets parameter '{k}', which this problem lacks")
            params[k] = params[k].model_copy(update={"nominal": float(v), "actual": float(v)})
        return self.model_copy(update={"parameters": params})

    def with_noise_std(self, noise_std: float | None) -> "Problem":
        """A copy with every sensor's measurement-noise standard deviation replaced."""
        if noise_std is None:
            return self
        if not math.isfinite(noise_std) or noise_std < 0:
            raise ParameterError("noise_std", f"the measurement-noise standard deviation must "
                                 f"be a finite number ≥ 0, got {noise_std}")
        sensors = [s.model_copy(update={"noise_std": noise_std}) for s in self.sensors]
        return self.model_copy(update={"sensors": sensors})


SMALLEST, LARGEST = 1e-12, 1e15   # a physical value's magnitude (SI units)
MAX_STEPS = 1e8         # control steps in T (a co-simulation record of that many rows)

# physical constraints on values that may be parameters
_POSITIVE = {"stiffness_per_mass", "damping_per_mass", "mass_ratio", "S0", "omega_g",
             "zeta_g", "bulk_modulus", "volume", "area", "cutoff", "scale", "ratios"}


def _check_commands(problem: Problem, cname: str, c: ControllerConfig) -> None:
    """A controller's `actuators` name actuators of the problem, and its `pattern` is
    actuators × sensors of 0 and 1."""
    have = problem.actuator_names
    if c.actuators is not None:
        bad = [a for a in c.actuators if a not in have]
        if bad or not c.actuators or len(set(c.actuators)) != len(c.actuators):
            raise ValueError(f"controller '{cname}': `actuators` = {c.actuators}; give "
                             f"distinct names among {have}")
    if c.pattern is None:
        return
    rows, cols = len(c.actuators or have), len(c.sensors)
    if len(c.pattern) != rows or any(len(r) != cols for r in c.pattern):
        raise ValueError(f"controller '{cname}': `pattern` must be {rows}×{cols} (actuators "
                         "× sensors)")
    if any(v not in (0, 1) for r in c.pattern for v in r) or not any(map(any, c.pattern)):
        raise ValueError(f"controller '{cname}': `pattern` holds 0 (fixed at zero) and 1 "
                         f"(free), at least one 1; got {c.pattern}")


def free_pattern(problem: Problem, controller: str) -> list[list[int]]:
    """Which entries of each G_p are free, actuators (those the controller commands) ×
    sensors: its `pattern`, or all."""
    c = problem.controller_config(controller)
    if c.pattern is not None:
        return [list(r) for r in c.pattern]
    return [[1] * len(c.sensors) for _ in problem.commanded(controller)]


def _values(problem: Problem):
    """(path, value) of every field that may hold a parameter reference."""
    st = problem.structure
    if isinstance(st, LinearStructure):
        yield from st.scales()
    if isinstance(st, ShearBuilding):
        for k in ("stiffness_per_mass", "damping_per_mass"):
            for i, v in enumerate(getattr(st, k)):
                yield f"structure.{k}[{i}]", v
        for k in HYSTERESIS_FIELDS if st.hysteresis is not None else ():
            for i, v in enumerate(st.hysteresis.per_storey(k, st.storeys)):
                yield f"structure.hysteresis.{k}[{i}]", v
    for i, sen in enumerate(problem.sensors):
        if sen.cutoff is not None:
            yield f"sensors[{i}].cutoff", sen.cutoff
    sections = [(s, getattr(problem, s)) for s in ("amd", "actuator", "excitation")]
    sections += [(f"excitations.{d}", e) for d, e in problem.excitations.items()]
    sections += [(f"actuators[{i}].dynamics", a.dynamics)
                 for i, a in enumerate(problem.actuators)]
    for section, obj in sections:
        if obj is None:
            continue
        for k, v in obj:
            if k not in ("kind", "dof") and isinstance(v, (int, float, str)):
                yield f"{section}.{k}", v


def _check_parameter_value(problem: Problem, name: str, value: float, which: str):
    for path, v in _values(problem):
        key = path.split(".")[-1].split("[")[0]
        if v == name and key in _POSITIVE and not value > 0:
            raise ValueError(f"parameters.{name}.{which} = {value}: used as `{path}`, "
                             "which must be > 0")
        if v == name and key in _POSITIVE and not SMALLEST <= value <= LARGEST:
            raise ValueError(f"parameters.{name}.{which} = {value}: used as `{path}`, "
                             f"which must lie between {SMALLEST:g} and {LARGEST:g}")


def _same_names(where: str, given: list, have: list, defined: str, need: str) -> None:
    """``given`` (the names a section maps) against ``have`` (what the problem defines):
    one line for a name it does not define, one for a name left out."""
    extra = sorted(set(given) - set(have))
    if extra:
        raise ValueError(f"`{where}` names {extra}, which {defined} do not define (defined: "
                         f"{have})")
    missing = [k for k in have if k not in given]
    if missing:
        raise ValueError(f"`{where}` {need}; missing: {missing}")
