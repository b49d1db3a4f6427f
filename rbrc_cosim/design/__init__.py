"""Controller design (§3): the optimiser of the gains G_p of eq. (12)."""

from rbrc_cosim.design.optimiser import Design, design, design_gains, robust_model

__all__ = ["Design", "design", "design_gains", "robust_model"]
