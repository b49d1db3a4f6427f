"""The AMD benchmark's evaluation criteria J1–J10 (Spencer, Dyke & Deoskar 1998), as the
paper's §4.2 describes them, computed by co-simulation of the evaluation model.

J1–J5 come from RMS responses to the stochastic (Kanai–Tajimi) excitation, J6–J10 from
peak responses to the El Centro and Hachinohe records (the worse of the two), each
normalised by the uncontrolled structure's:

    J1, J6   max over storeys of the drift, over the uncontrolled maximum
    J2, J7   max over floors of the absolute acceleration, likewise
    J3, J8   actuator displacement relative to the top floor, over the uncontrolled
             top-floor displacement
    J4, J9   actuator velocity relative to the top floor (central difference of the
             stroke), over the uncontrolled top-floor velocity (central difference)
    J5, J10  absolute actuator acceleration, over the uncontrolled top-floor absolute
             acceleration

The uncontrolled structure is the frame without the AMD.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from .cosim.run import simulate
from .errors import ProblemError
from .problem import Problem


def _responses(ds: xr.Dataset, case: str, n: int, dt: float) -> dict[str, np.ndarray]:
    c = ds.sel(case=case)
    drifts = [c[f"drift_{i}"].values for i in range(1, n + 1)]
    acc = c["floor_acceleration"].values.T                     # (floor, time)
    x_top = c["floor_displacement"].sel(floor=n).values
    out = {"drift": np.array(drifts), "acc": acc, "x_top": x_top,
           "v_top": np.gradient(x_top, dt), "a_top": acc[-1]}
    if case != "uncontrolled":
        stroke = c["stroke"].values
        out["stroke"] = stroke
        out["stroke_velocity"] = np.gradient(stroke, dt)
        out["actuator_acc"] = c["actuator_acceleration"].values
    return out


def _ratios(con: dict, unc: dict, stat) -> list[float]:
    return [float(stat(con["drift"]).max() / stat(unc["drift"]).max()),
            float(stat(con["acc"]).max() / stat(unc["acc"]).max()),
            float(stat(con["stroke"]) / stat(unc["x_top"])),
            float(stat(con["stroke_velocity"]) / stat(unc["v_top"])),
            float(stat(con["actuator_acc"]) / stat(unc["a_top"]))]


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.nanmean(np.asarray(x) ** 2, axis=-1))


def peak(x: np.ndarray) -> np.ndarray:
    return np.nanmax(np.abs(np.asarray(x)), axis=-1)


def criteria(problem: Problem, controller: str, gains, *, seed: int = 0,
             duration: float | None = None, progress=None) -> dict:
    """J1–J10 of ``controller`` with ``gains`` on the evaluation model."""
    b = problem.benchmark
    if b is None:
        raise ProblemError(f"problem '{problem.name}' has no [benchmark] section")
    needed = {f"drift_{i}" for i in range(1, problem.structure.storeys + 1)} | {
        "stroke", "actuator_acceleration"}
    missing = needed - {q.name for q in problem.quantities}
    if missing:
        raise ProblemError(f"the benchmark needs the quantities {sorted(missing)}")
    n, dt = problem.structure.storeys, problem.dt
    T = b.stochastic_duration if duration is None else duration
    cases = ("uncontrolled", "controlled")
    runs = {"stochastic": simulate(problem, controller, gains, "kanai-tajimi", duration=T,
                                   structure="nominal", seed=seed, cases=cases,
                                   sensors=set())}
    if progress:
        progress("stochastic")
    for rec in ("elcentro", "hachinohe"):
        runs[rec] = simulate(problem, controller, gains, rec, structure="nominal", seed=seed,
                             amplitude=b.record_amplitude, time_scale=b.record_time_scale,
                             cases=cases, sensors=set())
        if progress:
            progress(rec)
    diverged = {k: bool(int(ds["diverged"].sel(case="controlled"))) for k, ds in runs.items()}
    res = {k: (_responses(ds, "controlled", n, dt), _responses(ds, "uncontrolled", n, dt))
           for k, ds in runs.items()}
    J = _ratios(*res["stochastic"], rms)
    quake = [_ratios(*res[r], peak) for r in ("elcentro", "hachinohe")]
    J += [max(a, b_) for a, b_ in zip(*quake)]
    out = {f"J{i + 1}": J[i] for i in range(10)}
    out.update({"stable": not any(diverged.values()), "diverged": diverged,
                "stochastic_duration": T, "records": {
                    r: dict(zip([f"J{i}" for i in range(6, 11)], q))
                    for r, q in zip(("elcentro", "hachinohe"), quake)}})
    return out
