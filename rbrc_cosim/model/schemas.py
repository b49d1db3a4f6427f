"""The tables of a problem file, each a validated plain object: the structure (a shear
building, matrices, a linear structure's files), the AMD and actuators, the excitation
models, the uncertain parameters and their priors, sensors, performance quantities,
controller configurations, the co-simulation's options. Each checks its own fields;
what one table says about another is checked by :class:`~rbrc_cosim.model.problem.Problem`.
"""

from __future__ import annotations

import math
from typing import Literal, Union

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from rbrc_cosim.model.kinds import QUANTITY_KINDS, SENSOR_KINDS

Value = Union[float, str]  # a number, or the name of a parameter
MAX_LAG = 1000          # steps of measurement history in eq. (14)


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
