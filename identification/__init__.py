"""Bayesian updating of the model parameters from recorded runs (see issue 4)."""
