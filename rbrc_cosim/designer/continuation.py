"""Continuation in the number of lags of eq. (12): a controller with a long memory designed
from the optimum of a shorter one.

The gains of many lagged measurements of one output are strongly correlated, and random
starts in so many gains land in poor basins near instability. Example 1's roof
displacement with lags 0-15 and the designer's three starts (zero and two random gains,
the best after screening continued): eq. (28) 2.8e-3, while 4000 fresh prior draws give
7.5e-3 ± 1.0e-3 with 11 unstable loops. By 3 → 8 → 16 lags, the first stage with those
starts and each later one started from the shorter optimum with the new lags' gains zero
(the shorter controller itself, so no stage starts worse than the last ended): eq. (28)
3.6e-5, the same draws 3.8e-5 ± 0.13e-5, none unstable (bench/long_memory.py).
"""

from __future__ import annotations

import numpy as np

from rbrc_cosim.reliability.discrete import Layout

FIRST = 3            # lags of the first stage (C3's memory)
LONG = 4             # more lags than this are designed by continuation


def stages(layout: Layout) -> list[Layout]:
    """The layouts designed in turn: the first ``FIRST`` lags (in the configuration's
    order), then doubling, then all of them; only the layout itself when it has at most
    ``LONG`` lags or is not an output-feedback law."""
    if layout.dynamic or len(layout.lags) <= LONG:
        return [layout]
    out, k = [], FIRST
    while k < len(layout.lags):
        out.append(Layout(layout.sensors, layout.lags[:k], layout.outputs, layout.actuators,
                          layout.pattern))
        k = 8 if k < 8 else 2 * k
    return out + [layout]


def padded(gains: np.ndarray, layout: Layout) -> np.ndarray:
    """Gains of a shorter stage (a prefix of ``layout``'s lags) with the remaining lags'
    gains zero: the free gains are ordered lag by lag."""
    gains = np.asarray(gains, dtype=float)
    out = np.zeros(layout.n_free)
    out[:len(gains)] = gains
    return out
