"""Fragility curves by co-simulation (``rbrc fragility``): for each ground-motion intensity
(PGA in g), the probability that each performance quantity crosses its threshold, over θ
drawn from the prior (or a posterior) and ground motions scaled to that PGA: recorded ones,
and with ``stochastic`` N artificial ones (Kanai–Tajimi samples under a Shinozuka–Sato
envelope, :func:`~rbrc_cosim.cosim.excitation.enveloped_kanai_tajimi`, each seeded by
(seed, m) alone and lasting T or ``duration``).

Cell (intensity i, record r, draw j) co-simulates the structure with θ_j as its actual
parameters under record r scaled so that its peak held value is a_i·g: the uncontrolled
and passive cases once, and the controlled case for every design given. A quantity fails
when its peak |q| reaches its threshold b_q (a diverged run fails every quantity); the
structure fails when any quantity does. The same θ draws serve every intensity (common
random numbers: smooth curves), and cell (i, r, j) is seeded by (seed, i, r, j) alone, so
the result is the same for any number of Dask workers.

The lognormal fragility P(F | a) = Φ(ln(a / a_m) / β) is fitted to the structure's
failures by maximum likelihood on the binary outcomes (the method of Shinozuka, Feng, Lee
& Naganuma 2000), with the covariance of (ln a_m, ln β) from the inverse of the observed
information, and a 95 % band on the curve by the delta method.
"""

from __future__ import annotations

from pathlib import Path

from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy import optimize, special, stats

from rbrc_cosim.reliability.failure import exceeds, peak_ratio
from rbrc_cosim.cost import check_work
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.io.records import provenance
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.uncertainty import Draws, Posterior, Prior, theta_of
from rbrc_cosim.model.units import G
from rbrc_cosim.progress import Progress

BASE_CURVES = ("uncontrolled", "passive")


MAX_INTENSITIES = 1000


def parse_intensities(text: str) -> np.ndarray:
    """``start:stop:count`` (evenly spaced, both ends) or a comma-separated list, in g;
    at most :data:`MAX_INTENSITIES` of them."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            start, stop, count = float(a), float(b), int(n)
        else:
            values = [float(x) for x in text.split(",") if x.strip()]
            count = len(values)
    except ValueError:
        raise ParameterError("intensity", f"give start:stop:count or a comma-separated "
                             f"list of PGAs in g, got '{text}'") from None
    if count > MAX_INTENSITIES:
        raise ParameterError("intensity", f"{count} PGAs; at most {MAX_INTENSITIES} make a "
                             "curve (its fit needs tens)")
    out = np.linspace(start, stop, max(count, 0)) if ":" in text else np.array(values)
    if out.size < 2 or not np.all(np.isfinite(out) & (out > 0)):
        raise ParameterError("intensity", f"need at least two PGAs, all > 0 g, got '{text}'")
    return np.sort(out)


@dataclass(frozen=True)
class FragilitySpec:
    """Everything a worker needs (picklable)."""

    problem: Problem
    designs: tuple[Controller, ...]
    labels: tuple[str, ...]
    records: tuple[str, ...]
    pga: tuple[float, ...]         # each record's peak held value (m/s²), unscaled
    intensities: np.ndarray        # g
    draws: np.ndarray              # θ (draw, parameter)
    duration: float | None
    seed: int
    motions: tuple = ()            # per record: its artificial sample (GroundMotion) or None

    @property
    def curves(self) -> tuple[str, ...]:
        return BASE_CURVES + self.labels


def _cell_seed(seed: int, *index: int) -> int:
    return int(np.random.SeedSequence([seed, *index]).generate_state(1)[0])


def run_cell(spec: FragilitySpec, i: int, r: int, j: int) -> np.ndarray:
    """Peak |q| / b_q (curve, quantity) of cell (i, r, j); inf where a run diverged."""
    from rbrc_cosim.analysis.calibration import with_actual
    from rbrc_cosim.cosim.run import simulate
    problem = with_actual(spec.problem, spec.draws[j])
    amplitude = spec.intensities[i] * G / spec.pga[r]
    b = np.array([q.threshold for q in problem.quantities])
    out = np.empty((len(spec.curves), len(b)))
    seed = _cell_seed(spec.seed, i, r, j)
    for k, ctl in enumerate(spec.designs):
        cases = (*BASE_CURVES, "controlled") if k == 0 else ("controlled",)
        motion = spec.motions[r] if spec.motions and spec.motions[r] is not None \
            else spec.records[r]
        ds = simulate(ctl.applied_to(problem), ctl, motion, structure="actual",
                      amplitude=amplitude, duration=spec.duration, seed=seed, cases=cases)
        for case in cases:
            row = spec.curves.index(case) if case != "controlled" else len(BASE_CURVES) + k
            for n, q in enumerate(problem.quantities):
                x = ds[q.name].sel(case=case).values
                # all NaN: not a quantity of this case (a stroke without an AMD)
                out[row, n] = peak_ratio(x, b[n]) if np.isfinite(x).any() else np.nan
    return out


def run_cells(spec: FragilitySpec, cells: list[tuple[int, int, int]]) -> list:
    return [(c, run_cell(spec, *c)) for c in cells]


def fit_lognormal(a: np.ndarray, failed: np.ndarray) -> dict:
    """Maximum-likelihood lognormal fragility of binary outcomes ``failed`` at intensities
    ``a``: median a_m, dispersion β, their standard errors (of ln a_m, ln β) and the
    covariance; None entries where every outcome is the same (no curve to fit)."""
    a, y = np.asarray(a, float), np.asarray(failed, float)
    none = {"median": None, "beta": None, "cov": None, "se_ln_median": None,
            "se_ln_beta": None, "why": ""}
    if y.min() == y.max():
        return none | {"why": "every run " + ("failed" if y[0] else "survived")}
    if a[y == 0].max() < a[y == 1].min():
        return none | {"why": f"the failures are separated by PGA (every run from "
                       f"{a[y == 1].min():g} g up failed, none below): the curve's spread "
                       "is unresolved; more draws, records or PGAs between are needed"}
    x = np.log(a)

    def nll(p):
        z = (x - p[0]) / np.exp(p[1])
        return -np.sum(y * special.log_ndtr(z) + (1 - y) * special.log_ndtr(-z))

    start = np.array([np.average(x, weights=0.5 + y), np.log(0.5)])
    res = optimize.minimize(nll, start, method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    res = optimize.minimize(nll, res.x, method="BFGS", options={"gtol": 1e-9})
    h = np.array([1e-4, 1e-4])
    H = np.empty((2, 2))
    for m in range(2):
        for n in range(2):
            em, en = np.eye(2)[m] * h[m], np.eye(2)[n] * h[n]
            H[m, n] = (nll(res.x + em + en) - nll(res.x + em - en) - nll(res.x - em + en)
                       + nll(res.x - em - en)) / (4 * h[m] * h[n])
    try:
        cov = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.nan)
    if not np.all(np.isfinite(cov)) or np.any(np.diag(cov) <= 0):
        cov = np.full((2, 2), np.nan)
    return {"median": float(np.exp(res.x[0])), "beta": float(np.exp(res.x[1])),
            "cov": cov.tolist(), "se_ln_median": float(np.sqrt(cov[0, 0])),
            "se_ln_beta": float(np.sqrt(cov[1, 1])), "why": ""}


def curve_and_band(fit: dict, a: np.ndarray, level: float = 0.95):
    """The fitted curve at ``a`` and its ``level`` band (delta method on z)."""
    if fit["median"] is None:
        return (np.full(len(a), np.nan),) * 3
    mu, lb = np.log(fit["median"]), np.log(fit["beta"])
    beta = np.exp(lb)
    z = (np.log(a) - mu) / beta
    dz = np.stack([-np.ones_like(z) / beta, -z], 1)          # ∂z/∂(μ, ln β)
    cov = np.asarray(fit["cov"])
    sz = np.sqrt(np.einsum("ki,ij,kj->k", dz, cov, dz)) if np.all(np.isfinite(cov)) else 0 * z
    k = stats.norm.ppf(0.5 + level / 2)
    return special.ndtr(z), special.ndtr(z - k * sz), special.ndtr(z + k * sz)


def _check_study(problem: Problem, designs, records, samples: int, stochastic: int):
    """A study that can be run: an AMD, a design, known records, draws and motions."""
    from rbrc_cosim.cosim.excitation import EXCITATIONS
    if problem.amd is None:
        raise ParameterError("problem", "fragility compares controlled and passive cases: "
                             "the problem needs an [amd]")
    if not designs:
        raise ParameterError("design", "give at least one design (--design or -c)")
    recorded = [r for r in EXCITATIONS if r not in ("white", "kanai-tajimi")]
    for rec in records:
        if rec not in recorded and not rec.endswith(".csv"):
            raise ParameterError("records", f"unknown record '{rec}'; allowed: "
                                 f"{', '.join(recorded)}, or a CSV file")
    if samples < 1:
        raise ParameterError("samples", f"need at least one θ draw, got {samples}")
    if not 0 <= stochastic <= 10_000:
        raise ParameterError("stochastic", f"the number of artificial motions must be 0 to "
                             f"10 000, got {stochastic}")
    if not records and not stochastic:
        raise ParameterError("records", "give at least one record or --stochastic N")


def _dataset(spec: FragilitySpec, parts, samples: int, labels, motions) -> xr.Dataset:
    """The study's record: every cell's peak ratios, the failure fractions and the
    lognormal fits with their bands."""
    problem, intensities, records, draws = spec.problem, spec.intensities, spec.records, \
        spec.draws
    seed, duration, pga = spec.seed, spec.duration, spec.pga
    names = [q.name for q in problem.quantities]
    ratio = np.empty((len(spec.curves), len(intensities), len(records), samples, len(names)))
    for part in parts:
        for (i, r, j), value in part:
            ratio[:, i, r, j] = value
    failed = exceeds(ratio)
    any_failed = failed.any(axis=-1)                     # (curve, intensity, record, draw)
    fits = []
    a_cells = np.broadcast_to(spec.intensities[:, None, None],
                              any_failed.shape[1:]).ravel()
    for c in range(len(spec.curves)):
        fits.append(fit_lognormal(a_cells, any_failed[c].ravel()))
    grid = np.geomspace(spec.intensities[0], spec.intensities[-1], 60)
    bands = [curve_and_band(f, grid) for f in fits]
    dims5 = ("curve", "intensity", "record", "draw", "quantity")
    ds = xr.Dataset(
        {"peak_ratio": (dims5, ratio, {"long_name": "peak |q| / threshold (inf: diverged)"}),
         "p_quantity": (("curve", "intensity", "quantity"), failed.mean(axis=(2, 3)),
                        {"long_name": "fraction of runs where the quantity failed"}),
         "p_failure": (("curve", "intensity"), any_failed.mean(axis=(2, 3)),
                       {"long_name": "fraction of runs where any quantity failed"}),
         "theta": (("draw", "parameter"), draws),
         "record_pga": (("record",), np.array(pga), {"long_name": "the record's peak held "
                                                     "value before scaling", "units": "m s^-2"}),
         "median": (("curve",), [np.nan if f["median"] is None else f["median"]
                                 for f in fits], {"long_name": "lognormal median a_m", "units": "g"}),
         "beta": (("curve",), [np.nan if f["beta"] is None else f["beta"] for f in fits],
                  {"long_name": "lognormal dispersion β"}),
         "fitted": (("curve", "pga"), np.array([b[0] for b in bands])),
         "band_low": (("curve", "pga"), np.array([b[1] for b in bands])),
         "band_high": (("curve", "pga"), np.array([b[2] for b in bands]))},
        coords={"curve": list(spec.curves), "intensity": ("intensity", spec.intensities,
                                                          {"units": "g"}),
                "record": list(records), "draw": np.arange(samples), "quantity": names,
                "parameter": list(problem.uncertain), "pga": ("pga", grid, {"units": "g"})},
        attrs=provenance(kind="fragility", problem=problem.name, seed=int(seed),
                         designs=list(labels), records=list(records),
                         motions={g.name: g.provenance for g in motions if g is not None},
                         duration=-1.0 if duration is None else float(duration),
                         fits=dict(zip(spec.curves, fits))))
    return ds


def fragility(problem: Problem, designs: list[Controller], labels: list[str], *,
              intensities: np.ndarray, records: list[str], samples: int = 20,
              stochastic: int = 0,
              theta: Prior | Draws | Posterior | str = "prior",
              duration: float | None = None, seed: int = 0,
              workers: int = 0, scheduler: str | None = None,
              progress: Progress | None = None) -> xr.Dataset:
    """Fragility curves (module docstring) as a dataset.

    Parameters
    ----------
    problem : Problem
    designs : list of Controller
        The controllers compared (each with its design values, applied per design).
    labels : list of str
        Their names in the record.
    intensities : ndarray
        Scale factors of the records (or of the stochastic excitation).
    records : list of str
        Ground motions: shipped names or CSV files.
    samples : int
        θ per intensity and record: drawn from the prior, or evenly spaced over the
        draws of ``theta``.
    theta : Prior, Draws or Posterior (or "prior", a posterior file)
        Where θ comes from (:mod:`rbrc_cosim.model.uncertainty`); the same draws serve
        every intensity and record.

    Returns
    -------
    xarray.Dataset
        P(failure) per design, intensity and record with its s.e., and lognormal fits.

    Raises
    ------
    ParameterError
        An unknown record, or intensities that are not a list of positive numbers.

    Examples
    --------
    >>> import numpy as np, rbrc_cosim as r
    >>> p = r.load_problem("four-storey-hysteretic")
    >>> ds = r.fragility(p, [r.Controller.of(p, "C3")], ["C3"],
    ...                  intensities=np.linspace(0.1, 1.0, 5), records=["elcentro"])  # doctest: +SKIP
    """
    from rbrc_cosim.analysis.validation import Executor
    from rbrc_cosim.cosim.excitation import enveloped_kanai_tajimi, ground_motion
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.priors import PriorSet
    _check_study(problem, designs, records, samples, stochastic)
    T = problem.duration if duration is None else duration
    if not (np.isfinite(T) and T >= problem.dt):
        raise ParameterError("duration", f"the duration must be a finite number of seconds, "
                             f"at least one control step (Δt = {problem.dt:g} s), got {T:g}")
    check_work("intensity", len(intensities) * (len(records) + stochastic) * samples
               * len(designs) * 3, T / problem.dt,
               "the fragility study (PGAs × motions × draws × designs × 3 cases)")
    rng = np.random.default_rng([seed, 0xF4A6])
    source = theta_of(theta, problem, (Prior, Draws, Posterior)) if problem.uncertain \
        else Prior()
    if isinstance(source, Posterior):
        source = source.draws(problem)
    if isinstance(source, Draws):
        idx = np.linspace(0, len(source) - 1, samples).round().astype(int)
        draws = source.values[idx]
    else:
        draws = (PriorSet(problem).sample(samples, rng) if problem.uncertain
                 else np.zeros((samples, 0)))
    values = parameter_values(problem, "actual")
    motions = [None] * len(records)
    for m in range(stochastic):      # artificial motion m is seeded by (seed, m) alone
        motions.append(enveloped_kanai_tajimi(
            problem, values, int(round(T / problem.dt)),
            np.random.default_rng([seed, 0x5701, m]), f"stochastic-{m + 1}"))
    records = list(records) + [g.name for g in motions[len(records):]]
    pga = tuple(float(np.abs((g.values if g is not None else
                              ground_motion(problem, values, rec, None, rng).values)).max())
                for rec, g in zip(records, motions))
    spec = FragilitySpec(problem, tuple(designs), tuple(labels), tuple(records), pga,
                         np.asarray(intensities, float), draws, duration, seed,
                         tuple(motions))
    cells = [(i, r, j) for i in range(len(intensities)) for r in range(len(records))
             for j in range(samples)]
    with Executor(workers, scheduler) as ex:
        parts = ex.map(run_cells, [(spec, [c]) for c in cells], progress)
    return _dataset(spec, parts, samples, labels, motions)


def report(ds: xr.Dataset) -> dict:
    """The ``--json`` contract of ``rbrc fragility``."""
    import json
    fits = json.loads(ds.attrs["fits"])
    return {"problem": ds.attrs["problem"], "records": list(ds["record"].values),
            "intensity": ds["intensity"].values.tolist(), "samples": int(ds.sizes["draw"]),
            "curves": {str(c): {"p_failure": ds["p_failure"].sel(curve=c).values.tolist(),
                                "median": fits[str(c)]["median"],
                                "beta": fits[str(c)]["beta"],
                                "se_ln_median": fits[str(c)]["se_ln_median"],
                                "se_ln_beta": fits[str(c)]["se_ln_beta"],
                                "no_fit": fits[str(c)]["why"]}
                       for c in ds["curve"].values}}


def plot(ds: xr.Dataset, path) -> None:
    """The curves (fitted, 95 % band, the fractions that failed) as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rbrc_cosim.io.atomic import atomic_path
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    a = ds["intensity"].values
    for k, c in enumerate(ds["curve"].values):
        col = f"C{k}"
        ax.plot(a, ds["p_failure"].sel(curve=c), "o", color=col, ms=4)
        if np.isfinite(ds["median"].sel(curve=c)):
            g = ds["pga"].values
            ax.plot(g, ds["fitted"].sel(curve=c), color=col,
                    label=f"{c}: median {float(ds['median'].sel(curve=c)):.2f} g, "
                          f"β {float(ds['beta'].sel(curve=c)):.2f}")
            ax.fill_between(g, ds["band_low"].sel(curve=c), ds["band_high"].sel(curve=c),
                            color=col, alpha=0.15)
        else:
            ax.plot([], [], "o", color=col, label=f"{c}: no fit")
    ax.set_xlabel("PGA (g)")
    ax.set_ylabel("P(any quantity fails)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{ds.attrs['problem']}: {', '.join(ds['record'].values)}, "
                 f"{ds.sizes['draw']} θ draws per PGA and record", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lower().lstrip(".") or "png", dpi=110)
    plt.close(fig)
