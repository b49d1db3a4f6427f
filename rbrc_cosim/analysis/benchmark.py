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

J1–J5 are ratios of sample RMS values over a finite record, so they carry sampling error:
the uncontrolled frame is damped 0.33 %, its response's envelope stays correlated for
1/(ζω) ≈ 8 s, and 300 s hold only some 40 independent stretches of it (about 8 % on its
RMS). :func:`jackknife_se` gives each ratio's standard error by the delete-one-segment
jackknife over :data:`SEGMENTS` contiguous stretches of the record.

:func:`stationary_criteria` is an independent route to J1–J5: the stationary covariances
(eq. 20) of the *design* model, controlled and uncontrolled, in place of 300 s records of
the evaluation model. The two differ by the evaluation model's extra dynamics (sensors,
anti-aliasing, delay, converters) and by the records' sampling error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from rbrc_cosim.analysis.loop_stability import LoopStability, command_at_limit, loop_stability
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.model.problem import Problem, Quantity, Sensor
from rbrc_cosim.progress import Progress
from rbrc_cosim.reliability.discrete import Layout, close_loop, zoh
from rbrc_cosim.reliability.response import lyapunov, moments


@dataclass(frozen=True)
class Measured:
    """The problem's quantities the criteria read, found by their kinds."""

    drifts: tuple[str, ...]       # one per storey, in storey order
    stroke: str
    actuator_acceleration: str

    @classmethod
    def of(cls, problem: Problem) -> "Measured":
        n = problem.structure.storeys
        by_kind: dict = {}
        for q in problem.quantities:
            by_kind.setdefault((q.kind, q.storey if q.kind == "drift" else None), q.name)
        need = [("drift", i) for i in range(1, n + 1)] + [("stroke", None),
                                                           ("actuator-acceleration", None)]
        missing = [f"{k}{f' {i}' if i else ''}" for k, i in need if (k, i) not in by_kind]
        if missing:
            raise ProblemError(f"the benchmark needs quantities of the kinds {missing}")
        return cls(tuple(by_kind[("drift", i)] for i in range(1, n + 1)),
                   by_kind[("stroke", None)], by_kind[("actuator-acceleration", None)])


def _responses(ds: xr.Dataset, case: str, n: int, dt: float,
               measured: Measured) -> dict[str, np.ndarray]:
    c = ds.sel(case=case)
    drifts = [c[name].values for name in measured.drifts]
    acc = c["floor_acceleration"].values.T                     # (floor, time)
    x_top = c["floor_displacement"].sel(floor=n).values
    out = {"drift": np.array(drifts), "acc": acc, "x_top": x_top,
           "v_top": np.gradient(x_top, dt), "a_top": acc[-1]}
    if case != "uncontrolled":
        stroke = c[measured.stroke].values
        out["stroke"] = stroke
        out["stroke_velocity"] = np.gradient(stroke, dt)
        out["actuator_acc"] = c[measured.actuator_acceleration].values
    return out


def _ratios(con: dict, unc: dict, stat) -> list[float]:
    return [float(stat(con["drift"]).max() / stat(unc["drift"]).max()),
            float(stat(con["acc"]).max() / stat(unc["acc"]).max()),
            float(stat(con["stroke"]) / stat(unc["x_top"])),
            float(stat(con["stroke_velocity"]) / stat(unc["v_top"])),
            float(stat(con["actuator_acc"]) / stat(unc["a_top"]))]


SEGMENTS = 10   # contiguous stretches of the stochastic record for the jackknife


def jackknife_se(con: dict, unc: dict, segments: int = SEGMENTS) -> list[float]:
    """Standard errors of J1–J5 by the delete-one-segment jackknife: the record (last
    axis) is cut into ``segments`` contiguous stretches, the ratios recomputed without each
    in turn (J_(k)), and s.e. = √((K-1)/K Σ_k (J_(k) - mean)²). Stretches much longer than
    the responses' correlation time are nearly independent, as the jackknife assumes."""
    n = con["drift"].shape[-1]
    label = np.minimum(np.arange(n) * segments // n, segments - 1)
    J = np.array([_ratios(con, unc, lambda x, keep=label != k: rms(np.asarray(x)[..., keep]))
                  for k in range(segments)])
    return np.sqrt((segments - 1) / segments * ((J - J.mean(0)) ** 2).sum(0)).tolist()


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.nanmean(np.asarray(x) ** 2, axis=-1))


def peak(x: np.ndarray) -> np.ndarray:
    return np.nanmax(np.abs(np.asarray(x)), axis=-1)


def criteria(problem: Problem, controller: Controller, *, seed: int = 0,
             duration: float | None = None, progress: Progress | None = None) -> dict:
    """J1–J10 of ``controller`` on the evaluation model, and the standard
    errors of J1–J5 (``standard_errors``). ``progress`` is called after each of the six
    case runs (uncontrolled and controlled; stochastic, El Centro, Hachinohe).

    ``stable``: no run diverged *and* the evaluation model's linear loop, delay included,
    has spectral radius below 1 (:func:`~rbrc_cosim.delayed_loop.loop_stability`; given as
    ``spectral_radius`` and ``unstable_frequency``). The command limit keeps an unstable
    loop bounded, cycling at the limit, so not diverging alone does not show stability;
    ``command_at_limit`` is the fraction of the stochastic run's steps spent there."""
    b = problem.benchmark
    if b is None:
        raise ProblemError(f"problem '{problem.name}' has no [benchmark] section")
    measured = Measured.of(problem)
    n, dt = problem.structure.storeys, problem.dt
    T = b.stochastic_duration if duration is None else duration
    cases = ("uncontrolled", "controlled")
    runs = {"stochastic": simulate(problem, controller, "kanai-tajimi", duration=T,
                                   structure="nominal", seed=seed, cases=cases,
                                   sensors=set(), progress=progress)}
    for rec in ("elcentro", "hachinohe"):
        runs[rec] = simulate(problem, controller, rec, structure="nominal", seed=seed,
                             amplitude=b.record_amplitude, time_scale=b.record_time_scale,
                             cases=cases, sensors=set(), progress=progress)
    diverged = {k: bool(int(ds["diverged"].sel(case="controlled"))) for k, ds in runs.items()}
    res = {k: (_responses(ds, "controlled", n, dt, measured),
               _responses(ds, "uncontrolled", n, dt, measured))
           for k, ds in runs.items()}
    J = _ratios(*res["stochastic"], rms)
    se = jackknife_se(*res["stochastic"])
    quake = [_ratios(*res[r], peak) for r in ("elcentro", "hachinohe")]
    J += [max(a, b_) for a, b_ in zip(*quake)]
    loop = loop_stability(problem, controller)
    at_limit = command_at_limit(problem, runs["stochastic"])
    out = {f"J{i + 1}": J[i] for i in range(10)}
    out.update({"standard_errors": {f"J{i + 1}": se[i] for i in range(5)},
                "stable": loop.stable and not any(diverged.values()), "diverged": diverged,
                "spectral_radius": loop.spectral_radius,
                "unstable_frequency": None if loop.stable else loop.frequency,
                "command_at_limit": at_limit,
                "stochastic_duration": T, "records": {
                    r: dict(zip([f"J{i}" for i in range(6, 11)], q))
                    for r, q in zip(("elcentro", "hachinohe"), quake)}})
    return out


def stationary_criteria(problem: Problem, controller: Controller) -> dict:
    """J1–J5 from the stationary response of the design model at the nominal parameters:
    σ of the drifts, floor accelerations, stroke, stroke velocity and AMD acceleration of
    the closed loop (eqs. 15-21), over σ of the uncontrolled frame's drifts, floor
    accelerations and top-floor displacement, velocity and acceleration."""
    n = problem.structure.storeys
    acc = [Quantity(name=f"_a_{i}", kind="floor-acceleration", storey=i, threshold=1.0)
           for i in range(1, n + 1)]
    top = [Sensor(name=f"_{k}_top", kind=kind, floor=n, noise_std=0.0)
           for k, kind in (("x", "displacement"), ("v", "velocity"))]
    p = problem.model_copy(update={"quantities": list(problem.quantities) + acc,
                                   "sensors": list(problem.sensors) + top})
    values = parameter_values(p)
    measured = Measured.of(problem)
    drifts = list(measured.drifts)
    accs = [q.name for q in acc]

    def sigma(with_amd, layout, g, names):
        plant = build_plant(p, values, with_amd)
        cl = close_loop(p, plant, zoh(plant, p.dt), layout, g, names)
        m = moments(lyapunov(cl.Phi, cl.Q), cl)
        return dict(zip(names, np.sqrt(m.var))), dict(zip(names, np.sqrt(m.var_rate)))

    con, con_rate = sigma(True, controller.layout, controller.gains,
                          drifts + accs + [measured.stroke, measured.actuator_acceleration])
    unc, _ = sigma(False, Layout.none(), np.zeros(0), drifts + accs + ["_x_top", "_v_top"])
    J = [max(con[d] for d in drifts) / max(unc[d] for d in drifts),
         max(con[a] for a in accs) / max(unc[a] for a in accs),
         con[measured.stroke] / unc["_x_top"], con_rate[measured.stroke] / unc["_v_top"],
         con[measured.actuator_acceleration] / unc[accs[-1]]]
    return {f"J{i + 1}": float(J[i]) for i in range(5)}


@dataclass
class BenchmarkResult:
    """J1–J10 by co-simulation (:func:`criteria`), J1–J5 of the design model
    (:func:`stationary_criteria`), and the paper's Table V where the problem has it."""

    problem: str
    controller: Controller
    criteria: dict
    stationary: dict
    paper: list[float] | None
    delay: float = 0.0              # the computational delay the loop was judged with (Δt)

    @property
    def loop(self) -> LoopStability:
        c = self.criteria
        return LoopStability(c["spectral_radius"], c["unstable_frequency"] or 0.0, self.delay)

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc benchmark``."""
        return self.criteria | {"stationary": self.stationary, "problem": self.problem,
                                "controller": self.controller.name,
                                "gains": self.controller.gains.tolist()}


def benchmark(problem: Problem, controller: Controller, *, seed: int = 0,
              duration: float | None = None, progress: Progress | None = None
              ) -> BenchmarkResult:
    """The benchmark criteria of ``controller``: co-simulated, stationary, and the paper's
    (its design values applied to the problem first).

    Parameters
    ----------
    problem : Problem
        A problem with a ``[benchmark]`` section (``amd-benchmark``).
    controller : Controller
    seed : int
    duration : float, optional
        Seconds of the stochastic record of J1–J5.

    Returns
    -------
    BenchmarkResult
        J1–J10 co-simulated, J1–J5 stationary, and the paper's where it gives them.

    Raises
    ------
    ProblemError
        A problem without a ``[benchmark]`` section, or without the drift and
        acceleration quantities J1–J10 need.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("amd-benchmark")
    >>> b = r.benchmark(p, r.Controller.of(p, "C2"))                   # doctest: +SKIP
    """
    problem = controller.applied_to(problem)
    if duration is not None and not duration >= problem.dt:
        raise ParameterError("duration", f"the stochastic record's duration must be at least "
                             f"one step (Δt = {problem.dt:g} s), got {duration}")
    J = criteria(problem, controller, seed=seed, duration=duration, progress=progress)
    paper = (problem.paper.get("J") or {}).get(controller.name)
    return BenchmarkResult(problem.name, controller, J, stationary_criteria(problem, controller),
                           paper, problem.cosim.delay)
