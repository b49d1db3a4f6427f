"""What a real installation has between the sensors and the actuator, for a loop that
steps a system of FMUs (:mod:`rbrc_cosim.cosim.master`): A/D quantisation of the noisy
readings, the controller u[k] = Σ_p G_p z[k−p] (eq. 12), saturation, D/A quantisation, and
the computational delay (whole control steps d and a fraction δ of Δt).
"""

from __future__ import annotations

import math

from rbrc_cosim.design.controller import Controller
from rbrc_cosim.model.problem import Cosim


def quantiser(bits, rng_):
    """Round to the converter's steps of 2·range / 2^bits and clip to ±range (None: none)."""
    if bits is None:
        return None
    lsb = 2.0 * rng_ / 2**bits
    return lambda x: min(max(round(x / lsb) * lsb, -rng_), rng_)


class ControlLaw:
    """u[k] from the readings z[k] and the history of readings (the controller's state)."""

    def __init__(self, opts: Cosim, controller: Controller | None):
        fed = controller is not None and controller.G.size
        self.G = controller.G.tolist() if fed else [[]]
        self.n_o = len(self.G[0])
        self.hist = [[0.0] * self.n_o for _ in self.G]
        self.zq = quantiser(opts.measurement_bits, opts.measurement_range) if fed else None
        self.uq = quantiser(opts.command_bits, opts.command_range)
        self.limit = opts.command_limit

    def __call__(self, z: list[float]) -> float:
        u = 0.0
        if self.n_o:
            if self.zq is not None:
                z = [self.zq(x) for x in z]
            self.hist.pop()
            self.hist.insert(0, z)
            for gp, zp in zip(self.G, self.hist):
                for g, x in zip(gp, zp):
                    u += g * x
        if self.limit is not None:
            u = min(max(u, -self.limit), self.limit)
        if self.uq is not None:
            u = self.uq(u)
        return u


def delay_segments(delay: float, dt: float) -> tuple[int, list[tuple[float, int]]]:
    """The whole steps d of a delay of ``delay`` Δt and the segments of one control step:
    (length, lag) pairs; with a fraction δ the previous command is held for δΔt first."""
    d = int(math.floor(delay + 1e-12))
    frac = delay - d
    return d, ([(frac * dt, 1), ((1.0 - frac) * dt, 0)] if frac > 1e-12 else [(dt, 0)])
