"""What each FMU exposes: sizes, parameters, inputs and outputs, in value-reference order
(parameters, then inputs, then outputs), matching ``fmus/lti_fmu.c``."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Variable:
    name: str
    unit: str = ""
    description: str = ""
    start: float = 0.0
    depends: tuple[str, ...] | None = None   # an output's direct feedthrough: the inputs it
                                             # depends on at the same instant (None: all)
    variability: str = "tunable"             # a parameter's: tunable or fixed; an input's
                                             # or output's: continuous or discrete
    type: str = "Real"                       # Real or Integer (a parameter's)


@dataclass(frozen=True)
class FmuSpec:
    model_name: str          # the model identifier, also the shared library's name
    source: str              # the model file in fmus/
    description: str
    nx: int
    defines: tuple[tuple[str, int], ...] = ()
    parameters: tuple[Variable, ...] = ()
    inputs: tuple[Variable, ...] = ()
    outputs: tuple[Variable, ...] = ()
    extra: dict = field(default_factory=dict, compare=False, hash=False)
    step: float = 0.01       # the DefaultExperiment's step size (s)
    core: str = "lti_fmu.c"  # the FMI 2.0 implementation the model file plugs into

    @property
    def files(self) -> tuple[str, ...]:
        """The C files compiled into the FMU (the core, then the model file if any)."""
        return (self.core,) + ((self.source,) if self.source else ())

    @property
    def vr(self) -> dict[str, int]:
        names = [v.name for v in self.parameters + self.inputs + self.outputs]
        return {n: i for i, n in enumerate(names)}

    def key(self) -> str:
        """Everything of the spec that ends up in the build."""
        return repr((self.model_name, self.core, self.source, self.description, self.nx,
                     self.defines, self.parameters, self.inputs, self.outputs, self.step))


MAX_STOREYS = 200   # the ShearBuilding FMU's state is 2(N + 1) long; the largest tested


def shear_building_spec(n_storeys: int, with_amd: bool = True) -> FmuSpec:
    n = int(n_storeys)
    if not 1 <= n <= MAX_STOREYS:
        raise ValueError(f"n_storeys must be 1 to {MAX_STOREYS}, got {n_storeys}")
    params = ([Variable(f"m_{i}", "kg", f"mass of floor {i}", 1.0) for i in range(1, n + 1)]
              + [Variable(f"k_{i}", "N/m", f"stiffness of storey {i}", 1000.0)
                 for i in range(1, n + 1)]
              + [Variable(f"c_{i}", "N.s/m", f"damping of storey {i}", 1.0)
                 for i in range(1, n + 1)])
    inputs = [Variable("ag", "m/s2", "ground acceleration")]
    outputs = ([Variable(f"x_{i}", "m", f"displacement of floor {i} relative to the ground",
                         depends=()) for i in range(1, n + 1)]
               + [Variable(f"v_{i}", "m/s", f"velocity of floor {i} relative to the ground",
                           depends=()) for i in range(1, n + 1)]
               + [Variable(f"a_{i}", "m/s2", f"absolute acceleration of floor {i}",
                           depends=("fc",) if with_amd and i == n else ())
                  for i in range(1, n + 1)])
    if with_amd:
        params += [Variable("m_amd", "kg", "AMD mass", 0.04),
                   Variable("k_amd", "N/m", "AMD stiffness", 6.4),
                   Variable("c_amd", "N.s/m", "AMD damping", 0.08)]
        inputs += [Variable("fc", "N", "control force (+x on the AMD, -x on the roof)")]
        outputs += [Variable("amd_x", "m", "AMD displacement relative to the ground", depends=()),
                    Variable("amd_v", "m/s", "AMD velocity relative to the ground", depends=()),
                    Variable("amd_a", "m/s2", "AMD absolute acceleration", depends=("fc",)),
                    Variable("stroke", "m", "AMD displacement relative to the roof", depends=()),
                    Variable("stroke_velocity", "m/s", "AMD velocity relative to the roof",
                             depends=())]
    nd = n + int(with_amd)
    name = f"ShearBuilding{'AMD' if with_amd else ''}_N{n}"
    what = "with an active mass driver on the roof" if with_amd else "without an AMD"
    return FmuSpec(name, "shear_building.c", f"{n}-storey shear building {what} (eq. 1)",
                   2 * nd, (("N_STOREYS", n), ("WITH_AMD", int(with_amd))),
                   tuple(params), tuple(inputs), tuple(outputs))


def hydraulic_actuator_spec() -> FmuSpec:
    return FmuSpec(
        "HydraulicActuator", "hydraulic_actuator.c", "hydraulic actuator, eqs. (6)-(7)", 1, (),
        (Variable("beta", "Pa", "bulk modulus of the fluid", 1e9),
         Variable("k_a", "", "controller constant k_a", 1e-10),
         Variable("k_q", "", "controller constant k_q", 1e-2),
         Variable("V", "m3", "characteristic fluid volume", 1e-4),
         Variable("A", "m2", "cross-sectional area", 1e-3)),
        (Variable("u", "", "command"), Variable("xdot_a", "m/s", "actuator velocity")),
        (Variable("fc", "N", "actuator force", depends=()),))


# The LinearStateSpace FMU's discretisation works on (nx + nu)² matrices on the C stack,
# and each matrix entry is a variable of its model description: 300x300x300 took 56 s to
# build and then overflowed the stack. A design model of hundreds of DOFs is reduced
# before it becomes an FMU.
MAX_STATES, MAX_PORTS = 200, 64


def linear_state_space_spec(nx: int, nu: int, ny: int) -> FmuSpec:
    for k, v, top in (("nx", nx, MAX_STATES), ("nu", nu, MAX_PORTS), ("ny", ny, None)):
        if int(v) < 1:
            raise ValueError(f"{k} must be ≥ 1, got {v}")
        if top is not None and int(v) > top:
            raise ValueError(f"{k} must be at most {top} (the LinearStateSpace FMU), "
                             f"got {v}")
    if ny > 3 * MAX_STATES + MAX_PORTS:
        raise ValueError(f"ny must be at most {3 * MAX_STATES + MAX_PORTS}, got {ny}")

    def entries(mat, r, c):
        return [Variable(f"{mat}[{i},{j}]", "", f"{mat} entry ({i},{j})")
                for i in range(1, r + 1) for j in range(1, c + 1)]

    params = entries("A", nx, nx) + entries("B", nx, nu) + entries("C", ny, nx) + entries("D", ny, nu)
    return FmuSpec(f"LinearStateSpace_{nx}x{nu}x{ny}", "linear_state_space.c",
                   f"linear state space, {nx} states, {nu} inputs, {ny} outputs", nx, (),
                   tuple(params), tuple(Variable(f"u_{i}") for i in range(1, nu + 1)),
                   tuple(Variable(f"y_{i}") for i in range(1, ny + 1)))


BOUC_WEN = (("m", "kg", "mass of floor {i}", 1.0),
            ("k", "N/m", "initial stiffness of storey {i}", 1000.0),
            ("c", "N.s/m", "viscous damping of storey {i}", 1.0),
            ("alpha", "", "post-yield stiffness ratio of storey {i}", 0.1),
            ("dy", "m", "yield drift of storey {i}", 0.01),
            ("A", "", "Bouc-Wen A of storey {i}", 1.0),
            ("beta", "", "Bouc-Wen beta of storey {i}", 0.5),
            ("gamma", "", "Bouc-Wen gamma of storey {i}", 0.5),
            ("n", "", "Bouc-Wen exponent n of storey {i} (>= 1)", 1.0))


def bouc_wen_building_spec(n_storeys: int) -> FmuSpec:
    """An N-storey Bouc–Wen shear building with an AMD (``fmus/bouc_wen_building.c``): the
    ShearBuildingAMD FMU's variables, each storey's hysteresis parameters, the integrator's
    rtol and atol, and per storey the restoring force, z and the dissipated hysteretic
    energy."""
    n = int(n_storeys)
    if not 1 <= n <= MAX_STOREYS:
        raise ValueError(f"n_storeys must be 1 to {MAX_STOREYS}, got {n_storeys}")
    linear = shear_building_spec(n, True)
    params = [Variable(f"{name}_{i}", unit, what.format(i=i), start)
              for name, unit, what, start in BOUC_WEN for i in range(1, n + 1)]
    params += [v for v in linear.parameters if v.name in ("m_amd", "k_amd", "c_amd")]
    params += [Variable("rtol", "", "relative tolerance of the Runge-Kutta pair", 1e-9),
               Variable("atol", "", "absolute tolerance, in units of each state's scale "
                        "(dy, dy/0.01 s, k dy²)", 1e-12)]
    outputs = list(linear.outputs)
    outputs += [Variable(f"f_{i}", "N", f"restoring force of storey {i} (without the "
                         "viscous part)", depends=()) for i in range(1, n + 1)]
    outputs += [Variable(f"zeta_{i}", "", f"Bouc-Wen z of storey {i}", depends=())
                for i in range(1, n + 1)]
    outputs += [Variable(f"energy_{i}", "J", f"hysteretic energy dissipated in storey {i}",
                         depends=()) for i in range(1, n + 1)]
    return FmuSpec(f"BoucWenBuildingAMD_N{n}", "", f"{n}-storey Bouc-Wen shear building "
                   "with an active mass driver on the roof", 4 * n + 2,
                   (("N_STOREYS", n),), tuple(params), linear.inputs, tuple(outputs),
                   core="bouc_wen_building.c")
