"""Second-order filter stages between the structure and a sensor's reading.

A stage is ω0²/(s² + 2ζω0 s + ω0²) on its input (a low-pass: the sensor filter H_i of
eq. 4 with ζ = 1/√2, an accelerometer's own dynamics, the anti-aliasing filter), or
ω0² s/(s² + 2ζω0 s + ω0²) (H_d, the differentiator of eq. 4). The same object gives the
design model its state-space rows (:meth:`FilterStage.matrices`) and the co-simulation
its FMU parameters (:meth:`FilterStage.fmu_parameters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rbrc_cosim.model.problem import Problem, Sensor

BUTTERWORTH = 1.0 / math.sqrt(2.0)

StageKind = Literal["low-pass", "differentiator"]


@dataclass(frozen=True)
class FilterStage:
    """ẋ = A x + b r, y = c x with x = [x₁, ẋ₁], r the stage's input. ``omega`` may be
    complex (complex-step derivatives of the design model)."""

    omega: complex | float
    damping: float = BUTTERWORTH
    kind: StageKind = "low-pass"

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A (2, 2), b (2,), c (2,)); the output is x₁ (low-pass) or ẋ₁ (differentiator)."""
        w = self.omega
        dtype = np.result_type(np.asarray(w), float)
        A = np.array([[0.0, 1.0], [-w * w, -2.0 * self.damping * w]], dtype=dtype)
        b = np.array([0.0, w * w], dtype=dtype)
        c = np.array([0.0, 1.0] if self.kind == "differentiator" else [1.0, 0.0])
        return A, b, c

    def fmu_parameters(self) -> dict[str, float]:
        """The stage as a LinearStateSpace_2x1x1 FMU's parameters."""
        A, b, c = self.matrices()
        p = {f"A[{i + 1},{j + 1}]": float(A[i, j]) for i in range(2) for j in range(2)}
        p.update({"B[1,1]": float(b[0]), "B[2,1]": float(b[1]),
                  "C[1,1]": float(c[0]), "C[1,2]": float(c[1]), "D[1,1]": 0.0})
        return p

    @property
    def frequency(self) -> float:
        """ω0 / 2π (Hz)."""
        return abs(self.omega) / (2 * math.pi)


def sensor_filter(sensor: Sensor, cutoff: float) -> FilterStage:
    """The sensor's own filter H_i or H_d (eq. 4), with its cut-off ω0 resolved."""
    return FilterStage(cutoff, BUTTERWORTH, sensor.filter)


def evaluation_stages(problem: Problem, sensor: Sensor) -> list[FilterStage]:
    """The stages the co-simulation puts before a sensor's reading and the design model
    lacks, in signal order: an accelerometer's own dynamics ([cosim] accelerometer,
    acceleration sensors only), then the data acquisition's anti-aliasing filter
    ([cosim] anti_aliasing)."""
    opts = problem.cosim
    chain = []
    if opts.accelerometer is not None and sensor.kind == "acceleration":
        chain.append(FilterStage(opts.accelerometer, opts.accelerometer_damping))
    if opts.anti_aliasing is not None:
        chain.append(FilterStage(opts.anti_aliasing))
    return chain


def sensor_stages(problem: Problem, sensor: Sensor,
                  cutoffs: dict[str, float]) -> list[FilterStage]:
    """Every stage between the structure and a sensor's reading in the co-simulation, in
    signal order: :func:`evaluation_stages`, then the sensor's own filter if ``cutoffs``
    (sensor name → ω0 at the run's parameters) has one for it."""
    chain = evaluation_stages(problem, sensor)
    if sensor.name in cutoffs:
        chain.append(sensor_filter(sensor, cutoffs[sensor.name]))
    return chain
