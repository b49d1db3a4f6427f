"""The problem and its model: problem files, priors, the plant of eqs. (1)-(9)."""
