"""Analyses of a design: Monte Carlo validation, the AMD benchmark criteria, the
stability of the evaluation model's loop with its delay."""
