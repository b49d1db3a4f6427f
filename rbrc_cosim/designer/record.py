"""The design record: a :class:`~rbrc_cosim.designer.optimiser.Design` as an xarray dataset
(gains G_p with dims lag, input, sensor; P(F|Θ), the design point, the optimiser's
history), and back into a :class:`~rbrc_cosim.designer.controller.Controller`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.records import open_dataset, per_unit, provenance
from rbrc_cosim.model.kinds import sensor_units
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.loading import VARIANTS
from rbrc_cosim.reliability.discrete import Layout


def _robust_variables(problem: Problem, robust) -> dict:
    """P(F|Θ) and the design point of eq. (28), as a design record holds them."""
    dp = robust.design_point
    n = len(problem.uncertain)
    return {
        "pf_robust": ((), robust.pf, {"long_name": "robust failure probability P(F|Θ)",
                                      "method": robust.method,
                                      "cov": np.nan if robust.cov is None else robust.cov,
                                      "draws": 0 if robust.n is None else robust.n}),
        "design_point": (("parameter",), dp.theta if dp is not None else np.zeros(n),
                         {"long_name": "design point θ* of eq. (28)"}),
        "design_point_u": (("parameter",), dp.u if dp is not None else np.zeros(n),
                           {"long_name": "design point in standard normal coordinates"}),
        "pf_design_point": ((), float(np.exp(dp.log_pf)) if dp is not None else np.nan,
                            {"long_name": "P(F|θ*)"}),
        "hessian": (("parameter", "parameter_b"), dp.L if dp is not None
                    else np.zeros((n, n)),
                    {"long_name": "L(θ*) = -∇²l in standard coordinates"}),
    }


def _check_variables(d) -> dict:
    """The sampling check of the final gains (designer/sampling_check.py), if made."""
    c = getattr(d, "check", None)
    if c is None:
        return {}
    return {"pf_sampled": ((), c.pf, {
        "long_name": "P(F|Θ) of the final gains by plain Monte Carlo over fresh draws "
                     "(eq. 25), unstable loops counted as failures",
        "units": "1", "standard_error": c.se, "draws": c.n, "unstable_draws": c.unstable,
        "over": c.over, "agrees": int(c.agrees)})}


def gain_units(problem: Problem, sensors) -> dict:
    """A gain's unit, command (1) per unit of its sensor's reading, where the sensors
    share one (else none: see ``sensor_units``)."""
    units = {per_unit(u) for u in sensor_units(problem, sensors)}
    return {"units": units.pop()} if len(units) == 1 and None not in units else {}


def design_dataset(d) -> xr.Dataset:
    """The design record of ``d`` (a Design, or an LQG/H2 ClassicalDesign)."""
    layout = d.controller.layout
    if layout.dynamic:
        return state_space_dataset(d)
    G = layout.gain_matrices(d.gains)
    free = layout.gain_matrices(np.ones(layout.n_free)).astype(np.int8)
    names = d.problem.uncertain
    hist = d.history
    return xr.Dataset(
        {
            "gains": (("lag", "input", "sensor"), G,
                      {"long_name": "feedback gains G_p of eq. (12): command per unit of the "
                       "sensor's reading", **gain_units(d.problem, layout.sensors)}),
            "free": (("lag", "input", "sensor"), free,
                     {"long_name": "1 where the gain is a design variable, 0 where fixed at zero",
                      "units": "1"}),
            **_robust_variables(d.problem, d.robust),
            **_check_variables(d),
            "design_value": (("design_parameter",), np.array(list(d.design_values.values()),
                                                             dtype=float),
                             {"long_name": "design parameters chosen with the gains"}),
            "history_log_pf": (("iteration",), np.array([h.log_pf for h in hist]),
                               {"long_name": "ln P(F|Θ) at each objective evaluation"}),
            "history_start": (("iteration",), np.array([h.start for h in hist], dtype=np.int32),
                              {"long_name": "index of the optimiser start"}),
            "history_gains": (("iteration", "gain"),
                              np.array([h.gains for h in hist]).reshape(len(hist), layout.n_free),
                              {"long_name": "free gains at each objective evaluation"}),
        },
        coords={"lag": np.arange(layout.n_p + 1), "input": _inputs(layout),
                "design_parameter": np.array(list(d.design_values), dtype=str),
                "sensor": list(layout.sensors), "parameter": names,
                "parameter_b": names, "gain": layout.labels(),
                "iteration": np.arange(len(hist))},
        attrs=provenance(kind="design", problem=d.problem.name, controller=d.controller.name,
                         seconds=float(d.seconds), starts=int(d.starts), over=d.over,
                         criterion=getattr(d, "criterion", "rice"), dt=float(d.problem.dt),
                         noise_std={s.name: s.noise_std for s in d.problem.sensors}),
    )


def _inputs(law) -> list[str]:
    """The rows of u: "u" for one actuator, else the actuators' names."""
    return ["u"] if law.n_u == 1 else list(law.outputs)


def state_space_dataset(d) -> xr.Dataset:
    """The design record of a state-space controller (an LQG or H2 design, or a
    configuration's given matrices): A_c, B_c, C_c, D_c, P(F|Θ) and how it was made."""
    law = d.controller.layout
    m = law.matrices
    names = d.problem.uncertain
    weights = getattr(d, "weights", None)
    extra = {}
    if weights is not None:
        extra["weight"] = (("quantity",), np.array(weights.quantity),
                           {"long_name": "LQR weight w_i on (q_i/β_i)²"})
    return xr.Dataset(
        {"A_c": (("state", "state_2"), m.A, {"long_name": "controller state matrix (discrete)"}),
         "B_c": (("state", "sensor"), m.B, {"long_name": "controller input matrix"}),
         "C_c": (("input", "state"), law.output_rows() @ m.C,
                 {"long_name": "controller output matrix"}),
         "D_c": (("input", "sensor"), law.output_rows() @ m.D,
                 {"long_name": "controller feedthrough"}),
         **_robust_variables(d.problem, d.robust), **extra},
        coords={"state": np.arange(m.order), "state_2": np.arange(m.order),
                "input": _inputs(law),
                "sensor": list(d.controller.sensors), "parameter": names,
                "parameter_b": names, "quantity": [q.name for q in d.problem.quantities]},
        attrs=provenance(kind="design", law="state-space", problem=d.problem.name,
                         controller=d.controller.name, method=getattr(d, "method", "given"),
                         dt=float(d.problem.dt),
                         tuned=int(getattr(d, "tuned", False)),
                         command_weight=float(weights.command) if weights else np.nan,
                         seconds=float(d.seconds), over="prior",
                         noise_std={s.name: s.noise_std for s in d.problem.sensors}),
    )


def _recorded_state_space(ds: xr.Dataset, problem: Problem):
    from rbrc_cosim.model.state_space import ControllerMatrices
    from rbrc_cosim.reliability.dynamic import StateSpaceLaw
    for k in ("A_c", "B_c", "C_c", "D_c"):
        if k not in ds:
            raise ProblemError(f"the state-space design record has no variable `{k}`")
    sensors = [str(s) for s in ds["sensor"].values]
    known = {s.name for s in problem.sensors}
    missing = [s for s in sensors if s not in known]
    if missing:
        raise ProblemError(f"the design record's controller reads {missing}, which the "
                           "problem does not define")
    mats = [np.ascontiguousarray(ds[k].values, dtype=float) for k in ("A_c", "B_c", "C_c",
                                                                      "D_c")]
    n, no = mats[0].shape[0], len(sensors)
    outputs = tuple(problem.actuator_names)
    nu = len(outputs)
    if (mats[0].shape != (n, n) or mats[1].shape != (n, no) or mats[2].shape != (nu, n)
            or mats[3].shape != (nu, no) or not all(np.isfinite(X).all() for X in mats)):
        raise ProblemError("the design record's controller matrices have inconsistent "
                           f"shapes (for {nu} actuator(s) and {no} sensor(s)) or non-finite "
                           "entries")
    for X in mats:
        X.setflags(write=False)
    return StateSpaceLaw(tuple(sensors), ControllerMatrices(*mats), outputs, outputs)


def design_values(ds: xr.Dataset) -> dict[str, float]:
    """The design parameters a design record chose (empty if none)."""
    if "design_value" not in ds:
        return {}
    return dict(zip(ds["design_parameter"].values.tolist(), ds["design_value"].values.tolist()))


def recorded_gains(ds: xr.Dataset) -> tuple[str, str, np.ndarray]:
    """(problem, controller, G_p as (lags, actuators, sensors)) from a design record."""
    if ds.attrs.get("kind") != "design":
        kind = ds.attrs.get("kind")
        raise ProblemError("not a design record" + (f" (a {kind} record)" if kind else ""))
    for k in ("gains", "free"):
        if k not in ds:
            raise ProblemError(f"the design record has no variable `{k}`")
    return ds.attrs["problem"], ds.attrs["controller"], ds["gains"].values


def recorded_criterion(path: str | Path) -> str:
    """The first-passage criterion a design record's gains were optimised for: "rice"
    (eq. 24; also every record written before the choice existed) or "vanmarcke"."""
    return str(open_dataset(path).attrs.get("criterion", "rice"))


def read_controller(path: str | Path, problem: Problem, name: str | None = None) -> Controller:
    """The controller a design record at ``path`` holds, checked against ``problem`` (and
    against ``name``, the configuration the caller expects, if given).

    Parameters
    ----------
    path : path
        A design record (``rbrc design --out``).
    problem : Problem
    name : str, optional

    Returns
    -------
    Controller
        Its gains and design values (or a state-space controller's matrices).

    Raises
    ------
    ProblemError
        Not a design record, a record for another problem or configuration, or gains
        whose layout no longer fits the configuration.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> c = r.read_controller("c3.nc", p)                               # doctest: +SKIP
    """
    ds = open_dataset(path)
    if ds.attrs.get("kind") == "design" and ds.attrs.get("law") == "state-space":
        pname, cname = ds.attrs["problem"], ds.attrs["controller"]
        _check_record(path, problem, pname, cname, name)
        return Controller(cname, _recorded_state_space(ds, problem), np.zeros(0), {},
                          "record", f"{ds.attrs.get('method', '')} design {path}".strip())
    pname, cname, G = recorded_gains(ds)
    _check_record(path, problem, pname, cname, name)
    layout = Layout.of(problem, cname)
    free = ds["free"].values.astype(bool)
    want = layout.gain_matrices(np.ones(layout.n_free)).astype(bool)
    if free.shape != want.shape or not np.array_equal(free, want):
        raise ProblemError(f"the design record '{path}' has free gains of shape "
                           f"{free.shape} (lags × actuators × sensors) that are not those of "
                           f"controller '{cname}' in the problem ({want.shape}): was the "
                           "controller's configuration changed?")
    gains = np.array([G[p, u, i] for p in layout.lags for u, i in layout.free_entries()])
    return Controller(cname, layout, gains, design_values(ds), "record", f"design {path}")


def _check_record(path, problem: Problem, pname: str, cname: str, name: str | None) -> None:
    if name is not None and cname != name:
        raise ProblemError(f"the design record '{path}' holds controller '{cname}', not "
                           f"'{name}'")
    # a built-in variant (four-storey-hysteretic) has its base's design model: the
    # base's designs apply to it
    base = VARIANTS[problem.name][0] if problem.name in VARIANTS else None
    if pname not in (problem.name, base):
        raise ProblemError(f"the design record '{path}' is for problem '{pname}', not "
                           f"'{problem.name}'")
