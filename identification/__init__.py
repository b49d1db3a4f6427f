"""Bayesian updating of the model parameters from recorded runs (Yuen & Beck 2003, §3.2).

The data are what a real installation records (measured excitation, command, noisy sensor
outputs); the likelihood is either the output error with the measured excitation
(:class:`~identification.likelihood.MeasuredExcitation`) or the Kalman-filter innovations
with the excitation withheld (:class:`~identification.likelihood.Ambient`); the sampler is
emcee's ensemble sampler in the prior's standard coordinates.
"""

from .identify import Identification, identify
from .posterior import load_posterior, save_posterior, summary

__all__ = ["Identification", "identify", "load_posterior", "save_posterior", "summary"]
