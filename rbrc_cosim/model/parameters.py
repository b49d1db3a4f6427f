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
