"""The design record: a :class:`~rbrc_cosim.design.optimiser.Design` as an xarray dataset
(gains G_p with dims lag, input, sensor; P(F|Θ), the design point, the optimiser's
history), and back into a :class:`~rbrc_cosim.design.controller.Controller`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.design.controller import Controller
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.records import open_dataset, provenance
from rbrc_cosim.model.problem import VARIANTS, Problem
from rbrc_cosim.reliability.discrete import Layout


def design_dataset(d) -> xr.Dataset:
    """The design record of ``d`` (a Design)."""
    layout = d.layout
    G = layout.gain_matrices(d.gains)
    free = layout.gain_matrices(np.ones(layout.n_free)).astype(np.int8)
    dp = d.robust.design_point
    names = d.problem.uncertain
    hist = d.history
    return xr.Dataset(
        {
            "gains": (("lag", "input", "sensor"), G,
                      {"long_name": "feedback gains G_p of eq. (12)",
                       "units": "command per sensor unit"}),
            "free": (("lag", "input", "sensor"), free,
                     {"long_name": "1 where the gain is a design variable, 0 where fixed at zero"}),
            "pf_robust": ((), d.robust.pf, {"long_name": "robust failure probability P(F|Θ)",
                                            "method": d.robust.method,
                                            "cov": np.nan if d.robust.cov is None else d.robust.cov,
                                            "draws": 0 if d.robust.n is None else d.robust.n}),
            "design_point": (("parameter",), dp.theta if dp is not None else np.zeros(len(names)),
                             {"long_name": "design point θ* of eq. (28)"}),
            "design_point_u": (("parameter",), dp.u if dp is not None else np.zeros(len(names)),
                               {"long_name": "design point in standard normal coordinates"}),
            "pf_design_point": ((), float(np.exp(dp.log_pf)) if dp is not None else np.nan,
                                {"long_name": "P(F|θ*)"}),
            "hessian": (("parameter", "parameter_2"), dp.L if dp is not None
                        else np.zeros((len(names), len(names))),
                        {"long_name": "L(θ*) = -∇²l in standard coordinates"}),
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
        coords={"lag": np.arange(layout.n_p + 1), "input": ["u"],
                "design_parameter": list(d.design_values),
                "sensor": list(layout.sensors), "parameter": names,
                "parameter_2": names, "gain": layout.labels(),
                "iteration": np.arange(len(hist))},
        attrs=provenance(kind="design", problem=d.problem.name, controller=d.controller.name,
                         seconds=float(d.seconds), starts=int(d.starts), over=d.over,
                         noise_std={s.name: s.noise_std for s in d.problem.sensors}),
    )


def design_values(ds: xr.Dataset) -> dict[str, float]:
    """The design parameters a design record chose (empty if none)."""
    if "design_value" not in ds:
        return {}
    return dict(zip(ds["design_parameter"].values.tolist(), ds["design_value"].values.tolist()))


def recorded_gains(ds: xr.Dataset) -> tuple[str, str, np.ndarray]:
    """(problem, controller, free gains lag-major) from a design record."""
    if ds.attrs.get("kind") != "design":
        kind = ds.attrs.get("kind")
        raise ProblemError("not a design record" + (f" (a {kind} record)" if kind else ""))
    for k in ("gains", "free"):
        if k not in ds:
            raise ProblemError(f"the design record has no variable `{k}`")
    G = ds["gains"].values
    free = ds["free"].values.astype(bool)
    lags = [p for p in range(G.shape[0]) if free[p].any()]
    gains = np.concatenate([G[p, 0, :] for p in lags]) if lags else np.zeros(0)
    return ds.attrs["problem"], ds.attrs["controller"], gains


def read_controller(path: str | Path, problem: Problem, name: str | None = None) -> Controller:
    """The controller a design record at ``path`` holds, checked against ``problem`` (and
    against ``name``, the configuration the caller expects, if given)."""
    ds = open_dataset(path)
    pname, cname, gains = recorded_gains(ds)
    if name is not None and cname != name:
        raise ProblemError(f"the design record '{path}' holds controller '{cname}', not "
                           f"'{name}'")
    # a built-in variant (four-storey-hysteretic) has its base's design model: the
    # base's designs apply to it
    base = VARIANTS[problem.name][0] if problem.name in VARIANTS else None
    if pname not in (problem.name, base):
        raise ProblemError(f"the design record '{path}' is for problem '{pname}', not "
                           f"'{problem.name}'")
    return Controller(cname, Layout.of(problem, cname), gains, design_values(ds), "record",
                      f"design {path}")
