"""What a real installation has between the sensors and the actuator, for a loop that
steps a system of FMUs (:mod:`rbrc_cosim.cosim.master`): A/D quantisation of the noisy
readings, the controller u[k] = Σ_p G_p z[k−p] (eq. 12), saturation, D/A quantisation, and
the computational delay (whole control steps d and a fraction δ of Δt).

The numbers are gathered here; the master's C loop (``master_kernel.c``,
``control_law``) applies them at every control step: quantise each reading, push it into
the history, sum G_p z[k−p] lag by lag, clip to ±limit, quantise the command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.problem import Cosim


@dataclass(frozen=True)
class Converter:
    """An A/D or D/A converter: rounds to steps of 2·range / 2^bits (half to even) and
    clips to ±range."""

    lsb: float
    range: float

    @classmethod
    def of(cls, bits: int | None, span: float) -> "Converter | None":
        return None if bits is None else cls(2.0 * span / 2**bits, span)


class ControlLaw:
    """u[k] from the readings z[k] and the controller's state: the history of readings
    (eq. 12), or a state-space controller's own."""

    def __init__(self, opts: Cosim, controller: Controller | None, n_u: int = 1):
        fed = controller is not None and controller.feeds_back
        self.n_o = len(controller.sensors) if fed else 0
        self.n_u = n_u                      # the commands: one per actuator of the problem
        self.dynamic = bool(fed and controller.layout.dynamic)
        if self.dynamic:      # x_c[k+1] = A x_c + B z, u = C x_c + D z
            self.A, self.B, self.C, self.D = (np.ascontiguousarray(X, dtype=float)
                                              for X in controller.state_space())
            self.G = np.zeros((1, n_u, self.n_o))
        else:
            self.G = np.array(controller.G if fed else np.zeros((1, n_u, 0)), dtype=float)
        rows = self.C.shape[0] if self.dynamic else self.G.shape[1]
        if rows != n_u:
            raise ProblemError(f"controller '{controller.name}' commands {rows} "
                               f"actuator(s); the problem has {n_u}")
        self.zq = Converter.of(opts.measurement_bits, opts.measurement_range) if fed else None
        self.uq = Converter.of(opts.command_bits, opts.command_range)
        self.limit = opts.command_limit


def delay_segments(delay: float, dt: float) -> tuple[int, list[tuple[float, int]]]:
    """The whole steps d of a delay of ``delay`` Δt and the segments of one control step:
    (length, lag) pairs; with a fraction δ the previous command is held for δΔt first."""
    d = int(math.floor(delay + 1e-12))
    frac = delay - d
    return d, ([(frac * dt, 1), ((1.0 - frac) * dt, 0)] if frac > 1e-12 else [(dt, 0)])
