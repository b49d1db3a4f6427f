"""One co-simulation command: the uncontrolled, passive and controlled cases under the same
ground motion, gathered into one run record (an xarray Dataset with a ``case`` dimension).

The uncontrolled case is the structure without the AMD (as in the paper's Table III), the
passive case the AMD with all gains zero, the controlled case the given gains.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import xarray as xr

from rbrc_cosim.cosim.excitation import GroundMotion, ground_motion
from rbrc_cosim.cosim.master import SystemRun, run_system
from rbrc_cosim.cosim.system_plan import SystemPlan, plan_system
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.io.records import common_units, provenance, udunits
from rbrc_cosim.model.builtin_plant import BUILT_IN, CASES, builtin_system
from rbrc_cosim.model.kinds import QUANTITY_KINDS, sensor_units
from rbrc_cosim.model.parameters import ParameterValues, Which, parameter_values
from rbrc_cosim.model.problem import MAX_STEPS, Problem
from rbrc_cosim.progress import Progress


def simulate(problem: Problem, controller: Controller, excitation: str | GroundMotion, *,
             duration: float | None = None, structure: Which = "actual", seed: int = 0,
             amplitude: float = 1.0, time_scale: float = 1.0, fmus: dict | None = None,
             cases: tuple[str, ...] = CASES, sensors: set[str] | None = None,
             progress: Progress | None = None) -> xr.Dataset:
    """Co-simulate ``cases`` under one ground motion and return the run record
    (``sensors``: see :func:`run_plant`; ``progress(1)`` after each
    case). The controller's design values are applied to the problem first.

    Parameters
    ----------
    problem : Problem
    controller : Controller
    excitation : str or GroundMotion
        ``white``, ``kanai-tajimi``, ``elcentro``, ``hachinohe``, a CSV file of
        time_s,acceleration (m/s²), or a sample made elsewhere.
    duration : float, optional
        Seconds (default: T, or the whole record).
    structure : {"actual", "nominal"}
        The structure the FMUs play.
    seed : int
        Seed of the excitation and of the sensors' noise.
    cases : tuple of str
        Of ``uncontrolled``, ``passive``, ``controlled``.

    Returns
    -------
    xarray.Dataset
        The run record: excitation, command, control force, measurements, floors and
        every performance quantity per case (``docs/findings/cosimulation.md``).

    Raises
    ------
    ParameterError
        An unknown excitation or case, a duration below one Δt or above the supported
        steps, a non-finite amplitude or time scale.
    ProblemError
        An FMU that fails, hangs or gives NaN (named, with its call and time).

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> ds = r.simulate(p, r.Controller.of(p, "C3"), "elcentro")    # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    for c in cases:
        if c not in CASES:
            raise ParameterError("cases", f"unknown case '{c}'; allowed: {', '.join(CASES)}")
    values = parameter_values(problem, structure)
    if duration is not None and not (np.isfinite(duration) and duration >= problem.dt):
        raise ParameterError("duration", f"the duration must be at least one control step "
                             f"(Δt = {problem.dt:g} s), got {duration}")
    if duration is not None and duration / problem.dt > MAX_STEPS:
        raise ParameterError("duration", f"{duration:g} s is {duration / problem.dt:.3g} "
                             f"steps of Δt; at most {MAX_STEPS:.0e} are supported")
    ss_ex, ss_noise = np.random.SeedSequence(seed).spawn(2)
    rng_ex = np.random.default_rng(ss_ex)
    n_steps = None if duration is None else int(round(duration / problem.dt))
    if isinstance(excitation, GroundMotion):       # a sample made elsewhere (fragility)
        gm = replace(excitation, values=amplitude * excitation.values[:n_steps],
                     others=None if excitation.others is None
                     else amplitude * excitation.others[:n_steps])
    else:
        gm = ground_motion(problem, values, excitation, n_steps, rng_ex, amplitude,
                           time_scale)
    K = len(gm.values)
    # a yielding building runs on in free vibration after the record, until its motion
    # has decayed, for its permanent set (residual drift); the record keeps the K rows
    tail = free_vibration_tail(problem, values)
    n_tail = int(round(tail / problem.dt))
    ag = gm.all_directions                       # (steps, shaking directions)
    if n_tail:
        ag = np.vstack([ag, np.zeros((n_tail, ag.shape[1]))])
    # one stream per sensor, each a sequence in time: a longer run extends a shorter one
    streams = ss_noise.spawn(len(problem.sensors))
    noise = {s.name: s.noise_std * np.random.default_rng(c).standard_normal(K + n_tail)
             for s, c in zip(problem.sensors, streams)}
    runs: dict[str, tuple[SystemRun, SystemPlan]] = {}
    shas: dict[str, dict[str, str]] = {"sha256": {}, "path": {}}
    skipped = [gm.note] if gm.note else []
    for c in cases:
        if problem.plant is not None and c == "uncontrolled":
            skipped.append("the uncontrolled case is not run: a [plant] system has no "
                           "variant without the AMD")
            if progress is not None:
                progress(1)
            continue
        fed_back = controller if c == "controlled" and controller.feeds_back else None
        runs[c] = run_plant(problem, values, c, fed_back, ag, noise, fmus, sensors)
        shas["sha256"].update(runs[c][1].sha256)
        shas["path"].update(runs[c][1].paths)
        if progress is not None:
            progress(1)
    return run_dataset(problem, controller, values, structure, seed, gm, noise, runs, shas,
                       skipped, n_tail)


TAIL_DECAY = 0.01           # the free-vibration tail: until the first mode is down to 1 %
TAIL_BOUNDS = (5.0, 120.0)  # s
TAIL_MEAN = 2.0             # s at the tail's end over which the permanent set is averaged


def free_vibration_tail(problem: Problem, values: ParameterValues) -> float:
    """Seconds of zero ground acceleration run after the record of a yielding building
    (0 for a linear one): ln(1/0.01) / (ζ₁ω₁), the time the elastic first mode takes to
    decay to 1 % of its amplitude, within 5 to 120 s. Its last 2 s give the permanent
    set."""
    st = problem.structure
    if getattr(st, "hysteresis", None) is None:
        return 0.0
    from rbrc_cosim.model.plant import modal_properties, structure_mck
    M, C, K, _ = structure_mck(problem, values, with_amd=False)
    hz, zeta = modal_properties(M, C, K)
    decay = zeta[0] * 2 * np.pi * hz[0] if len(hz) else 0.0     # ζ₁ω₁
    t = np.log(1.0 / TAIL_DECAY) / decay if decay > 0 else TAIL_BOUNDS[1]
    lo, hi = TAIL_BOUNDS
    return float(np.clip(np.ceil(t), lo, hi))


def run_plant(problem: Problem, values: ParameterValues, case: str,
              controller: Controller | None, ag: np.ndarray, noise: dict,
              fmus: dict | None = None, sensors: set[str] | None = None,
              substeps: int | None = None) -> tuple[SystemRun, SystemPlan]:
    """One case's co-simulation, (run, plan), stepped through the whole ground motion
    ``ag`` (one row per Δt) by the master: the problem's ``[plant]`` system, or the
    system the model layer writes from its structure, AMD, actuator and sensor sections
    (:func:`~rbrc_cosim.model.builtin_plant.builtin_system`, at ``substeps``
    communication steps per Δt if given). One path for either.

    ``sensors``: the built-in plant's sensors whose filters are simulated (default all;
    the controller's own are always included). The others' readings are not recorded.
    """
    if problem.plant is not None:
        if case == "uncontrolled":
            raise ParameterError("cases", "a [plant] system has no variant without the AMD: "
                                 "run the passive and controlled cases")
        plan = plan_system(problem, values, problem.dt)
    else:
        fed_back = set(controller.sensors) if controller is not None else set()
        system = builtin_system(problem, values, case, fed_back=fed_back, sensors=sensors,
                                fmus=fmus, substeps=substeps)
        plan = plan_system(problem, values, problem.dt, system, BUILT_IN)
    return run_system(problem, plan, controller, ag, noise), plan


def run_dataset(problem: Problem, controller: Controller, values: ParameterValues,
                structure: Which, seed: int, gm, noise: dict, runs: dict,
                shas: dict, skipped: list[str] = (), tail: int = 0) -> xr.Dataset:
    """The run record: per case and control step the excitation, command, force, the
    measured outputs z and the true responses and performance quantities. The runs may
    go on ``tail`` steps past the record (a yielding building's free vibration): those
    rows give the permanent set and are not kept."""
    K = len(gm.values) + tail
    n = problem.structure.storeys
    cases = list(runs)
    time = np.arange(K) * problem.dt
    sensors = [s.name for s in problem.sensors]
    nc = len(cases)
    disp = np.full((nc, K, n), np.nan)
    acc = np.full((nc, K, n), np.nan)
    meas = np.full((nc, K, len(sensors)), np.nan)
    cmd = np.full((nc, K), np.nan)
    acts = problem.actuator_names
    cmds = np.full((nc, K, len(acts)), np.nan)        # several actuators: each command
    force = np.full((nc, K), np.nan)
    qty = {q.name: np.full((nc, K), np.nan) for q in problem.quantities}
    diverged = np.zeros(nc, dtype=np.int8)
    messages = []
    hysteretic = any(plan.yield_drift for _, plan in runs.values())
    if hysteretic:
        restoring = np.full((nc, K, n), np.nan)
        energy = np.full((nc, K, n), np.nan)
        dy = np.array(next(plan.yield_drift for _, plan in runs.values()))
    for ci, c in enumerate(cases):
        r, plan = runs[c]
        m = r.steps_done
        _system_columns(problem, r, plan, noise, ci, (disp, acc, meas, cmd, cmds, force))
        if hysteretic:
            for i, (f, e) in enumerate(zip(plan.restoring, plan.energy)):
                restoring[ci, :m, i] = r.values[f]
                energy[ci, :m, i] = r.values[e]
        for name, series in r.quantities.items():
            qty[name][ci, :m] = series
        diverged[ci] = int(r.diverged)
        if r.diverged:
            messages.append(f"{c}: {r.message}")
    hyst = hysteresis_records(disp, restoring, energy, dy, tail, problem.dt) \
        if hysteretic else {}
    K -= tail                                    # the record's own rows from here on
    time = time[:K]
    disp, acc, meas, cmd, cmds, force = (x[:, :K] for x in (disp, acc, meas, cmd, cmds,
                                                            force))
    qty = {k: v[:, :K] for k, v in qty.items()}
    data = _variables(problem, gm, K, (cmd, cmds, force, meas, disp, acc, diverged), qty,
                      sensors)
    coords = {"case": cases, "time": ("time", time, {"units": "s"}),
              "floor": np.arange(1, n + 1), "sensor": sensors,
              "sensor_units": ("sensor", sensor_units(problem, sensors))}
    if len(acts) > 1:
        coords["actuator"] = acts
    if gm.others is not None:
        coords["direction"] = problem.directions
    labels = getattr(problem.structure, "model", None)
    if labels is not None:                     # a linear structure: its DOFs by label
        coords["dof"] = ("floor", list(labels.kept_labels))
    if hysteretic:
        data.update(hyst)
        coords["storey"] = np.arange(1, n + 1)
    ds = xr.Dataset(
        data,
        coords=coords,
        attrs=provenance(kind="run", problem=problem.name, controller=controller.name,
                         gains=[float(x) for x in controller.gains], parameter_values=values,
                         structure=structure,
                         seed=int(seed), excitation=gm.name, dt=problem.dt,
                         fmu_sha256=shas["sha256"], fmu_path=shas["path"],
                         diverged=int(diverged.any()),
                         noise_std={s.name: s.noise_std for s in problem.sensors},
                         messages=messages, notes=list(skipped),
                         excitation_provenance=gm.provenance,
                         excitation_resampling=gm.resampling),
    )
    return ds


def _variables(problem: Problem, gm, K: int, arrays, qty: dict, sensors) -> dict:
    """The run record's variables, with their names, units and long names."""
    cmd, cmds, force, meas, disp, acc, diverged = arrays
    acts = problem.actuator_names
    data = {
        "ground_acceleration": (("time",), gm.values,
                                {"long_name": f"ground acceleration ({gm.name})"
                                 + (f", direction {problem.directions[0]}"
                                    if gm.others is not None else ""),
                                 "units": "m s^-2"}),
        "command": (("case", "time"), cmd, {"long_name": "command u[k] = Σ G_p z[k-p] "
                                            "(f_c = κ u, κ the actuator's N per unit)",
                                            "units": "1"}),
        "control_force": (("case", "time"), force, {"long_name": "actuator force f_c",
                                                    "units": "N"}),
        "measurement": (("case", "time", "sensor"), meas,
                        {"long_name": "measured outputs z (with noise); each sensor's unit: "
                         "sensor_units", **common_units(sensor_units(problem, sensors))}),
        "floor_displacement": (("case", "time", "floor"), disp,
                               {"long_name": "floor displacement relative to the ground",
                                "units": "m"}),
        "floor_acceleration": (("case", "time", "floor"), acc,
                               {"long_name": "absolute floor acceleration",
                                "units": "m s^-2"}),
        "diverged": (("case",), diverged, {"long_name": "1 where the run diverged",
                                           "units": "1"}),
    }
    if gm.others is not None:
        data["ground_acceleration_direction"] = (
            ("time", "direction"), gm.all_directions[:K],
            {"long_name": f"ground acceleration of each shaking direction ({gm.name})",
             "units": "m s^-2"})
    if len(acts) > 1:
        data["actuator_command"] = (("case", "time", "actuator"), cmds,
                                    {"long_name": "each actuator's command u[k] = Σ G_p z[k-p]"
                                     " (`command` is the first's)", "units": "1"})
    for q in problem.quantities:
        data[q.name] = (("case", "time"), qty[q.name],
                        {"long_name": QUANTITY_KINDS[q.kind].describe(q),
                         "units": udunits(QUANTITY_KINDS[q.kind].unit),
                         "threshold": q.threshold})
    return data


def _system_columns(problem: Problem, r: SystemRun, plan: SystemPlan, noise: dict, ci: int,
                    arrays) -> None:
    """A system run's floors, measurements, command and force into the record's arrays."""
    disp, acc, meas, cmd, cmds, force = arrays
    m = r.steps_done
    for i, e in enumerate(plan.floors[:disp.shape[2]]):
        disp[ci, :m, i] = r.values[e]
    for i, e in enumerate(plan.floor_accelerations[:acc.shape[2]]):
        acc[ci, :m, i] = r.values[e]
    for j, s in enumerate(problem.sensors):     # what the loop measured where it did
        if s.name in r.sensor_values:
            meas[ci, :m, j] = r.sensor_values[s.name] + noise[s.name][:m]
        elif s.name in plan.sensors:             # (a reading not recorded stays NaN)
            meas[ci, :m, j] = r.values[plan.sensors[s.name]] + noise[s.name][:m]
    if not plan.commanded:                       # no actuator: no command
        return
    if r.command.ndim == 2:                      # several actuators: each command
        cmds[ci, :m] = r.command
        cmd[ci, :m] = r.command[:, 0]
    else:
        cmd[ci, :m] = r.command
    if plan.control_force:
        force[ci, :m] = r.values[plan.control_force]


def hysteresis_records(disp: np.ndarray, restoring: np.ndarray, energy: np.ndarray,
                       dy: np.ndarray, tail: int, dt: float) -> dict:
    """What a yielding building's record adds, per case and storey: the restoring force and
    the dissipated hysteretic energy over time, the ductility demand (peak |drift| / δ_y),
    the residual drift, the drift at the record's end and the energy dissipated in all.

    The arrays run ``tail`` steps past the record, in free vibration. The residual drift
    (the permanent set) is the mean drift over the tail's last :data:`TAIL_MEAN` s, when
    the motion has decayed; the drift at the record's last sample, while the building
    still sways, is ``end_drift``. A case that diverged before the tail's end has no
    residual drift (NaN)."""
    drift = np.diff(np.concatenate([np.zeros_like(disp[..., :1]), disp], axis=-1), axis=-1)
    K = disp.shape[1] - tail                               # the record's rows
    done = np.minimum(np.maximum(np.sum(np.isfinite(disp[:, :K, 0]), axis=1) - 1, 0),
                      K - 1)                               # the record's last step run

    def last(x):
        return x[np.arange(len(x)), done]

    if tail:
        n_mean = max(1, min(tail, int(round(TAIL_MEAN / dt))))
        end = drift[:, disp.shape[1] - n_mean:]
        residual = np.where(np.isfinite(end).all(axis=1), np.mean(end, axis=1), np.nan)
        how = (f"permanent set: mean drift over the last {n_mean * dt:g} s of "
               f"{tail * dt:g} s of free vibration after the record")
    else:
        residual, how = last(drift), "drift at the record's end (no free-vibration tail)"
    cts, cs = ("case", "time", "storey"), ("case", "storey")
    return {
        "restoring_force": (cts, restoring[:, :K], {"long_name": "storey restoring force "
                                                    "(without the viscous part)",
                                                    "units": "N"}),
        "hysteretic_energy": (cts, energy[:, :K], {"long_name": "hysteretic energy "
                                                   "dissipated in the storey", "units": "J"}),
        "ductility": (cs, np.nanmax(np.abs(drift[:, :K]), axis=1) / dy,
                      {"long_name": "ductility demand: peak |drift| / yield drift"}),
        "residual_drift": (cs, residual, {"long_name": how, "units": "m",
                                          "free_vibration_tail_s": tail * dt}),
        "end_drift": (cs, last(drift), {"long_name": "drift at the record's last sample",
                                        "units": "m"}),
        "dissipated_energy": (cs, last(energy), {"long_name": "hysteretic energy dissipated "
                                                 "over the record", "units": "J"}),
        "yield_drift": (("storey",), dy, {"long_name": "yield drift δ_y", "units": "m"}),
    }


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
