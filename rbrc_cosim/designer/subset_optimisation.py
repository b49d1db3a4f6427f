"""Stochastic subset optimisation (Taflanidis & Beck 2008, CMAME 198: 88-101) of the free
gains: a global search of a box of gains that needs neither eq. (28) nor a gradient, for
when the expansion is not trusted.

Treat the gains φ as uncertain too, uniform on a box I₀, and look at the pairs (φ, θ)
that fail: their φ has the density π(φ) ∝ P(F|φ) (eq. 25 at each φ). A subset I of the
box with little of π's mass for its volume holds low-P designs. Here P(F|θ, φ) is known
(eq. 24, or Vanmarcke's), so the failures need not be simulated: N pairs φ_i ~ U(I_k),
θ_i ~ p(θ) weigh w_i = P(F|θ_i, φ_i) (1 where the loop is unstable), and

    Ĥ(I) = (Σ_{φ_i ∈ I} w_i / Σ_i w_i) / (V_I / V_{I_k})

estimates the ratio of I's mean P(F|φ) to I_k's. Each stage takes, among boxes of a
fixed fraction :data:`SHRINK` of I_k's volume and I_k's shape (centred on each sample,
moved inside I_k), the one of least Ĥ, and goes on from it while Ĥ < :data:`STOP`
(below that the samples still tell the subset from the rest). Where most of a box's pairs
fail (a wide first box: most gains there destabilise the loop), P saturates at 1 and
tells no subset from another; such a stage weighs by the expected out-crossings
-ln(1 - P) instead (:data:`CROSSINGS_CAP` where the loop is unstable), a monotone
stand-in, until a box's mean P is ½ or less. The final box's centre is
the design; its P(F|Θ) is the average of P(F|θ) over the sampling route's draws, and the
designer then polishes it by that route's gradient (:func:`optimise_gains`, one start).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.conditional import ConditionalModel

SHRINK = 0.25     # each stage's box, as a fraction of the last one's volume
STOP = 0.8        # Ĥ at or above this: the subset is not told from the rest
STAGES = 12       # at most
PAIRS = 1000      # (φ, θ) pairs a stage
MOST_GAINS = 6    # boxes of more free gains are not searched: a stage's subset shrinks
                  # each side by SHRINK^(1/n), and PAIRS samples resolve few dimensions
CROSSINGS_CAP = 50.0   # expected out-crossings of an unstable pair (a stage's early weights)


@dataclass(frozen=True)
class Stage:
    """One stage: the box it searched (centre, half-widths), Ĥ of the subset it chose,
    and the mean P(F|θ, φ) of its pairs (P(F|I_k), an average over the box)."""

    centre: np.ndarray
    half: np.ndarray
    H: float
    pf_box: float

    def to_dict(self) -> dict:
        return {"centre": self.centre.tolist(), "half_width": self.half.tolist(),
                "H": self.H, "pf_box": self.pf_box}


def search(cond: ConditionalModel, sample_theta, centre: np.ndarray, half: np.ndarray,
           rng: np.random.Generator, pairs: int = PAIRS, stages: int = STAGES,
           progress: Progress | None = None) -> tuple[list[Stage], np.ndarray, np.ndarray]:
    """The stages of stochastic subset optimisation from the box ``centre ± half``
    (gains), ``sample_theta(n, rng)`` drawing θ, and the box they end in (centre,
    half-widths): the one whose subsets were not told apart, or the :data:`STAGES`-th
    stage's choice."""
    centre, half = np.asarray(centre, float), np.asarray(half, float)
    out = []
    for _ in range(stages):
        phi = centre + half * rng.uniform(-1.0, 1.0, (pairs, len(centre)))
        thetas = sample_theta(pairs, rng)
        p = np.array([_pf(cond, t, g) for t, g in zip(thetas, phi)])
        if progress is not None:
            progress(pairs)
        # where most pairs fail, P saturates at 1 and tells no box from another: weigh
        # by the expected out-crossings -ln(1 - P) (capped) until the box's mean P ≤ ½
        with np.errstate(divide="ignore"):
            w = p if p.mean() <= 0.5 else np.minimum(-np.log1p(-p), CROSSINGS_CAP)
        new_half = half * SHRINK ** (1.0 / len(centre))
        # candidate boxes centred on each sample, moved inside the stage's box
        lo, hi = centre - half + new_half, centre + half - new_half
        cand = np.clip(phi, lo, hi)
        inside = np.all(np.abs(phi[None, :, :] - cand[:, None, :]) <= new_half, -1)
        mass = inside @ w
        best = int(np.argmin(mass))
        H = float(mass[best] / max(w.sum(), 1e-300) / SHRINK)
        out.append(Stage(centre, half, H, float(p.mean())))
        if H >= STOP:
            break
        centre, half = cand[best], new_half
    return out, centre, half


def _pf(cond: ConditionalModel, theta, gains) -> float:
    ev = cond.evaluate(theta, gains)
    return ev.pf if ev.stable else 1.0


def sso_start(cond: ConditionalModel, scale: np.ndarray, over, box: float, seed: int,
              progress: Progress | None = None):
    """The stages and the final box's centre of :func:`search` over the box |g_i| ≤
    ``box`` s_i (``scale``: s_i, the designer's gain scale) for the configuration of
    ``cond``, θ drawn from ``over`` (an :class:`~rbrc_cosim.designer.integral.Integral`:
    rows of its sampling draws picked at random)."""
    n = cond.layout.n_free
    if not 1 <= n <= MOST_GAINS:
        raise ParameterError("integral", f"stochastic subset optimisation searches boxes of "
                             f"1 to {MOST_GAINS} free gains; this configuration has {n} "
                             "(design it by --integral sampling or laplace)")
    if not (isinstance(box, (int, float)) and np.isfinite(box) and box > 0):
        raise ParameterError("box", f"give a positive half-width, got {box!r}")
    draws = over.draws

    def sample_theta(k, rng):
        return draws[rng.integers(len(draws), size=k)]
    stages, centre, _ = search(cond, sample_theta, np.zeros(n), box * scale,
                               np.random.default_rng([seed, 2008]), progress=progress)
    return stages, centre
