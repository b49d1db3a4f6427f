"""One co-simulation command: the uncontrolled, passive and controlled cases under the same
ground motion, gathered into one run record (an xarray Dataset with a ``case`` dimension).

The uncontrolled case is the structure without the AMD (as in the paper's Table III), the
passive case the AMD with all gains zero, the controlled case the given gains.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.plant import parameter_values
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.io.records import provenance
from rbrc_cosim.cosim.excitation import ground_motion
from rbrc_cosim.cosim.master import (CASES, CaseRun, Controller, plant_for, run_case, sensor_output,
                     sensor_stages)


def simulate(problem: Problem, controller: str, gains, excitation: str, *,
             duration: float | None = None, structure: str = "actual", seed: int = 0,
             amplitude: float = 1.0, time_scale: float = 1.0, fmus: dict | None = None,
             cases: tuple[str, ...] = CASES, sensors: set[str] | None = None,
             progress=None) -> xr.Dataset:
    """Co-simulate ``cases`` and return the run record (``sensors``: see run_case)."""
    for c in cases:
        if c not in CASES:
            raise ProblemError(f"unknown case '{c}'; allowed: {', '.join(CASES)}")
    theta = parameter_values(problem, structure)
    layout = Layout.from_controller(problem.controller(controller))
    gains = np.asarray(gains, dtype=float)
    if gains.shape != (layout.n_free,):
        raise ProblemError(f"controller '{controller}' has {layout.n_free} free gains, "
                           f"got {gains.size}")
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ProblemError(f"--duration must be a positive number of seconds, got {duration}")
    ss = np.random.SeedSequence(seed)
    rng_ex, rng_noise = (np.random.default_rng(s) for s in ss.spawn(2))
    n_steps = None if duration is None else int(round(duration / problem.dt))
    gm = ground_motion(problem, theta, excitation, n_steps, rng_ex, amplitude, time_scale)
    K = len(gm.values)
    noise = {s.name: s.noise_std * rng_noise.standard_normal(K) for s in problem.sensors}
    runs: dict[str, CaseRun] = {}
    shas: dict[str, str] = {}
    for c in cases:
        plant = plant_for(problem, theta, c, fmus)
        shas.update(plant.sha256)
        ctl = None
        if c == "controlled" and layout.n_free:
            ctl = Controller.of(layout, gains)
        runs[c] = (run_case(problem, plant, ctl, gm.values, noise, sensors=sensors), plant)
        if progress is not None:
            progress(c)
    return run_dataset(problem, controller, gains, theta, structure, seed, gm, noise,
                       runs, shas)


def performance_quantities(problem: Problem, r: CaseRun, plant) -> dict[str, np.ndarray]:
    """The true performance quantities q (eq. 21, without m) of one case's run; those the
    case has no AMD for are left out."""
    col = {name: r.outputs[:, i] for i, name in enumerate(r.output_names)}
    out = {}
    for q in problem.quantities:
        if q.kind == "drift":
            i = q.storey
            out[q.name] = col[f"x_{i}"] - (col[f"x_{i - 1}"] if i > 1 else 0.0)
        elif q.kind == "floor-acceleration":
            out[q.name] = col[f"a_{q.storey}"]
        elif not plant.has_amd:
            continue
        elif q.kind == "stroke":
            out[q.name] = col["stroke"]
        elif q.kind == "force-per-actuator-mass":
            out[q.name] = r.force / plant.m_amd
        elif q.kind == "actuator-acceleration":
            out[q.name] = col["amd_a"]
    return out


def run_dataset(problem: Problem, controller: str, gains, theta: dict, structure: str,
                seed: int, gm, noise: dict, runs: dict, shas: dict) -> xr.Dataset:
    K = len(gm.values)
    n = problem.structure.storeys
    cases = list(runs)
    time = np.arange(K) * problem.dt
    sensors = [s.name for s in problem.sensors]
    nc = len(cases)
    disp = np.full((nc, K, n), np.nan)
    acc = np.full((nc, K, n), np.nan)
    meas = np.full((nc, K, len(sensors)), np.nan)
    cmd = np.full((nc, K), np.nan)
    force = np.full((nc, K), np.nan)
    qty = {q.name: np.full((nc, K), np.nan) for q in problem.quantities}
    diverged = np.zeros(nc, dtype=np.int8)
    messages = []
    for ci, c in enumerate(cases):
        r, plant = runs[c]
        m = r.steps_done
        col = {name: r.outputs[:, i] for i, name in enumerate(r.output_names)}
        for i in range(n):
            disp[ci, :m, i] = col[f"x_{i + 1}"]
            acc[ci, :m, i] = col[f"a_{i + 1}"]
        for j, s in enumerate(sensors):
            out = sensor_output(problem, s, n)
            staged = bool(sensor_stages(problem, problem.sensor(s), plant.filters))
            if s in r.filtered:
                meas[ci, :m, j] = r.filtered[s] + noise[s][:m]
            elif out in col and not staged:
                meas[ci, :m, j] = col[out] + noise[s][:m]
        if plant.has_amd:
            cmd[ci, :m] = r.command
            force[ci, :m] = r.force
        for name, values in performance_quantities(problem, r, plant).items():
            qty[name][ci, :m] = values
        diverged[ci] = int(r.diverged)
        if r.diverged:
            messages.append(f"{c}: {r.message}")
    units = {"drift": "m", "stroke": "m", "force-per-actuator-mass": "m/s2",
             "actuator-acceleration": "m/s2", "floor-acceleration": "m/s2"}
    data = {
        "ground_acceleration": (("time",), gm.values,
                                {"long_name": f"ground acceleration ({gm.name})", "units": "m/s2"}),
        "command": (("case", "time"), cmd, {"long_name": "command u[k] = Σ G_p z[k-p]",
                                            "units": "per floor mass"}),
        "control_force": (("case", "time"), force, {"long_name": "actuator force f_c",
                                                    "units": "N"}),
        "measurement": (("case", "time", "sensor"), meas,
                        {"long_name": "measured outputs z (with noise)", "units": "SI"}),
        "floor_displacement": (("case", "time", "floor"), disp,
                               {"long_name": "floor displacement relative to the ground",
                                "units": "m"}),
        "floor_acceleration": (("case", "time", "floor"), acc,
                               {"long_name": "absolute floor acceleration", "units": "m/s2"}),
        "diverged": (("case",), diverged, {"long_name": "1 where the run diverged"}),
    }
    for q in problem.quantities:
        data[q.name] = (("case", "time"), qty[q.name],
                        {"long_name": f"{q.kind}" + (f" {q.storey}" if q.storey else ""),
                         "units": units[q.kind], "threshold": q.threshold})
    ds = xr.Dataset(
        data,
        coords={"case": cases, "time": ("time", time, {"units": "s"}),
                "floor": np.arange(1, n + 1), "sensor": sensors},
        attrs=provenance(kind="run", problem=problem.name, controller=controller,
                         gains=[float(x) for x in gains], theta=theta, structure=structure,
                         seed=int(seed), excitation=gm.name, dt=problem.dt,
                         fmu_sha256=shas, diverged=int(diverged.any()),
                         noise_std={s.name: s.noise_std for s in problem.sensors},
                         messages=messages, excitation_provenance=gm.provenance),
    )
    return ds


def summary(ds: xr.Dataset, quantities: list[str]) -> dict:
    """σ and peak of every performance quantity, per case."""
    out = {}
    for c in ds["case"].values.tolist():
        out[c] = {}
        for q in quantities:
            x = ds[q].sel(case=c).values
            x = x[np.isfinite(x)]
            out[c][q] = ({"sigma": float(np.std(x)), "peak": float(np.max(np.abs(x)))}
                         if x.size else {"sigma": None, "peak": None})
    return out


def gains_attr(ds: xr.Dataset) -> list[float]:
    return json.loads(ds.attrs["gains"])
