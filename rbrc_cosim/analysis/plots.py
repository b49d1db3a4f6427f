"""Pictures where people look rather than read (``rbrc plot``, issue 25): a run record's
time series, a posterior's pair plot, and designs compared (P(F|Θ) and the optimiser's
path); a fragility or calibration record draws its own curves or rank histograms. PNG or
SVG by the file's suffix, written atomically; matplotlib on its Agg backend (no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.io.atomic import atomic_path

COLORS = {"uncontrolled": "0.6", "passive": "C0", "controlled": "C3"}
MAX_PAIR = 10       # parameters in a pair plot (the grid grows as their square)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> Path:
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg"):
        raise ParameterError("out", f"give a .png or .svg file, got '{path.name}'")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=110)
    _pyplot().close(fig)
    return path


def plot_run(ds: xr.Dataset, path: str | Path, quantities: list[str] | None = None) -> Path:
    """The ground acceleration and each quantity over time, one panel each, every case of
    the record in its colour."""
    plt = _pyplot()
    path = Path(path)
    have = [v for v in ds.data_vars if "case" in ds[v].dims and ds[v].dims[-1] == "time"
            and v not in ("command", "control_force", "diverged")]
    names = quantities or have
    missing = [q for q in names if q not in ds]
    if missing:
        raise ParameterError("quantities", f"the record has no {missing}; it has "
                             f"{', '.join(have)}")
    t = ds["time"].values
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(9, 1.6 * (len(names) + 1)),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    axes[0].plot(t, ds["ground_acceleration"].values, color="0.3", lw=0.6)
    axes[0].set_ylabel("ground acc.\n(m/s²)", fontsize=8)
    for ax, q in zip(axes[1:], names):
        for c in ds["case"].values.tolist():
            ax.plot(t, ds[q].sel(case=c).values, lw=0.6, color=COLORS.get(c), label=c)
        ax.set_ylabel(f"{q}\n({ds[q].attrs.get('units', '')})", fontsize=8)
    axes[1].legend(fontsize=7, loc="upper right", ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{ds.attrs.get('problem', '')} / {ds.attrs.get('controller', '')}",
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_posterior(post: xr.Dataset, path: str | Path, actual: dict | None = None) -> Path:
    """A pair plot of the posterior draws: histograms on the diagonal, the draws' scatter
    below it; the actual values (where known) as lines."""
    plt = _pyplot()
    path = Path(path)
    names = list(post.data_vars)[:MAX_PAIR]
    if not names:
        raise ProblemError("the posterior holds no draws")
    x = np.stack([post[n].values.ravel() for n in names], 1)
    if len(x) > 4000:
        x = x[np.linspace(0, len(x) - 1, 4000).round().astype(int)]
    k = len(names)
    fig, axes = plt.subplots(k, k, figsize=(1.7 * k + 1, 1.7 * k + 1), squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(x[:, i], bins=30, color="C0")
            else:
                ax.plot(x[:, j], x[:, i], ".", ms=1, alpha=0.3, color="C0")
            if actual and names[j] in actual:
                ax.axvline(actual[names[j]], color="C3", lw=0.8)
            if actual and i != j and names[i] in actual:
                ax.axhline(actual[names[i]], color="C3", lw=0.8)
            ax.tick_params(labelsize=5)
            if i == k - 1:
                ax.set_xlabel(names[j], fontsize=7)
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=7)
    more = f" (first {MAX_PAIR} of {len(post.data_vars)})" if len(post.data_vars) > k else ""
    fig.suptitle(f"posterior of {post.attrs.get('problem', '')}{more}; red: actual",
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_designs(designs: list[xr.Dataset], labels: list[str], path: str | Path) -> Path:
    """Design records side by side: P(F|Θ) by eq. (28) of each (log scale), and ln P(F|Θ)
    over the optimiser's evaluations where the record keeps them (a gain design; an LQG or
    H2 record has none)."""
    plt = _pyplot()
    path = Path(path)
    pf = np.array([float(d["pf_robust"]) for d in designs])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    y = np.arange(len(designs))
    a.barh(y, np.maximum(pf, 1e-300), color=[f"C{k % 10}" for k in y])
    a.set_xscale("log")
    a.set_yticks(y, labels, fontsize=8)
    a.invert_yaxis()
    a.set_xlabel("P(F|Θ), eq. (28)")
    for k, v in enumerate(pf):
        a.text(v, k, f" {v:.3g}", va="center", fontsize=7)
    drawn = False
    for k, (d, lab) in enumerate(zip(designs, labels)):
        if "history_log_pf" in d and d.sizes.get("iteration", 0):
            h = d["history_log_pf"].values
            b.plot(np.arange(len(h)), np.minimum.accumulate(h), color=f"C{k % 10}", label=lab)
            drawn = True
    if drawn:
        b.set_xlabel("objective evaluation")
        b.set_ylabel("best ln P(F|Θ) so far")
        b.legend(fontsize=7)
    else:
        b.axis("off")
    problems = sorted({str(d.attrs.get("problem", "")) for d in designs})
    fig.suptitle(f"designs of {', '.join(problems)}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_record(ds: xr.Dataset, path: str | Path) -> Path:
    """A fragility record's curves or a calibration record's rank histograms, by its
    kind, in the format of the file's suffix."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise ParameterError("out", f"give a .png or .svg file, got '{path.name}'")
    kind = ds.attrs.get("kind")
    if kind == "fragility":
        from rbrc_cosim.analysis.fragility import plot
        plot(ds, path)
    elif kind == "calibration":
        from rbrc_cosim.analysis.calibration import rank_histograms
        rank_histograms(ds, path)
    else:
        raise ProblemError(f"a {kind or 'record without a kind'} record has no picture here")
    return path


def _checked_actual(problem, data, items, kinds) -> dict | None:
    """The problem's actual values for a posterior of it; a ProblemError for a record of
    another problem."""
    from identification.posterior import check_posterior
    from rbrc_cosim.model.parameters import parameter_values
    for ds, x, kind in zip(data, items, kinds):
        name = "the dataset" if isinstance(x, xr.Dataset) else x
        if kind == "posterior":
            check_posterior(ds, problem, name)
        elif ds.attrs.get("problem") not in (None, problem.name):
            raise ProblemError(f"'{name}' is a record of problem '{ds.attrs['problem']}', "
                               f"not '{problem.name}'")
    if "posterior" not in kinds:
        return None
    try:
        return dict(parameter_values(problem, "actual"))
    except ParameterError:          # a problem whose parameters have no actual values
        return None


def plot(records, out: str | Path, *, quantities: list[str] | None = None,
         actual: dict | None = None, problem=None) -> Path:
    """A picture of records, by their kind (``rbrc plot``).

    Parameters
    ----------
    records : path, Dataset, or a list of them
        One run record (its time series), one posterior (its pair plot), one fragility or
        calibration record (its curves or rank histograms), or design records (compared).
    out : path
        The picture: .png or .svg.
    quantities : list of str, optional
        A run record's quantities to show (default: all).
    actual : dict, optional
        The actual parameter values to mark on a posterior's pair plot.
    problem : Problem, optional
        The record's problem: a posterior's actual values are taken from it (where its
        parameters have them), after the check that the posterior is of this problem
        (its name, its uncertain parameters and their order).

    Returns
    -------
    Path
        ``out``, written atomically.

    Raises
    ------
    ParameterError
        A file suffix other than .png or .svg, or a quantity the run record lacks.
    ProblemError
        A record of a kind that has no picture, several records that are not all
        designs, or a record of another problem than ``problem``.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> ds = r.simulate(p, r.Controller.of(p, "C3"), "white", duration=2.0)   # doctest: +SKIP
    >>> r.plot(ds, "run.png", quantities=["drift_1"])                         # doctest: +SKIP
    """
    from rbrc_cosim.io.records import open_dataset
    if Path(out).suffix.lower() not in (".png", ".svg"):
        raise ParameterError("out", f"give a .png or .svg file, got '{out}'")
    items = records if isinstance(records, (list, tuple)) else [records]

    def read(x):
        if isinstance(x, xr.Dataset):
            return x
        try:
            return open_dataset(x, group="posterior")
        except ProblemError:
            return open_dataset(x)

    data = [read(x) for x in items]
    kinds = [ds.attrs.get("kind") for ds in data]
    if problem is not None:
        actual = _checked_actual(problem, data, items, kinds) or actual
    if len(data) > 1 or kinds[0] == "design":
        if any(k != "design" for k in kinds):
            raise ProblemError("several records are compared only as designs; got kinds "
                               f"{', '.join(str(k) for k in kinds)}")
        labels = [str(ds.attrs.get("controller", "?")) + (
            f" ({Path(x).name})" if not isinstance(x, xr.Dataset) else "")
            for ds, x in zip(data, items)]
        return plot_designs(data, labels, out)
    if kinds[0] == "posterior":
        return plot_posterior(data[0], out, actual)
    if kinds[0] == "run":
        return plot_run(data[0], out, quantities)
    if kinds[0] in ("fragility", "calibration"):
        return plot_record(data[0], out)
    raise ProblemError(f"'{items[0] if not isinstance(items[0], xr.Dataset) else 'the dataset'}'"
                       " is not a run, posterior, design, fragility or calibration record "
                       f"(kind: {kinds[0] or 'none'})")
