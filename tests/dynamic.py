"""Example 1 with state-space controllers beside its own (issue 27): C3 and C2 written as
state-space controllers (the readings' history as the state; D only), and a controller
with a state of its own (a first-order low-pass filter on x_4)."""
import math

from rbrc_cosim.model.loading import builtin_text, parse_problem

A_LOWPASS = math.exp(-2 * math.pi * 20.0 * 0.01)     # a 20 Hz first-order filter at Δt

CONTROLLERS = f"""
[controllers.C3ss]
kind = "state-space"
sensors = ["x_4"]
A = [[0.0, 0.0], [1.0, 0.0]]
B = [[1.0], [0.0]]
C = [[-26.63, -20.98]]
D = [[134.58]]

[controllers.C2d]
kind = "state-space"
sensors = ["x_4"]
D = 86.15

[controllers.lowpass]
kind = "state-space"
sensors = ["x_4"]
A = {A_LOWPASS!r}
B = {1 - A_LOWPASS!r}
C = 60.0
D = 26.0
"""


def dynamic_problem(extra: str = ""):
    return parse_problem(builtin_text("four-storey") + CONTROLLERS + extra, "four-storey")
