"""Physical constants and the units the records use."""

G = 9.80665  # standard gravity (m/s²)
