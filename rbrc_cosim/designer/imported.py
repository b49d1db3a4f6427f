"""``rbrc import opensees`` with the thresholds put at a stated multiple of the uncontrolled
σ: the model layer imports the frame (:mod:`rbrc_cosim.model.opensees`); σ needs eq. (20),
which lives above it."""

from __future__ import annotations

import functools

from rbrc_cosim.model.opensees import import_opensees as _import


def passive_sigma(problem) -> dict[str, float]:
    """Each quantity's σ with the passive AMD at the nominal θ (eq. 20)."""
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.designer.evaluation import evaluate
    ev = evaluate(problem, Controller.of(problem, "passive")).conditional
    if not ev.stable:
        return {}
    return {q.name: float(ev.sigma[i]) for i, q in enumerate(problem.quantities)}


@functools.wraps(_import)
def import_opensees(*args, **kwargs):
    kwargs.setdefault("sigma_of", passive_sigma)
    return _import(*args, **kwargs)
