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
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import (BaseModel, ConfigDict, Field, PrivateAttr, ValidationError,
                      field_validator, model_validator)

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.io.text import read_text, regular_input
from rbrc_cosim.model.kinds import QUANTITY_KINDS, SENSOR_KINDS
from rbrc_cosim.model.linear import LinearStructure, check_positive
from rbrc_cosim.model.system import PlantSystem

Value = Union[float, str]  # a number, or the name of a parameter


def _finite_positive(name: str, v: float, allow_zero: bool = False) -> float:
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        raise ValueError(f"{name} must be finite, got {v}")
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'≥' if allow_zero else '>'} 0, got {v}")
    return v


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Prior(_Strict):
    """Prior PDF of one parameter: truncated Gaussian, lognormal or uniform."""

    kind: Literal["truncated-normal", "lognormal", "uniform"]
    cov: float | None = Field(None, description="coefficient of variation (sd / mean)")
    sd: float | None = Field(None, description="standard deviation")
    log_sd: float | None = Field(None, description="lognormal: sd of ln θ")
    lower: float | None = None
    upper: float | None = None

    @model_validator(mode="after")
    def _check(self):
        for k in ("cov", "sd", "log_sd"):
            v = getattr(self, k)
            if v is not None:
                _finite_positive(k, v)
        if self.kind == "truncated-normal" and (self.cov is None) == (self.sd is None):
            raise ValueError("a truncated-normal prior needs exactly one of `cov` or `sd`")
        if self.kind == "lognormal" and sum(x is not None for x in (self.cov, self.log_sd)) != 1:
            raise ValueError("a lognormal prior needs exactly one of `cov` or `log_sd`")
        if self.kind == "uniform" and (self.lower is None or self.upper is None):
            raise ValueError("a uniform prior needs `lower` and `upper`")
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise ValueError(f"`lower` ({self.lower}) must be below `upper` ({self.upper})")
        return self


class DesignRange(_Strict):
    """A design parameter's search interval (e.g. a filter cut-off chosen with the gains)."""

    lower: float
    upper: float

    @model_validator(mode="after")
    def _order(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ValueError(f"need finite lower < upper, got {self.lower}, {self.upper}")
        return self


class Parameter(_Strict):
    nominal: float
    actual: float | None = None
    prior: Prior | None = None  # no prior: a known parameter, fixed at `nominal`
    design: DesignRange | None = None  # a design parameter, optimised with the gains

    @model_validator(mode="after")
    def _one_role(self):
        if self.prior is not None and self.design is not None:
            raise ValueError("a parameter is either uncertain (`prior`) or designed "
                             "(`design`), not both")
        if self.design is not None and not (self.design.lower <= self.nominal
                                            <= self.design.upper):
            raise ValueError(f"`nominal` = {self.nominal} lies outside its design range "
                             f"[{self.design.lower}, {self.design.upper}]")
        return self

    def check_prior(self, name: str) -> None:
        """The nominal and actual values inside the prior's support (checked after the
        values' physical bounds, whose messages say more)."""
        pr = self.prior
        if pr is None:
            return
        lo = -math.inf if pr.lower is None else pr.lower
        hi = math.inf if pr.upper is None else pr.upper
        for which in ("nominal", "actual"):
            v = getattr(self, which)
            if v is not None and not lo <= v <= hi:
                raise ValueError(f"parameters.{name}.{which} = {v} lies outside the prior's "
                                 f"bounds [{pr.lower}, {pr.upper}], where the prior is zero")
        if pr.kind == "lognormal" and not self.nominal > 0:
            raise ValueError(f"parameters.{name}: a lognormal prior needs `nominal` > 0 (its "
                             f"median), got {self.nominal}")

    @field_validator("nominal", "actual")
    @classmethod
    def _finite(cls, v):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"must be a finite number, got {v}")
        return v


HYSTERESIS_FIELDS = ("yield_drift", "alpha", "A", "beta", "gamma", "n")


class Hysteresis(_Strict):
    """Bouc–Wen storeys in the co-simulation (the BoucWenBuildingAMD FMU): restoring force
    α k δ + (1 - α) k δ_y z, dz/dt = (A δ̇ - β|δ̇||z|^(n-1) z - γ δ̇|z|^n) / δ_y. The design
    model keeps the linear storeys of initial stiffness k. Each field is one value for
    every storey or a list of one per storey; a value may name a parameter."""

    yield_drift: Union[Value, list[Value]] = Field(description="δ_y (m), per storey")
    alpha: Union[Value, list[Value]] = Field(0.1, description="post-yield stiffness ratio")
    A: Union[Value, list[Value]] = 1.0
    beta: Union[Value, list[Value]] = 0.5
    gamma: Union[Value, list[Value]] = 0.5
    n: Union[Value, list[Value]] = Field(1.0, description="exponent, ≥ 1")
    source: str = Field("", description="where the values come from (or ASSUMED)")

    def per_storey(self, field: str, storeys: int) -> list[Value]:
        v = getattr(self, field)
        return list(v) if isinstance(v, list) else [v] * storeys


class ShearBuilding(_Strict):
    """N storeys, storey i between floor i-1 and floor i (eq. 1 with shear-building M, C, K)."""

    kind: Literal["shear-building"]
    floor_mass: list[float] = Field(min_length=1)
    stiffness_per_mass: list[Value]
    damping_per_mass: list[Value]
    hysteresis: Hysteresis | None = None

    @field_validator("floor_mass")
    @classmethod
    def _masses(cls, v):
        from rbrc_cosim.fmu.specs import MAX_STOREYS
        if len(v) > MAX_STOREYS:
            raise ValueError(f"{len(v)} storeys; at most {MAX_STOREYS} are supported (the "
                             "largest building the tests run)")
        return [_finite_positive(f"floor_mass[{i}]", m) for i, m in enumerate(v)]

    @model_validator(mode="after")
    def _lengths(self):
        n = len(self.floor_mass)
        for k in ("stiffness_per_mass", "damping_per_mass"):
            if len(getattr(self, k)) != n:
                raise ValueError(f"`{k}` has {len(getattr(self, k))} entries, `floor_mass` {n}")
        h = self.hysteresis
        for k in HYSTERESIS_FIELDS if h is not None else ():
            v = getattr(h, k)
            if isinstance(v, list) and len(v) != n:
                raise ValueError(f"`hysteresis.{k}` has {len(v)} entries, `floor_mass` {n} "
                                 "(give one value for every storey, or one per storey)")
            for i, x in enumerate(h.per_storey(k, n)):
                check_hysteresis(f"structure.hysteresis.{k}[{i}]", k, x)
        return self

    @property
    def storeys(self) -> int:
        return len(self.floor_mass)


def check_hysteresis(path: str, field: str, v) -> None:
    """A Bouc–Wen value's bounds (a number; a parameter's value is checked where it is
    resolved)."""
    if isinstance(v, str):
        return
    ok = {"yield_drift": v > 0, "alpha": 0 <= v <= 1, "A": v > 0, "beta": True,
          "gamma": True, "n": v >= 1}[field] and math.isfinite(v)
    allowed = {"yield_drift": "> 0 (m)", "alpha": "between 0 and 1", "A": "> 0",
               "beta": "finite", "gamma": "finite", "n": "≥ 1"}[field]
    if not ok:
        raise ValueError(f"`{path}` = {v}: must be {allowed}")


class Matrices(_Strict):
    """A structure given by its M, C, K matrices (no uncertain parameters); the AMD acts on
    the last degree of freedom, the ground acceleration on all through M·1."""

    kind: Literal["matrices"]
    M: list[list[float]]
    C: list[list[float]]
    K: list[list[float]]

    @property
    def storeys(self) -> int:
        return len(self.M)

    @model_validator(mode="after")
    def _square(self):
        n = len(self.M)
        for k in ("M", "C", "K"):
            rows = getattr(self, k)
            if len(rows) != n or any(len(r) != n for r in rows):
                raise ValueError(f"`{k}` must be {n}×{n} like `M`")
            if any(not math.isfinite(x) for r in rows for x in r):
                raise ValueError(f"`{k}` has a non-finite entry")
        return self


class AMD(_Strict):
    mass_ratio: Value = Field(description="μ = M_s / Σ M_i (a linear structure: M_s / rᵀMr, "
                              "the mass the ground shakes)")
    dof: str | None = Field(None, description="a linear structure's DOF the AMD acts on "
                            "(default: its last DOF with mass that the ground shakes)")
    stiffness_per_mass: Value
    damping_per_mass: Value


class IdealActuator(_Strict):
    kind: Literal["ideal"]
    force_per_command: float = Field(1.0, gt=0.0, allow_inf_nan=False,
                                     description="f_c per unit command (N)")


class HydraulicActuator(_Strict):
    """Eqs. (6)-(7): ḟ_c = A_f f_c + B_f ẋ_a + B_fu u."""

    kind: Literal["hydraulic"]
    bulk_modulus: Value   # β (Pa)
    k_a: Value            # controller constant (m^3 s^-1 Pa^-1)
    k_q: Value            # controller constant (m^2 s^-1 per unit command)
    volume: Value         # V (m^3)
    area: Value           # A (m^2)


class ForceActuator(_Strict):
    """An actuator acting on the structure itself (an active brace, a tendon), beside the
    AMD: its force f = κ u pushes the DOFs of its location vector by their coefficients.
    A brace between two floors is ``location = {"2.ux" = 1, "1.ux" = -1}``; one DOF is
    ``dof = "3.ux"``. Each is one column of T_c in eq. (1) and one row of the gains G_p."""

    name: str
    dof: str | None = Field(None, description="the DOF label it pushes (+1)")
    location: dict[str, float] | None = Field(None, description="DOF label -> coefficient "
                                              "of its force (a brace: +1 and -1)")
    force_per_command: float = Field(1.0, gt=0.0, allow_inf_nan=False,
                                     description="κ: its force per unit command (N), "
                                     "without `dynamics`")
    dynamics: HydraulicActuator | None = Field(
        None, description="its own actuator dynamics: eqs. (6)-(7) with ẋ_a the velocity "
        "along its location vector (none: an ideal force κ u)")
    _vector: tuple = PrivateAttr(())    # ((design-model DOF index, coefficient), ...)

    @property
    def vector(self) -> tuple[tuple[int, float], ...]:
        return self._vector

    @model_validator(mode="after")
    def _where(self):
        if (self.dof is None) == (self.location is None):
            raise ValueError(f"actuator '{self.name}': give its `dof` or its `location` "
                             "(one of them)")
        if self.location is not None and not self.location:
            raise ValueError(f"actuator '{self.name}': `location` maps DOF labels to "
                             "coefficients; it is empty")
        if self.location is not None and any(not math.isfinite(c) or c == 0
                                             for c in self.location.values()):
            raise ValueError(f"actuator '{self.name}': a `location` coefficient must be a "
                             f"finite nonzero number, got {self.location}")
        return self


MAX_ACTUATORS = 16      # actuators of one problem (the AMD's included)


class WhiteNoise(_Strict):
    kind: Literal["white-noise"]
    S0: Value  # spectral intensity of the ground acceleration (m^2 s^-3)


class KanaiTajimi(_Strict):
    """Eq. (30); S0 given, or from eq. (31) when `S0 = "eq31"`."""

    kind: Literal["kanai-tajimi"]
    omega_g: Value
    zeta_g: Value
    S0: Value | Literal["eq31"] = "eq31"


class Sensor(_Strict):
    name: str
    kind: Literal[tuple(SENSOR_KINDS)]
    floor: int | None = Field(None, ge=1, description="1..N, or N+1 for the AMD")
    dof: str | None = Field(None, description="a linear structure's DOF label, or \"amd\"")
    noise_std: float = Field(ge=0.0)
    cutoff: Value | None = Field(None, description="filter ω0 (rad/s), or a parameter name")
    filter: Literal["low-pass", "differentiator"] = Field(
        "low-pass", description="H_i(s) = ω0²/(s²+√2ω0s+ω0²) on the quantity, or "
        "H_d(s) = ω0²s/(s²+√2ω0s+ω0²) on the velocity (an approximate relative acceleration)")

    @model_validator(mode="after")
    def _filter(self):
        if isinstance(self.cutoff, float) and not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError(f"`cutoff` must be a finite number > 0, got {self.cutoff}")
        if self.filter == "differentiator" and (self.cutoff is None or self.kind != "acceleration"):
            raise ValueError("a differentiator filter needs kind = \"acceleration\" and a `cutoff`")
        return self


class Quantity(_Strict):
    name: str
    kind: Literal[tuple(QUANTITY_KINDS)]   # the registry in :mod:`rbrc_cosim.model.kinds`
    storey: int | None = Field(None, ge=1)
    dof: str | None = Field(None, description="a linear structure's DOF label")
    below: str | None = Field(None, description="a drift's lower DOF label (default: the "
                              "ground)")
    combination: dict[str, float] | None = Field(None, description="Σ c·(DOF) instead of "
                                                 "`dof` and `below`: a corner drift")
    actuator: str | None = Field(None, description="an actuator-force's actuator: \"amd\" "
                                 "or an [[actuators]] name")
    threshold: float
    # the DOFs the quantity combines, (index in the design model, coefficient): set when
    # the problem is checked, from `storey` or from the labels
    _weights: tuple = PrivateAttr(())

    @property
    def weights(self) -> tuple[tuple[int, float], ...]:
        if self._weights or self.storey is None:
            return self._weights
        return _storey_weights(self.kind, self.storey)     # a quantity made in code

    @field_validator("threshold")
    @classmethod
    def _thr(cls, v):
        return _finite_positive("threshold", v)


def _storey_weights(kind: str, storey: int) -> tuple:
    """A storey i's drift (floor i − floor i−1) or its floor's acceleration."""
    i = storey - 1
    return ((i, 1.0), (i - 1, -1.0)) if kind == "drift" and i > 0 else ((i, 1.0),)


Matrix = Union[float, list[float], list[list[float]], str]   # inline, or an array's name


class ControllerConfig(_Strict):
    """A controller configuration as the problem file names it.

    ``kind = "output-feedback"`` (eq. 12): which sensors, which lags p have free G_p, and
    the paper's gains if it gives them. ``kind = "state-space"`` (issue 27): a dynamic
    controller x_c[k+1] = A x_c + B z, u = C x_c + D z on the named sensors, its matrices
    inline or arrays of ``file`` (:mod:`~rbrc_cosim.model.state_space`)."""

    kind: Literal["output-feedback", "state-space"] = "output-feedback"
    sensors: list[str]
    lags: list[int] = []
    actuators: list[str] | None = Field(None, description="the actuators it commands, "
                                        "\"amd\" and [[actuators]] names (default: all)")
    pattern: list[list[int]] | None = Field(
        None, description="which entries of each G_p are free: 1 free, 0 fixed at zero, "
        "actuators × sensors (default: all free); a block-diagonal pattern is a "
        "decentralised controller")
    paper_gains: list[float] | None = None
    paper_parameters: dict[str, float] = {}   # design parameters that go with paper_gains
    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    D: Matrix | None = None
    file: str | None = Field(None, description="an .npz beside the problem holding the "
                             "arrays that A, B, C, D name")
    time: Literal["discrete", "continuous"] = Field(
        "discrete", description="'continuous': A, B of ẋ_c = A x_c + B z, discretised by ZOH "
        "at Δt")
    _matrices = PrivateAttr(None)

    @field_validator("lags")
    @classmethod
    def _lags(cls, v):
        if any(p < 0 for p in v) or len(set(v)) != len(v):
            raise ValueError(f"lags must be distinct integers ≥ 0, got {v}")
        if v and max(v) > MAX_LAG:
            raise ValueError(f"lags above {MAX_LAG} steps are not supported (each lag adds "
                             f"the sensors' readings to the state), got {max(v)}")
        return sorted(v)

    @model_validator(mode="after")
    def _kind(self):
        given = [k for k in ("A", "B", "C", "D", "file") if getattr(self, k) is not None]
        if self.kind == "output-feedback":
            if given or self.time != "discrete":
                raise ValueError(f"{', '.join(given) or 'time'}: only a `kind = "
                                 "\"state-space\"` controller takes matrices")
            return self
        if self.pattern is not None:
            raise ValueError("`pattern` is for an output-feedback controller's gains")
        if self.lags or self.paper_gains is not None or self.paper_parameters:
            raise ValueError("a state-space controller takes no `lags`, `paper_gains` or "
                             "`paper_parameters` (its matrices are its gains)")
        if not self.sensors:
            raise ValueError("a state-space controller needs `sensors` (its inputs z)")
        if self.D is None:
            raise ValueError("a state-space controller needs `D` (actuators × sensors: the "
                             "direct feedthrough; zeros if none)")
        return self

    @property
    def matrices(self):
        """A state-space controller's discrete matrices (read when the problem was)."""
        return self._matrices


class Cosim(_Strict):
    """What a real installation has between the sensors and the actuator (co-simulation)."""

    delay: float = Field(0.0, ge=0.0, le=100.0, allow_inf_nan=False,
                         description="computational delay, in units of Δt (at most 100)")
    substeps: int | None = Field(None, ge=1, le=10_000,
                                 description="communication steps per Δt (at most 10 000)")
    command_limit: float | None = Field(None, gt=0.0, description="saturation |u| ≤ limit")
    command_bits: int | None = Field(None, ge=2, le=32, description="D/A converter bits")
    command_range: float | None = Field(None, gt=0.0, description="D/A range ±")
    measurement_bits: int | None = Field(None, ge=2, le=32, description="A/D converter bits")
    measurement_range: float | None = Field(None, gt=0.0, description="A/D range ±")
    divergence_limit: float = Field(1.0e3, gt=0.0,
                                    description="|displacement| (m) taken as divergence")
    anti_aliasing: float | None = Field(
        None, gt=0.0, description="ω0 (rad/s) of the data acquisition's 2nd-order Butterworth "
        "anti-aliasing filter on every sensor: in the co-simulation only, not in the design "
        "model")
    accelerometer: float | None = Field(
        None, gt=0.0, description="natural frequency ω_a (rad/s) of the accelerometers' own "
        "2nd-order dynamics ω_a²/(s² + 2ζ_aω_a s + ω_a²), before the anti-aliasing filter: "
        "in the co-simulation only, not in the design model")
    accelerometer_damping: float = Field(0.7, gt=0.0, description="ζ_a of the accelerometers")
    isolation: Literal["auto", "always", "never"] = Field(
        "auto", description="run the FMUs in a watched process of their own: 'auto' when "
        "any FMU is not one this package built, 'always', or 'never' (a crash of a foreign "
        "FMU then ends the command)")
    fmu_timeout: float = Field(10.0, gt=0.0, le=86400.0, allow_inf_nan=False,
                               description="seconds an isolated FMU's fmi2SetReal, "
                               "fmi2GetReal or fmi2DoStep may take before it is stopped")
    fmu_setup_timeout: float = Field(60.0, gt=0.0, le=86400.0, allow_inf_nan=False,
                                     description="seconds each of an isolated FMU's set-up "
                                     "calls (fmi2Instantiate … fmi2ExitInitializationMode, "
                                     "fmi2Terminate, fmi2FreeInstance) may take")

    @model_validator(mode="after")
    def _pairs(self):
        for b, r in (("command_bits", "command_range"), ("measurement_bits", "measurement_range")):
            if (getattr(self, b) is None) != (getattr(self, r) is None):
                raise ValueError(f"give both `{b}` and `{r}`, or neither")
        return self


class Benchmark(_Strict):
    """The benchmark criteria J1–J10 (Example 2): their excitations."""

    stochastic_duration: float = Field(300.0, gt=0.0)
    record_time_scale: float = Field(1.0, gt=0.0)
    record_amplitude: float = Field(1.0, gt=0.0)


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
    def _linear(self):
        st = self.structure
        if isinstance(st, LinearStructure):
            st.load(self.folder)
            for which in ("nominal", "actual"):
                vals = {k: (p.actual if which == "actual" and p.actual is not None
                            else p.nominal) for k, p in self.parameters.items()}
                if all(not isinstance(v, str) or v in vals for _, v in st.scales()):
                    check_positive(st, lambda v: vals[v] if isinstance(v, str) else v, which)
                    if which == "nominal":
                        st.set_basis(lambda v: vals[v] if isinstance(v, str) else v)
            white = [d for d in self.directions if self.excitation_for(d).kind == "white-noise"]
            if st.reduction is not None and st.reduction.static and white:
                raise ValueError(
                    "`structure.reduction.static`: the correction carries the ground "
                    "acceleration straight into the displacements, and white-noise ground "
                    f"motion (direction {', '.join(white)}) has no finite variance there; "
                    "give the excitation a filter (kind = \"kanai-tajimi\") or drop `static`")
        return self

    @model_validator(mode="after")
    def _references(self):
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
        sensor_names = [s.name for s in self.sensors]
        if len(set(sensor_names)) != len(sensor_names):
            raise ValueError(f"sensor names must be unique, got {sensor_names}")
        names = [q.name for q in self.quantities]
        if len(set(names)) != len(names):
            raise ValueError(f"quantity names must be unique, got {names}")
        both = sorted(set(names) & set(sensor_names))
        if both:
            raise ValueError(f"a quantity and a sensor may not share a name: {both}")
        n = self.structure.storeys
        linear = isinstance(self.structure, LinearStructure)
        if self.amd is not None and self.amd.dof is not None:
            if not linear:
                raise ValueError("`amd.dof` needs a [structure] of kind \"linear\" (a shear "
                                 "building's AMD is on its roof)")
            self.structure.index(self.amd.dof, "`amd.dof`")
        for s in self.sensors:
            top = n + 1 if self.amd else n
            _locate_sensor(self, s, linear, n)
            if s.floor > top:
                raise ValueError(f"sensor '{s.name}': floor {s.floor} does not exist (1..{top})")
        for q in self.quantities:
            kind = QUANTITY_KINDS[q.kind]
            if kind.needs_storey:
                q._weights = _quantity_weights(self, q, linear, n)
            if kind.needs_amd and self.amd is None:
                raise ValueError(f"quantity '{q.name}' ({q.kind}) needs an [amd]")
            if kind.needs_actuator != (q.actuator is not None):
                raise ValueError(f"quantity '{q.name}': `actuator` goes with kind "
                                 "\"actuator-force\", which needs it")
            if kind.needs_actuator and q.actuator not in self.actuator_names:
                raise ValueError(f"quantity '{q.name}': unknown actuator '{q.actuator}' "
                                 f"(actuators: {self.actuator_names})")
        self._locate_actuators(linear)
        extra = sorted(set(self.excitations) - set(self.directions))
        if extra:
            raise ValueError(f"[excitations] names {extra}, which are not shaking directions "
                             f"of the structure ({self.directions}: `structure.ground`)")
        for cname, c in self.controllers.items():
            _check_commands(self, cname, c)
            if c.kind == "state-space":
                from rbrc_cosim.model.state_space import controller_matrices
                c._matrices = controller_matrices(c, f"controllers.{cname}", self.folder,
                                                  self.dt, len(self.commanded(cname)))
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
        if self.controllers and not self.actuator_names:
            raise ValueError("controllers need an actuator to act through: an [amd] or "
                             "[[actuators]]")
        if self.plant is not None:
            self._check_plant(params, sensor_names, names)
        return self

    def _locate_actuators(self, linear: bool) -> None:
        """Each [[actuators]] entry's location vector on the design model's DOFs."""
        names = [a.name for a in self.actuators]
        if self.actuators and not linear:
            raise ValueError("[[actuators]] need a [structure] of kind \"linear\" (their "
                             "locations are DOF labels); a shear building has its [amd]")
        if len(set(names)) != len(names) or "amd" in names:
            raise ValueError(f"actuator names must be unique and not \"amd\" (the AMD's "
                             f"own), got {names}")
        for a in self.actuators:
            where = f"actuator '{a.name}'"
            loc = a.location if a.location is not None else {a.dof: 1.0}
            vec = [(self.structure.index(k, where), float(c)) for k, c in loc.items()]
            a._vector = tuple(vec)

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


MAX_LAG = 1000          # steps of measurement history in eq. (14)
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


def _locate_sensor(problem: Problem, s: Sensor, linear: bool, n: int) -> None:
    """A sensor's ``floor`` from its ``dof`` label (a linear structure), so that the rest
    of the package reads one index (N+1: the AMD)."""
    if s.dof is None:
        if s.floor is None:
            raise ValueError(f"sensor '{s.name}': give its `floor`" +
                             (" or its `dof` label" if linear else ""))
        return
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
    object.__setattr__(s, "floor", floor)      # a derived field of a frozen model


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


# -- loading --------------------------------------------------------------------------

# Built-in variants: a shipped problem with one table added after a line of it.
VARIANTS = {"four-storey-hysteretic": ("four-storey", "damping_per_mass = ", "hysteresis.toml")}


def builtin_names() -> list[str]:
    files = resources.files("rbrc_cosim.examples")
    return sorted([p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml")
                   and p.name[:-5] + ".toml" not in {v[2] for v in VARIANTS.values()}]
                  + list(VARIANTS))


def builtin_text(name: str) -> str:
    if name not in builtin_names():
        raise ProblemError(f"no built-in problem '{name}'; built-in: {', '.join(builtin_names())}")
    files = resources.files("rbrc_cosim.examples")
    if name in VARIANTS:
        base, after, table = VARIANTS[name]
        text = files.joinpath(f"{base}.toml").read_text()
        i = text.index("\n", text.index(after)) + 1
        return text[:i] + files.joinpath(table).read_text() + text[i:]
    return files.joinpath(f"{name}.toml").read_text()


def load_problem(source: str | Path, *, quiet: bool = False) -> Problem:
    """Read a problem from a built-in name (``four-storey``) or a TOML file path.

    A file whose values are still marked ``# ASSUMED`` (the placeholders ``rbrc import``
    writes) is read, and a warning names each such value and its line, unless ``quiet``.

    Raises:
        ProblemError: the file is missing, is not TOML, or a field is invalid; the message
        names the field, the value given and what is allowed.
    """
    source = str(source)
    if source in builtin_names():
        return parse_problem(builtin_text(source), source)
    path = Path(source)
    if path.exists() and not path.is_dir():
        regular_input(path, "a problem file (TOML)")
    if not path.is_file():
        raise ProblemError(f"'{source}' is neither a built-in problem "
                           f"({', '.join(builtin_names())}) nor a file")
    text = read_text(path, "a problem file (TOML)")
    problem = parse_problem(text, path.stem, str(path.resolve().parent))
    marked = placeholders(text)
    if marked:
        problem = problem.model_copy(update={"placeholders": tuple(marked)})
        if not quiet:
            import logging
            logging.getLogger("rbrc_cosim").warning(placeholder_message(path.name, marked))
    return problem


def placeholders(text: str) -> list[str]:
    """The values a problem file marks ``# ASSUMED`` (a comment that starts with the word,
    after the value or on the line above it), as "key (line n)": the key with its table
    (``amd.mass_ratio``, ``quantities[3].threshold``)."""
    import re
    table, counts, out, pending = "", {}, [], False
    for n, line in enumerate(text.splitlines(), start=1):
        code, _, comment = line.partition("#")
        marked = comment.strip().startswith("ASSUMED")
        head = re.match(r"\s*(\[\[?)\s*([^\]]+?)\s*\]", code)
        if head:
            name = head.group(2)
            if head.group(1) == "[[":
                counts[name] = counts.get(name, 0) + 1
                name = f"{name}[{counts[name]}]"
            table = name
            continue
        if "=" not in code:
            pending = pending or (marked and not code.strip())
            continue
        if marked or pending:
            key = code.split("=", 1)[0].strip()
            out.append(f"{'.'.join(x for x in (table, key) if x)} (line {n})")
        pending = False
    return out


def placeholder_message(name: str, marked: list[str]) -> str:
    return (f"{name} still holds {len(marked)} placeholder value"
            f"{'s' if len(marked) != 1 else ''} marked ASSUMED (set them to your problem's "
            f"before trusting a result): {', '.join(marked)}")


def parse_problem(text: str, label: str = "problem", folder: str = "") -> Problem:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProblemError(f"{label}: not valid TOML: {e}") from None
    data.setdefault("name", label)
    if folder:
        data["folder"] = folder
    try:
        return Problem.model_validate(data)
    except ValidationError as e:
        raise ProblemError(f"{label}: " + _describe(e)) from None


def _describe(e: ValidationError) -> str:
    lines = []
    for err in e.errors():
        loc = ".".join(str(x) for x in err["loc"] if not str(x).startswith("function-"))
        msg = err["msg"].removeprefix("Value error, ")
        given = err.get("input")
        if not loc:
            lines.append(msg)
        elif isinstance(given, (dict, list)) or err["type"] == "missing":
            lines.append(f"field `{loc}`: {msg}")
        else:
            lines.append(f"field `{loc}`: {msg} (given: {given!r})")
    return "; ".join(lines)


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
