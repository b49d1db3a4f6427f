"""Failure probabilities: ZOH and closed loop (eqs. 10-19), stationary response (20-21),
P(F|θ) (22-24), P(F|Θ) (25-28), and the first passage beyond the Poisson assumption."""
