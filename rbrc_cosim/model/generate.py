"""Problem files for a user's building: ``rbrc example new shear-building`` writes a
valid, commented TOML for a uniform N-storey shear building with an AMD on the roof.

Every storey has the same mass and the same stiffness and damping per unit mass, chosen so
that the first mode has the given frequency and damping ratio: for a uniform shear building
ω_1 = 2 √(k/M) sin(π / (4N + 2)), and damping proportional to stiffness (c/M = (2ζ_1/ω_1)
k/M) damps mode j by ζ_1 ω_j/ω_1. The AMD is tuned to the first mode by eq. (29). The
priors are truncated Gaussians around these nominal values; the "actual" structure is one
draw from them (seeded), as the paper's Example 1 has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.plant import optimal_passive_amd
from rbrc_cosim.model.units import G

MAX_GENERATED_STOREYS = 200


@dataclass(frozen=True)
class ShearBuildingSpec:
    """What ``rbrc example new shear-building`` asks for."""

    storeys: int
    frequency: float = 2.0          # Hz, the first mode's
    damping: float = 0.02           # ζ_1
    mass_ratio: float = 0.01        # μ = M_s / Σ M_i
    cov_stiffness: float = 0.05
    cov_damping: float = 0.20
    drift_threshold: float | None = None   # m; None: 0.08 m / N (Example 1's 2 cm at N = 4)
    noise_std: float = 1e-4         # m, the roof displacement sensor
    S0: float = 0.01                # m² s⁻³, white-noise ground acceleration
    seed: int = 0                   # of the "actual" structure's draw
    amd: bool = True                # False: the bare building, to identify (no actuator,
    #                                 controllers or quantities)
    sensor_kind: str = "displacement"       # or "acceleration" (absolute, m/s²)
    sensor_floors: tuple[int, ...] | None = None   # None: the roof
    acceleration_noise_std: float = 0.01    # m/s², an accelerometer's (about 1 mg)

    def check(self) -> None:
        checks = [("storeys", 1 <= self.storeys <= MAX_GENERATED_STOREYS,
                   f"1 to {MAX_GENERATED_STOREYS}"),
                  ("frequency", 0.01 <= self.frequency <= 100.0, "0.01 to 100 Hz"),
                  ("damping", 0.0 < self.damping < 1.0, "between 0 and 1"),
                  ("mass_ratio", 0.0 < self.mass_ratio <= 0.2, "above 0 and at most 0.2"),
                  ("cov_stiffness", 0.0 < self.cov_stiffness <= 0.5, "above 0, at most 0.5"),
                  ("cov_damping", 0.0 < self.cov_damping <= 0.5, "above 0, at most 0.5"),
                  ("drift_threshold", self.drift_threshold is None
                   or 0.0 < self.drift_threshold < 10.0, "0 to 10 m"),
                  ("noise_std", 0.0 <= self.noise_std < 1.0, "0 to 1 m"),
                  ("S0", 0.0 < self.S0 < 100.0, "0 to 100 m²/s³"),
                  ("sensor_kind", self.sensor_kind in ("displacement", "acceleration"),
                   "'displacement' or 'acceleration'"),
                  ("sensor_floors", self.sensor_floors is None or (
                      len(self.sensor_floors) > 0
                      and len(set(self.sensor_floors)) == len(self.sensor_floors)
                      and all(1 <= f <= self.storeys for f in self.sensor_floors)),
                   f"distinct floors from 1 to {self.storeys}")]
        for name, ok, allowed in checks:
            if not ok:
                raise ParameterError(name, f"{name} must be {allowed}, got {getattr(self, name)}")


def names(prefix: str, n: int) -> str:
    return ", ".join(f'"{prefix}_{i}"' for i in range(1, n + 1))


def _sensors(spec: ShearBuildingSpec, bare: bool) -> list[str]:
    """The [[sensors]] tables: the chosen floors' displacements (relative to the ground)
    or absolute accelerations; a building with an AMD keeps the roof displacement its
    controllers read."""
    n, f = spec.storeys, (lambda x: f"{x:.6g}")
    acc = spec.sensor_kind == "acceleration"
    floors = spec.sensor_floors or (n,)
    out = ["", f"# Sensors: the {spec.sensor_kind}"
           + (" (absolute)" if acc else " relative to the ground") + " of floor(s) "
           + ", ".join(map(str, floors)) + "."]
    names = []
    for fl in floors:
        name = (f"a_{fl}" if acc else ("x_roof" if fl == n else f"x_{fl}"))
        names.append(name)
        out += ["[[sensors]]", f'name = "{name}"', f'kind = "{spec.sensor_kind}"',
                f"floor = {fl}",
                f"noise_std = {f(spec.acceleration_noise_std if acc else spec.noise_std)}"]
    if not bare and "x_roof" not in names:
        out += ["# the roof displacement the controllers below read", "[[sensors]]",
                'name = "x_roof"', 'kind = "displacement"', f"floor = {n}",
                f"noise_std = {f(spec.noise_std)}"]
    return out + [""]


def shear_building_toml(spec: ShearBuildingSpec) -> str:
    """The problem file (TOML text) of ``spec``."""
    spec.check()
    n = spec.storeys
    drift = spec.drift_threshold if spec.drift_threshold is not None else 0.08 / n
    w1 = 2 * math.pi * spec.frequency
    k = (w1 / (2 * math.sin(math.pi / (4 * n + 2)))) ** 2
    c = 2 * spec.damping / w1 * k
    ks, cs = optimal_passive_amd(w1, spec.mass_ratio)
    rng = np.random.default_rng(spec.seed)
    actual_k = k * (1 + spec.cov_stiffness * rng.standard_normal(n))
    actual_c = c * (1 + spec.cov_damping * rng.standard_normal(n))
    actual_k, actual_c = np.maximum(actual_k, 0.5 * k), np.maximum(actual_c, 0.1 * c)
    f = lambda x: f"{x:.6g}"  # noqa: E731
    bare = not spec.amd
    out = [
        f"# A uniform {n}-storey shear building"
        + (" with no actuator, to identify from records" if bare else
           " with an active mass driver on the roof,"),
        f"# written by `rbrc example new shear-building --storeys {n}"
        + (" --bare" if bare else "") + "`. All values SI.",
        f"# First mode {spec.frequency:g} Hz, damped {100 * spec.damping:g} % (damping",
        "# proportional to stiffness)" + ("." if bare else
                                           "; the AMD tuned to it by eq. (29) of Yuen & "
                                           "Beck (2003)."),
        "# Edit freely: a string where a number is expected names an entry of [parameters].",
        "",
        f'title = "Uniform {n}-storey shear building, {spec.frequency:g} Hz'
        + ('"' if bare else ', with an AMD"'),
        "dt = 0.01        # sampling interval Δt (s)",
        "duration = 20.0  # T, the duration of the failure event (s)",
        "",
        "[structure]",
        'kind = "shear-building"',
        "# Unit floor masses: the control force is then per unit floor mass (u = f_c / M_i).",
        f"floor_mass = [{', '.join(['1.0'] * n)}]",
        f"stiffness_per_mass = [{names('k', n)}]",
        f"damping_per_mass = [{names('c', n)}]",
        "",
    ]
    if not bare:
        out += [
            "[amd]",
            f"mass_ratio = {f(spec.mass_ratio)}   # μ = M_s / Σ M_i",
            f"stiffness_per_mass = {f(ks)}   # k_s / M_s (s^-2), eq. (29)",
            f"damping_per_mass = {f(cs)}   # c_s / M_s (s^-1), eq. (29)",
            "",
            "[actuator]",
            'kind = "ideal"',
            "force_per_command = 1.0",
            "",
        ]
    out += [
        "[excitation]",
        'kind = "white-noise"',
        f"S0 = {f(spec.S0)}   # spectral intensity of the ground acceleration (m^2 s^-3)",
        "",
        f"# Uncertain parameters: truncated Gaussians, CoV {100 * spec.cov_stiffness:g} % "
        f"(stiffness) and {100 * spec.cov_damping:g} % (damping);",
        f"# `actual` is one draw (seed {spec.seed}), the structure the co-simulation plays.",
    ]
    for name, nominal, actual, cov in (
            [(f"k_{i + 1}", k, actual_k[i], spec.cov_stiffness) for i in range(n)]
            + [(f"c_{i + 1}", c, actual_c[i], spec.cov_damping) for i in range(n)]):
        out += [f"[parameters.{name}]", f"nominal = {f(nominal)}", f"actual = {f(actual)}",
                f'prior = {{ kind = "truncated-normal", cov = {cov:g}, lower = 0.0 }}']
    out += _sensors(spec, bare)
    if bare:        # to identify: no quantity is needed (add some to evaluate a design)
        return "\n".join(out + [""])
    return "\n".join(out + _quantities_and_controllers(n, drift))


def _quantities_and_controllers(n: int, drift: float) -> list[str]:
    """The controlled building's performance quantities and roof-feedback controllers."""
    def f(x):
        return f"{x:.6g}"
    out = [f"# Performance quantities: every drift ({f(drift)} m: the roof's motion spread "
           "over the storeys, as Example 1's 2 cm",
           "# over four), the AMD's stroke (2 m), its force per AMD mass (10 g)."]
    for i in range(1, n + 1):
        out += ["[[quantities]]", f'name = "drift_{i}"', 'kind = "drift"', f"storey = {i}",
                f"threshold = {f(drift)}"]
    return out + [
        "[[quantities]]", 'name = "stroke"', 'kind = "stroke"', "threshold = 2.0",
        "[[quantities]]", 'name = "fcn"', 'kind = "force-per-actuator-mass"',
        f"threshold = {f(10 * G)}", "",
        "# Controllers (eq. 12): roof feedback. C0: the current roof displacement; C3:",
        "# it and the two before (Example 1's C3); C4: the two before only.",
        "[controllers.passive]", "sensors = []", "lags = []", "",
        "[controllers.C0]", 'sensors = ["x_roof"]', "lags = [0]", "",
        "[controllers.C3]", 'sensors = ["x_roof"]', "lags = [0, 1, 2]", "",
        "[controllers.C4]", 'sensors = ["x_roof"]', "lags = [1, 2]", ""]


OPENSEES_FRAME = '''# A plane steel moment frame for `rbrc import opensees` (written by `rbrc example new
# opensees-frame`): {storeys} storeys of {height} m, {bays} bays of {bay} m, fixed at the
# base, the floor masses lumped at the floor nodes' ux, elastic beam-columns.
# Nodes: 100 f + line + 1 (floor f = 0 … {storeys}, line 0 … {bays}): the roof's first node is
# {roof}. Elements: storey f's columns come first, then floor f's beams, {per} a storey, so
# storey 1's columns are elements 1-{lines} (`--group k_1=1-{lines}`).
import openseespy.opensees as ops

STOREYS, BAYS = {storeys}, {bays}
E = 2.0e11                          # Pa
COLUMN = (0.02, 2.0e-4)             # A (m²), I (m⁴)
BEAM = (0.02, 3.0e-4)
MASS = 2.0e4                        # kg on each floor node's ux
ops.wipe()
ops.model("basic", "-ndm", 2, "-ndf", 3)
for f in range(STOREYS + 1):
    for line in range(BAYS + 1):
        ops.node(100 * f + line + 1, line * {bay}, f * {height})
        if f == 0:
            ops.fix(line + 1, 1, 1, 1)
        else:
            ops.mass(100 * f + line + 1, MASS, 0.0, 0.0)
ops.geomTransf("Linear", 1)
tag = 1
for f in range(1, STOREYS + 1):
    for line in range(BAYS + 1):          # the storey's columns
        ops.element("elasticBeamColumn", tag, 100 * (f - 1) + line + 1, 100 * f + line + 1,
                    COLUMN[0], E, COLUMN[1], 1)
        tag += 1
    for line in range(BAYS):              # the floor's beams
        ops.element("elasticBeamColumn", tag, 100 * f + line + 1, 100 * f + line + 2,
                    BEAM[0], E, BEAM[1], 1)
        tag += 1
'''


def opensees_frame_script(storeys: int = 10, bays: int = 2) -> str:
    """An openseespy script of a plane moment frame (the README's tour imports it)."""
    return OPENSEES_FRAME.format(storeys=storeys, bays=bays, height=3.0, bay=6.0,
                                 roof=100 * storeys + 1, per=2 * bays + 1, lines=bays + 1)


def opensees_groups(storeys: int = 10, bays: int = 2) -> list[str]:
    """``--group k_j=TAGS``: storey j's columns, of :func:`opensees_frame_script`."""
    per = 2 * bays + 1
    return [f"k_{j}={(j - 1) * per + 1}-{(j - 1) * per + bays + 1}"
            for j in range(1, storeys + 1)]
