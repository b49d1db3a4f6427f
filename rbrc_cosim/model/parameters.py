"""Parameter values, and the three things the word θ could mean kept apart:

- :data:`ParameterValues`: every parameter of the problem by name, what the models resolve
  a parameter reference (``stiffness_per_mass = ["k_1", ...]``) against;
- :data:`Theta`: the vector of the uncertain parameters (those with a prior), in the
  order of ``Problem.uncertain``: the θ of eqs. (22)-(28);
- :data:`Which`: which of a parameter's stated values to take, nominal or actual.
"""

from __future__ import annotations

from typing import Union

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.which import WHICH, Which  # noqa: F401 (re-exported)

ParameterValues = dict[str, Union[float, complex]]
Theta = np.ndarray


def resolve(value, values: ParameterValues):
    """A number, or the value of the named parameter."""
    return values[value] if isinstance(value, str) else value


def parameter_values(problem: Problem, which: Which = "nominal") -> ParameterValues:
    """Every parameter at its nominal or actual value."""
    if which not in WHICH:
        raise ParameterError("which", f"the parameter values must be 'nominal' or 'actual', "
                             f"got '{which}'")
    out = {}
    for name, p in problem.parameters.items():
        v = p.actual if which == "actual" else p.nominal
        if v is None:
            raise ParameterError("which", f"parameter '{name}' has no `actual` value in this "
                                 "problem")
        out[name] = v
    return out


def uncertain_vector(problem: Problem, values: ParameterValues) -> Theta:
    """θ: the uncertain parameters' entries of ``values``, in ``problem.uncertain`` order."""
    return np.array([values[n] for n in problem.uncertain])


def with_theta(problem: Problem, known: ParameterValues, theta: Theta) -> ParameterValues:
    """``known`` with the uncertain parameters replaced by θ."""
    out = dict(known)
    out.update(zip(problem.uncertain, theta))
    return out


# the unit of a parameter, by the field of the problem file that names it (UDUNITS)
FIELD_UNITS = {
    ("ShearBuilding", "stiffness_per_mass"): "s^-2",
    ("ShearBuilding", "damping_per_mass"): "s^-1",
    ("AMD", "stiffness_per_mass"): "s^-2",
    ("AMD", "damping_per_mass"): "s^-1",
    ("AMD", "mass_ratio"): "1",
    ("Hysteresis", "yield_drift"): "m",
    **{("Hysteresis", k): "1" for k in ("alpha", "A", "beta", "gamma", "n")},
    ("WhiteNoise", "S0"): "m^2 s^-3",
    ("KanaiTajimi", "S0"): "m^2 s^-3",
    ("KanaiTajimi", "omega_g"): "rad s^-1",
    ("KanaiTajimi", "zeta_g"): "1",
    ("Term", "scale"): "1",
    ("Rayleigh", "mass"): "s^-1",
    ("Rayleigh", "stiffness"): "s",
    ("ModalDamping", "ratios"): "1",
    ("HydraulicActuator", "bulk_modulus"): "Pa",
    ("HydraulicActuator", "k_a"): "m^3 s^-1 Pa^-1",
    ("HydraulicActuator", "k_q"): "m^2 s^-1",
    ("HydraulicActuator", "volume"): "m^3",
    ("HydraulicActuator", "area"): "m^2",
}


def parameter_units(problem: Problem) -> dict[str, str]:
    """Each parameter's unit, from the fields of the problem file that name it
    (:data:`FIELD_UNITS`); a parameter named by no field of a known unit, or by fields of
    different units, has none."""
    from pydantic import BaseModel
    found: dict[str, set] = {}

    def walk(obj):
        if isinstance(obj, BaseModel):
            for field in type(obj).model_fields:
                value = getattr(obj, field, None)
                for v in value if isinstance(value, (list, tuple)) else [value]:
                    if isinstance(v, str) and v in problem.parameters:
                        found.setdefault(v, set()).add(
                            FIELD_UNITS.get((type(obj).__name__, field)))
                    elif isinstance(v, (BaseModel, list, tuple, dict)):
                        walk(v)
        elif isinstance(obj, dict):
            for v in obj.values():
                walk(v)
        elif isinstance(obj, (list, tuple)):
            for v in obj:
                walk(v)
    walk(problem)
    return {n: next(iter(u)) for n, u in found.items() if len(u) == 1 and None not in u}
