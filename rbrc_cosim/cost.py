"""What one command may ask of the machine: a bound on the control steps of its whole
study, checked before any work, so that a slip of the keyboard (``--per-level 10000000``,
``--intensity 0.05:1.5:100000``, TMCMC's ``--chain-steps 100000``) is refused with the
projected cost instead of running on for days with no estimate.

The bound is 10¹⁰ control steps: runs × steps per run for a co-simulated study (each case
of a run counted), likelihood evaluations × the record's steps for an identification (one
evaluation replays the record once). At the 1–15 µs a step costs here
(``bench/cosim_speed.py``), 3 to 40 hours on one core. ``RBRC_MAX_STEPS`` raises it for a
study that is meant to be that large.
"""

from __future__ import annotations

import math
import os

from rbrc_cosim.errors import ParameterError

MAX_STEPS = 1e10
SECONDS_PER_STEP = 15e-6          # a slow step here: the projection's upper figure


def max_steps() -> float:
    text = os.environ.get("RBRC_MAX_STEPS", "").strip()
    try:
        return float(text) if text else MAX_STEPS
    except ValueError:
        return MAX_STEPS


def check_work(parameter: str, runs: float, steps: float, what: str,
               unit: str = "runs") -> None:
    """Refuse ``runs`` co-simulations (or likelihood evaluations: ``unit``) of ``steps``
    control steps each when their product exceeds the bound (module docstring), naming the
    parameter and the projection."""
    total = float(runs) * float(steps)
    limit = max_steps()
    if not math.isfinite(total) or total > limit:
        hours = total * SECONDS_PER_STEP / 3600.0
        raise ParameterError(parameter, f"{what} is {runs:.3g} {unit} of {steps:.3g} "
                             f"control steps, {total:.3g} steps in all (up to {hours:.3g} "
                             f"hours on one core); at most {limit:.0e} are run "
                             "(RBRC_MAX_STEPS)")


def check_span(dt: float, duration: float, warmup: float, max_sample_steps: float) -> int:
    """The control steps of one sample of ``warmup`` + ``duration`` seconds, after the
    checks: both finite, the duration at least one control step Δt, the warm-up ≥ 0,
    the sample within ``max_sample_steps``."""
    if not (math.isfinite(duration) and duration >= dt):
        raise ParameterError("duration", f"the counted duration must be a finite number of "
                             f"seconds, at least one control step (Δt = {dt:g} s), got "
                             f"{duration:g}")
    if not (math.isfinite(warmup) and warmup >= 0):
        raise ParameterError("warmup", f"the warm-up must be a finite number of seconds "
                             f"≥ 0, got {warmup:g}")
    steps = (warmup + duration) / dt
    if steps > max_sample_steps:
        raise ParameterError("duration", f"a sample of {warmup:g} s warm-up and "
                             f"{duration:g} s is {steps:.3g} steps of Δt; at most "
                             f"{max_sample_steps:.0e} per sample are supported")
    return int(round(steps))
