"""The family of plants θ ↦ eq. (8) of one problem: what everything that needs "the model
at θ" takes (P(F|θ), the likelihood, the LQG design model, the analyses).

θ is the vector of the problem's uncertain parameters, in the order of
``problem.uncertain``; the known parameters stay at their nominal values. When the model
is affine in θ (A = A_0 + Σ θ_j A_j, likewise B, B_c and every output row; checked
numerically when the family is made), a plant costs one matrix product, for any batch of
θ; otherwise each θ is a full :func:`~rbrc_cosim.model.plant.build_plant`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.model.parameters import (
    ParameterValues,
    Theta,
    parameter_values,
    uncertain_vector,
    with_theta,
)
from rbrc_cosim.model.plant import Plant, build_plant
from rbrc_cosim.model.problem import Problem


class PlantFamily:
    """θ ↦ the plant of eq. (8) for ``problem``, with the output rows of ``sensors`` (the
    names of the sensors a controller reads; None: every sensor) and of every quantity.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> from rbrc_cosim.model.family import PlantFamily
    >>> fam = PlantFamily(r.load_problem("four-storey"))
    >>> fam.at(fam.nominal_theta()).A.shape
    (10, 10)
    """

    def __init__(self, problem: Problem, sensors=None):
        self.problem = problem
        self.names = problem.uncertain
        self.fixed = parameter_values(problem, "nominal")   # the known parameters
        self.sensors = None if sensors is None else frozenset(sensors)
        self.affine = affine_plant(problem, self.fixed, self.names, self.nominal_theta(),
                                   self.sensors)

    def values_at(self, theta: Theta) -> ParameterValues:
        """Every parameter's value: the known ones nominal, the uncertain ones θ."""
        return with_theta(self.problem, self.fixed, theta)

    def nominal_theta(self) -> Theta:
        return uncertain_vector(self.problem, parameter_values(self.problem, "nominal"))

    def actual_theta(self) -> Theta:
        return uncertain_vector(self.problem, parameter_values(self.problem, "actual"))

    def at(self, theta) -> Plant:
        """Eq. (8) at θ, or at each row of a batch (leading axes kept): by the affine
        expansion when the model is affine in θ, otherwise by a full rebuild."""
        if self.affine is not None:
            return self.affine(theta)
        theta = np.asarray(theta)
        if theta.ndim == 1:
            return build_plant(self.problem, self.values_at(theta), sensors=self.sensors)
        batch = theta.shape[:-1]
        plants = [build_plant(self.problem, self.values_at(t), sensors=self.sensors)
                  for t in theta.reshape(-1, theta.shape[-1])]
        p0 = plants[0]

        def stack(xs):
            xs = np.stack(xs)
            return xs.reshape(batch + xs.shape[1:])

        rows = {k: tuple(stack([p.rows[k][i] for p in plants]) for i in (0, 1))
                for k in p0.rows}
        return Plant(stack([p.A for p in plants]), stack([p.B for p in plants]),
                     stack([p.Bc for p in plants]), p0.n_dof, p0.n_wf, p0.has_amd, rows)


def affine_plant(problem: Problem, fixed: ParameterValues, names: list[str],
                 theta0: Theta, sensors=None):
    """If eq. (8) is affine in θ (A = A_0 + Σ θ_j A_j, likewise B, B_c and the output rows),
    a function evaluating it cheaply; else None. Affinity is checked numerically."""
    def build(theta):
        d = dict(fixed)
        d.update(zip(names, theta))
        return build_plant(problem, d, sensors=sensors)

    def flat(pl: Plant):
        parts = [pl.A, pl.B, pl.Bc] + [x for k in sorted(pl.rows) for x in pl.rows[k]]
        return np.concatenate([np.ravel(x) for x in parts])

    base = build(theta0)
    f0 = flat(base)
    steps = np.maximum(np.abs(theta0), 1.0) * 1e-2
    cols = []
    for j in range(len(names)):
        e = np.zeros(len(names))
        e[j] = steps[j]
        f1, f2 = flat(build(theta0 + e)), flat(build(theta0 + 2 * e))
        if not np.allclose(f2 - f1, f1 - f0, rtol=1e-9, atol=1e-12 * np.abs(f0).max()):
            return None
        cols.append((f1 - f0) / steps[j])
    J = np.array(cols).T if cols else np.zeros((f0.size, 0))
    probe = theta0 + steps * np.linspace(1.0, 2.0, len(names))
    if not np.allclose(flat(build(probe)), f0 + J @ (probe - theta0), rtol=1e-9,
                       atol=1e-12 * np.abs(f0).max()):
        return None
    shapes = [base.A.shape, base.B.shape, base.Bc.shape] + [
        x.shape for k in sorted(base.rows) for x in base.rows[k]]
    return AffinePlant(theta0, f0, J, shapes, sorted(base.rows), base.n_dof, base.n_wf,
                       base.has_amd)


@dataclass
class AffinePlant:
    """Eq. (8) as f(θ) = f_0 + J (θ - θ_0) on the plant's flattened matrices (A, B, B_c,
    then (P, D) of each output row, ``keys`` sorted); a plain object, so a model can be
    sent to another process."""

    theta0: np.ndarray
    f0: np.ndarray
    jacobian: np.ndarray          # for the one-pass θ gradient
    shapes: list[tuple[int, ...]]
    keys: list[str]
    n_dof: int
    n_wf: int
    has_amd: bool

    def __post_init__(self):
        bounds = np.cumsum([0] + [int(np.prod(sh)) for sh in self.shapes]).tolist()
        self._slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]

    def __call__(self, theta) -> Plant:
        theta = np.asarray(theta)
        f = self.f0 + (theta - self.theta0) @ self.jacobian.T
        batch = theta.shape[:-1]
        out = [f[..., sl].reshape(batch + sh) for sl, sh in zip(self._slices, self.shapes)]
        rows = {key: (out[3 + 2 * m], out[4 + 2 * m]) for m, key in enumerate(self.keys)}
        return Plant(out[0], out[1], out[2], self.n_dof, self.n_wf, self.has_amd, rows)
