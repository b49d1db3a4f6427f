"""The ``rbrc`` command line. User errors print one message and exit with code 2."""

from __future__ import annotations

import json
import sys
import time

import click
import numpy as np

from rbrc_cosim.errors import ProblemError

G = 9.80665


class UserError(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.format_message()}", err=True)


class Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ProblemError as e:
            raise UserError(str(e)) from None


@click.group(cls=Group)
@click.version_option(package_name="rbrc-cosim")
def cli():
    """Reliability-based robust control of uncertain structures (Yuen & Beck 2003)."""


# -- helpers ---------------------------------------------------------------------------

def _problem(source: str, noise_std: float | None = None):
    from rbrc_cosim.model.problem import load_problem
    return load_problem(source).with_noise_std(noise_std)


def _parse_gains(text: str | None, n: int, controller: str):
    if text is None:
        return None
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise ProblemError(f"--gains must be comma-separated numbers, got '{text}'") from None
    if len(vals) != n:
        raise ProblemError(f"--gains: controller '{controller}' has {n} free gains "
                           f"(lag-major), got {len(vals)}")
    if not all(np.isfinite(vals)):
        raise ProblemError(f"--gains must be finite numbers, got '{text}'")
    return np.array(vals)


def resolve_gains(problem, controller: str, gains_text: str | None, design_path: str | None):
    """(problem, controller, gains, label): gains from --design (whose design parameters are
    applied to the problem), --gains, the controller's paper gains, or zeros."""
    from rbrc_cosim.reliability.discrete import Layout
    if design_path is not None:
        from rbrc_cosim.io.records import design_gains, design_values, open_dataset
        ds = open_dataset(design_path)
        pname, cname, gains = design_gains(ds)
        if controller is not None and cname != controller:
            raise ProblemError(f"--design holds controller '{cname}', not '{controller}'")
        if pname != problem.name:
            raise ProblemError(f"--design is for problem '{pname}', not '{problem.name}'")
        return problem.with_values(design_values(ds)), cname, gains, f"design {design_path}"
    if controller is None:
        raise ProblemError("give --controller NAME (or --design FILE)")
    c = problem.controller(controller)
    layout = Layout.from_controller(c)
    g = _parse_gains(gains_text, layout.n_free, controller)
    if g is not None:
        return problem, controller, g, "given"
    if c.paper_gains is not None:
        return (problem.with_values(c.paper_parameters), controller, np.array(c.paper_gains),
                "paper")
    return problem, controller, np.zeros(layout.n_free), "zero"


def gain_options(f):
    """--controller, --gains, --design: the gains a command works with (see resolve_gains)."""
    for opt in reversed([
            click.option("--controller", "-c", help="a controller configuration of the problem"),
            click.option("--gains", help="free gains, comma-separated, lag-major"),
            click.option("--design", "design_path", help="take the gains from a design record")]):
        f = opt(f)
    return f


def table(headers: list[str], rows: list[list], floatfmt: str = "{:.4g}") -> str:
    cells = [[h for h in headers]] + [
        [floatfmt.format(x) if isinstance(x, float) else str(x) for x in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                       enumerate(zip(r, widths))) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _finite(obj):
    """JSON has no inf/nan: they become null."""
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _emit(obj, as_json: bool, text: str):
    if as_json:
        click.echo(json.dumps(_finite(obj), indent=2))
    else:
        click.echo(text)


# -- examples --------------------------------------------------------------------------

@cli.group(cls=Group)
def example():
    """The built-in problems."""


@example.command("list")
def example_list():
    """List the built-in problems."""
    from rbrc_cosim.model.problem import builtin_names, load_problem
    for n in builtin_names():
        click.echo(f"{n:16s} {load_problem(n).title}")


@example.command("show")
@click.argument("name")
def example_show(name):
    """Print a built-in problem file (a start for your own)."""
    from rbrc_cosim.model.problem import builtin_text
    click.echo(builtin_text(name), nl=False)


# -- evaluate --------------------------------------------------------------------------

@cli.command()
@click.argument("problem")
@gain_options
@click.option("--theta", default="nominal", show_default=True,
              help="θ for P(F|θ): nominal or actual")
@click.option("--noise-std", type=float, help="override every sensor's noise std")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def evaluate(problem, controller, gains, design_path, theta, noise_std, as_json):
    """Response statistics and failure probabilities of a controller (eqs. 20-28)."""
    from rbrc_cosim.reliability.conditional import ConditionalModel
    from rbrc_cosim.reliability.discrete import Layout
    from rbrc_cosim.model.priors import PriorSet
    from rbrc_cosim.reliability.robust import RobustModel

    prob = _problem(problem, noise_std)
    prob, controller, g, source = resolve_gains(prob, controller, gains, design_path)
    layout = Layout.from_controller(prob.controller(controller))
    cond = ConditionalModel(prob, layout)
    th = cond.actual_theta() if theta == "actual" else (
        cond.nominal_theta() if theta == "nominal" else None)
    if th is None:
        raise ProblemError(f"--theta must be 'nominal' or 'actual', got '{theta}'")
    ev = cond.evaluate(th, g)
    robust = RobustModel(cond, PriorSet(prob)).laplace(g) if prob.uncertain else None
    quantities = {}
    for i, q in enumerate(prob.quantities):
        quantities[q.name] = {"sigma": float(ev.sigma[i]), "sigma_rate": float(ev.sigma_rate[i]),
                              "threshold": q.threshold,
                              "crossing_rate": float(ev.crossing_rate[i]) if ev.stable
                              else float("inf")}
    out = {"problem": prob.name, "controller": controller, "gains": g.tolist(),
           "gains_source": source, "theta": theta, "quantities": quantities,
           "pf_conditional": ev.pf if ev.stable else 1.0,
           "pf_robust": robust.pf if robust else None, "stable": bool(ev.stable),
           "spectral_radius": ev.spectral_radius}
    rows = [[k, v["sigma"], v["sigma_rate"], v["threshold"], v["crossing_rate"]]
            for k, v in quantities.items()]
    text = (f"{prob.name} / {controller}   gains ({source}): "
            f"{', '.join(f'{x:.4g}' for x in g) or 'none'}\n\n"
            + table(["quantity", "σ", "σ of rate", "threshold", "ν (1/s)"], rows)
            + f"\n\nstable: {'yes' if ev.stable else 'NO'} (spectral radius {ev.spectral_radius:.6f})"
            + f"\nP(F|θ {theta}) = {out['pf_conditional']:.4g}"
            + (f"\nP(F|Θ) robust = {robust.pf:.4g}  (asymptotic, eq. 28)" if robust else ""))
    _emit(out, as_json, text)


# -- design ----------------------------------------------------------------------------

@cli.command()
@click.argument("problem")
@click.option("--controller", "-c", required=True, help="a controller configuration")
@click.option("--noise-std", type=float, help="override every sensor's noise std")
@click.option("--seed", type=int, default=0, show_default=True, help="seed of the random starts")
@click.option("--starts", type=click.IntRange(1, 50), default=3, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), help="write the design record (netCDF)")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def design(problem, controller, noise_std, seed, starts, out, as_json):
    """Gains that minimise the robust failure probability P(F|Θ)."""
    from tqdm import tqdm

    from rbrc_cosim.design.optimiser import design as run_design
    from rbrc_cosim.io.records import design_dataset, save_dataset

    prob = _problem(problem, noise_std)
    prob.controller(controller)
    with tqdm(desc=f"design {controller}", unit=" eval", file=sys.stderr,
              disable=as_json or not sys.stderr.isatty()) as bar:
        d = run_design(prob, controller, starts=starts, seed=seed,
                       progress=lambda k: bar.update(1))
    if out:
        save_dataset(design_dataset(d), out)
    G = d.layout.gain_matrices(d.gains)
    gains_by_lag = [G[p, 0].tolist() for p in d.layout.lags]
    dp = d.robust.design_point
    design_point = dict(zip(prob.uncertain, dp.theta.tolist())) if dp is not None else {}
    obj = {"problem": prob.name, "controller": controller, "gains": gains_by_lag,
           "lags": list(d.layout.lags), "sensors": list(d.layout.sensors),
           "pf_robust": d.pf, "design_point": design_point, "seconds": d.seconds,
           "design_parameters": d.design_values}
    rows = [[lab, float(v)] for lab, v in zip(d.layout.labels(), d.gains)]
    rows += [[k, float(v)] for k, v in d.design_values.items()]
    text = (table(["gain", "value"], rows) if rows else "no free gains (passive)") + (
        f"\n\nP(F|Θ) = {d.pf:.4g}   ({d.seconds:.1f} s, {len(d.history)} evaluations, "
        f"{d.starts} starts)\ndesign point θ*: "
        + ", ".join(f"{k} = {v:.4g}" for k, v in design_point.items())
        + (f"\nwritten: {out}" if out else ""))
    _emit(obj, as_json, text)


# -- co-simulation ----------------------------------------------------------------------

@cli.command()
@click.argument("problem")
@gain_options
@click.option("--excitation", "-e", required=True,
              help="white | kanai-tajimi | elcentro | hachinohe | FILE.csv")
@click.option("--duration", type=float, help="seconds (default: T, or the whole record)")
@click.option("--amplitude", type=float, default=1.0, show_default=True,
              help="scale of a recorded ground motion's amplitude")
@click.option("--time-scale", type=float, default=1.0, show_default=True,
              help="scale of a recorded ground motion's time axis")
@click.option("--structure", default="actual", show_default=True,
              help="the structure's θ: nominal or actual")
@click.option("--noise-std", type=float, help="override every sensor's noise std")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--structure-fmu", type=click.Path(), help="use this structure FMU (with AMD)")
@click.option("--actuator-fmu", type=click.Path(), help="use this actuator FMU")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="run record (netCDF)")
@click.option("--rrd", type=click.Path(dir_okay=False), help="also write a rerun recording")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def simulate(problem, controller, gains, design_path, excitation, duration, amplitude,
             time_scale, structure, noise_std, seed, structure_fmu, actuator_fmu, out, rrd,
             as_json):
    """Closed-loop co-simulation of the FMUs: uncontrolled, passive and controlled cases."""
    from tqdm import tqdm

    from rbrc_cosim.cosim.run import simulate as run_simulation, summary
    from rbrc_cosim.io.records import save_dataset

    if structure not in ("nominal", "actual"):
        raise ProblemError(f"--structure must be 'nominal' or 'actual', got '{structure}'")
    prob = _problem(problem, noise_std)
    prob, controller, g, source = resolve_gains(prob, controller, gains, design_path)
    fmus = {k: v for k, v in (("structure", structure_fmu), ("actuator", actuator_fmu)) if v}
    with tqdm(total=3, desc="co-simulation", unit=" case", file=sys.stderr,
              disable=as_json or not sys.stderr.isatty()) as bar:
        ds = run_simulation(prob, controller, g, excitation, duration=duration,
                            structure=structure, seed=seed, amplitude=amplitude,
                            time_scale=time_scale, fmus=fmus, progress=lambda c: bar.update(1))
    save_dataset(ds, out)
    names = [q.name for q in prob.quantities]
    if rrd:
        from rbrc_cosim.io.view import write_rrd
        write_rrd(rrd, ds, names)
    stats = summary(ds, names)
    diverged = json.loads(ds.attrs["messages"])
    obj = {"problem": prob.name, "controller": controller, "gains": g.tolist(),
           "excitation": excitation, "structure": structure, "seed": seed,
           "cases": stats, "diverged": bool(diverged), "out": out, "rrd": rrd}
    loop_line = ""
    if prob.amd is not None:
        from rbrc_cosim.analysis.loop_stability import command_at_limit, loop_stability, report
        loop = loop_stability(prob, controller, g, structure=structure)
        at_limit = command_at_limit(prob, ds)
        obj.update({"spectral_radius": loop.spectral_radius, "stable": loop.stable,
                    "command_at_limit": at_limit})
        loop_line = "\n" + report(loop, at_limit)
    rows = []
    for q in names:
        row = [q]
        for c in stats:
            v = stats[c][q]
            row += [v["sigma"] if v["sigma"] is not None else "-",
                    v["peak"] if v["peak"] is not None else "-"]
        rows.append(row)
    head = ["quantity"] + [f"{h} {c}" for c in stats for h in ("σ", "peak")]
    text = (f"{prob.name} / {controller} ({source} gains), {excitation}, {structure} structure, "
            f"{ds.sizes['time'] * prob.dt:g} s{loop_line}\n\n" + table(head, rows)
            + f"\n\nwritten: {out}" + (f", {rrd}" if rrd else ""))
    _emit(obj, as_json, text)
    if diverged:
        raise UserError("; ".join(diverged) + f" (the record so far is saved in {out}, "
                        "marked diverged)")


@cli.group(cls=Group)
def fmus():
    """The FMUs built from our C sources."""


@fmus.command("build")
@click.option("--storeys", default="4,3", show_default=True,
              help="shear-building sizes to build, comma-separated")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="write the FMUs here instead of the cache")
def fmus_build(storeys, out_dir):
    """Build (or find in the cache) every FMU, validate each, print path and sha256."""
    import fmpy.validation

    from rbrc_cosim.fmu.build import build_all, sha256
    try:
        sizes = tuple(int(x) for x in storeys.split(","))
    except ValueError:
        raise ProblemError(f"--storeys must be comma-separated integers, got '{storeys}'") from None
    for path in build_all(sizes, out_dir):
        problems = fmpy.validation.validate_fmu(str(path))
        status = "valid" if not problems else "INVALID: " + "; ".join(problems)
        click.echo(f"{path}  sha256 {sha256(path)[:16]}…  {status}")


@cli.command()
@click.argument("rrd", type=click.Path())
def view(rrd):
    """Open a rerun recording in the viewer."""
    from rbrc_cosim.io.view import open_viewer
    sys.exit(open_viewer(rrd))


# -- identification, redesign, demo -------------------------------------------------------

def _posterior_table(summ: dict, actual: dict | None = None) -> str:
    heads = ["parameter", "mean", "sd", "2.5 %", "97.5 %", "τ", "ESS"] + (["actual"] if actual else [])
    rows = [[n, v["mean"], v["sd"], v["q025"], v["q975"], v["tau"], v["ess"]]
            + ([actual[n]] if actual else []) for n, v in summ.items()]
    return table(heads, rows, floatfmt="{:.6g}")


@cli.command()
@click.argument("run", type=click.Path())
@click.option("--problem", "problem_name", required=True, help="built-in name or TOML file")
@click.option("--likelihood", default="measured", show_default=True, help="measured | ambient")
@click.option("--walkers", type=int, default=32, show_default=True)
@click.option("--steps", type=int, default=2000, show_default=True)
@click.option("--burn", type=int, help="burn-in steps (default: a quarter)")
@click.option("--case", default="controlled", show_default=True, help="which case of the record")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--checkpoint", type=click.Path(dir_okay=False),
              help="HDF5 file to save the chain to and resume from")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="posterior (netCDF)")
@click.option("--json", "as_json", is_flag=True)
def identify(run, problem_name, likelihood, walkers, steps, burn, case, seed, checkpoint, out,
             as_json):
    """Bayesian updating of θ from a run record (emcee)."""
    from identification import identify as run_identify, save_posterior, summary
    prob = _problem(problem_name)
    t0 = time.perf_counter()
    post, stats, chains = run_identify(prob, run, likelihood=likelihood, walkers=walkers,
                                       steps=steps, burn=burn, seed=seed, checkpoint=checkpoint,
                                       case=case, progress=not as_json and sys.stderr.isatty())
    save_posterior(out, post, stats)
    summ = summary(post)
    for w in chains.warnings:
        click.echo(f"warning: {w}", err=True)
    obj = {"problem": prob.name, "likelihood": likelihood, "parameters": summ,
           "acceptance_fraction": float(np.mean(chains.acceptance_fraction)),
           "warnings": chains.warnings, "seconds": time.perf_counter() - t0, "out": out}
    text = (_posterior_table(summ) + f"\n\nacceptance fraction {obj['acceptance_fraction']:.2f}, "
            f"{walkers} walkers × {steps} steps, {obj['seconds']:.1f} s\nwritten: {out}")
    _emit(obj, as_json, text)


@cli.command()
@click.argument("problem")
@click.option("--posterior", "posterior_path", required=True, type=click.Path())
@click.option("--controller", "-c", required=True)
@click.option("--draws", type=click.IntRange(2, 100000), default=200, show_default=True,
              help="thinned posterior draws to average P(F|θ) over")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True)
def redesign(problem, posterior_path, controller, draws, seed, out, as_json):
    """Re-optimise the gains under the posterior: P(F|D) averaged over posterior draws."""
    from identification import load_posterior
    from identification.posterior import draws as posterior_draws

    from rbrc_cosim.design.optimiser import design as run_design
    from rbrc_cosim.io.records import design_dataset, save_dataset
    prob = _problem(problem)
    prob.controller(controller)
    post = load_posterior(posterior_path, prob)
    D = posterior_draws(post, prob.uncertain, draws)
    d = run_design(prob, controller, draws=D, seed=seed)
    save_dataset(design_dataset(d), out)
    G = d.layout.gain_matrices(d.gains)
    obj = {"problem": prob.name, "controller": controller,
           "gains": [G[p, 0].tolist() for p in d.layout.lags], "pf_robust": d.pf,
           "cov": d.robust.cov, "draws": d.robust.n, "seconds": d.seconds}
    rows = [[lab, float(v)] for lab, v in zip(d.layout.labels(), d.gains)]
    text = (table(["gain", "value"], rows) + f"\n\nP(F|D) = {d.pf:.4g} (c.o.v. "
            f"{d.robust.cov:.2g}, {d.robust.n} posterior draws), {d.seconds:.1f} s\nwritten: {out}")
    _emit(obj, as_json, text)


@cli.command()
@click.option("--out", "out_dir", default="rbrc-demo", show_default=True,
              type=click.Path(file_okay=False))
@click.option("--quick", is_flag=True, help="short records and chains (a smoke test)")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def demo(out_dir, quick, seed, as_json):
    """Design, co-simulate, identify, redesign and evaluate: Example 1 end to end."""
    from rbrc_cosim.demo import run_demo
    r = run_demo(out_dir, quick=quick, seed=seed, quiet=as_json)
    names = list(next(iter(r["designs"].values()))["sigma"])
    rows = []
    for k, d in r["designs"].items():
        rows.append([f"{k} design", d["pf_actual"], d["pf_robust"]]
                    + [d["sigma"][n] for n in names] + [d["elcentro_peak"]["drift_1"],
                                                        d["elcentro_peak"]["fcn"] / G])
    t1 = table(["", "P(F|θ act)", "P(F|Θ or D)"] + [f"σ {n}" for n in names]
               + ["El Centro peak drift_1", "peak fcn (g)"], rows)
    gains = "\n".join(f"  {k}: " + ", ".join(f"{g:.4g}" for g in d["gains"])
                      for k, d in r["designs"].items())
    t2 = _posterior_table({n: {**v} for n, v in r["parameters"].items()},
                          {n: v["actual"] for n, v in r["parameters"].items()})
    text = (f"Example 1, controller C3{' (quick)' if quick else ''}, seed {seed}\n\n{t1}\n\n"
            f"gains G_0, G_1, G_2 (x_4):\n{gains}\n\nposterior:\n{t2}\n\n"
            f"written: {r['files']['nc']}, {r['files']['rrd']}   ({r['seconds']:.0f} s)")
    _emit(r, as_json, text)


# -- validation ---------------------------------------------------------------------------

@cli.command()
@click.argument("problem")
@gain_options
@click.option("--samples", type=int, default=1000, show_default=True)
@click.option("--duration", type=float, help="counted interval T (default: the problem's)")
@click.option("--warmup", type=float, default=20.0, show_default=True,
              help="seconds simulated before T, so the response is stationary")
@click.option("--theta", default="prior", show_default=True,
              help="θ of each sample: prior, actual, or a posterior file (.nc)")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--workers", type=click.IntRange(0, 256), default=2, show_default=True,
              help="processes of a Dask LocalCluster; 0 runs serially in this process")
@click.option("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
@click.option("--lyapunov-samples", type=click.IntRange(0, 10**7), default=0,
              help="also the sampling estimator of P(F|Θ) from this many prior draws")
@click.option("--out", required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True)
def validate(problem, controller, gains, design_path, samples, duration, warmup, theta, seed,
             workers, scheduler, lyapunov_samples, out, as_json):
    """Monte Carlo co-simulation ensembles against the designer's P(F) (Rice, eq. 28)."""
    from tqdm import tqdm

    from rbrc_cosim.io.records import save_dataset
    from rbrc_cosim.analysis.validation import report, validate as run_validate

    prob = _problem(problem)
    prob, controller, g, source = resolve_gains(prob, controller, gains, design_path)
    draws = None
    mode = theta
    if theta not in ("prior", "actual"):
        from identification import load_posterior
        from identification.posterior import draws as posterior_draws
        draws = posterior_draws(load_posterior(theta, prob), prob.uncertain)
        mode = "draws"
    with tqdm(total=None, desc="ensemble", unit=" chunk", file=sys.stderr,
              disable=as_json or not sys.stderr.isatty()) as bar:
        ds = run_validate(prob, controller, g, samples=samples, duration=duration,
                          warmup=warmup, theta=mode, draws=draws, seed=seed, workers=workers,
                          scheduler=scheduler, lyapunov_samples=lyapunov_samples,
                          progress=lambda k: bar.update(k))
    save_dataset(ds, out)
    r = report(ds)
    r.update({"problem": prob.name, "controller": controller, "gains": g.tolist(),
              "theta": theta, "out": out})
    fmt = lambda x: "-" if x is None else f"{x:.4g}"  # noqa: E731
    rows = [["Monte Carlo first passage (co-simulation)", fmt(r["pf_monte_carlo"]),
             fmt(r["pf_monte_carlo_se"]), "1"],
            ["Rice, Poisson (eq. 24), mean over the θ draws", fmt(r["pf_rice"]),
             fmt(r["pf_rice_se"]), fmt(r["ratio_rice"])],
            ["Vanmarcke's clumping correction", fmt(r["pf_vanmarcke"]), "",
             fmt(r["pf_vanmarcke"] / r["pf_monte_carlo"] if r["pf_monte_carlo"] else None)],
            ["exact first passage of the discrete model", fmt(r["pf_discrete"]),
             fmt(r["pf_discrete_se"]), fmt(r["pf_discrete"] / r["pf_monte_carlo"]
                                           if r["pf_monte_carlo"] and r["pf_discrete"] else None)],
            ["asymptotic robust P(F|Θ) (eq. 28)", fmt(r["pf_asymptotic"]), "",
             fmt(r["ratio_asymptotic"])]]
    if r["pf_sampling"] is not None:
        rows.append(["sampling estimator of P(F|Θ) (Lyapunov)", fmt(r["pf_sampling"]),
                     f"c.o.v. {r['pf_sampling_cov']:.2g}", ""])
    qrows = [[q, v["pf_monte_carlo"], v["se"]] for q, v in r["quantities"].items()]
    text = (f"{prob.name} / {controller} ({source} gains), {r['samples']} samples, θ: {theta}, "
            f"{r['diverged']} diverged\n\n" + table(["estimate", "P(F)", "s.e.", "ratio to MC"], rows)
            + "\n\nper quantity (Monte Carlo):\n" + table(["quantity", "P(F_i)", "s.e."], qrows)
            + f"\n\nwritten: {out}")
    _emit(r, as_json, text)


# -- the AMD benchmark --------------------------------------------------------------------

@cli.command()
@click.argument("problem")
@gain_options
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--duration", type=float, help="seconds of stochastic excitation for J1–J5 "
              "(default: the problem's [benchmark] stochastic_duration)")
@click.option("--json", "as_json", is_flag=True)
def benchmark(problem, controller, gains, design_path, seed, duration, as_json):
    """The benchmark criteria J1–J10 by co-simulation of the evaluation model."""
    from rbrc_cosim.analysis.benchmark import SEGMENTS, criteria, stationary_criteria
    prob = _problem(problem)
    prob, controller, g, source = resolve_gains(prob, controller, gains, design_path)
    if duration is not None and not duration > 0:
        raise ProblemError(f"--duration must be > 0, got {duration}")
    from tqdm import tqdm
    with tqdm(total=6, desc="benchmark", unit=" run", file=sys.stderr,
              disable=as_json or not sys.stderr.isatty()) as bar:
        J = criteria(prob, controller, g, seed=seed, duration=duration,
                     progress=lambda case: bar.update(1))
    J["stationary"] = stationary_criteria(prob, controller, g)
    paper = (prob.paper.get("J") or {}).get(controller)
    se, st = J["standard_errors"], J["stationary"]
    rows = [[f"J{i}", J[f"J{i}"], f"± {se[f'J{i}']:.2g}" if f"J{i}" in se else "",
             st.get(f"J{i}", "")] + ([paper[i - 1]] if paper else []) for i in range(1, 11)]
    from rbrc_cosim.analysis.loop_stability import LoopStability, report
    loop = LoopStability(J["spectral_radius"], J["unstable_frequency"] or 0.0,
                         prob.cosim.delay)
    text = (f"{prob.name} / {controller} ({source} gains), {J['stochastic_duration']:g} s "
            f"stochastic, stable: {'yes' if J['stable'] else 'NO'}\n"
            f"{report(loop, J['command_at_limit'])}\n\n"
            + table(["criterion", "ours", "s.e.", "design model, stationary"]
                    + (["paper (Table V)"] if paper else []), rows)
            + f"\n\ns.e.: J1–J5's sampling error (jackknife over {SEGMENTS} stretches of the "
            "record); J6–J10 are deterministic.\nstationary: J1–J5 from the design model's "
            "stationary covariance (eq. 20), without the evaluation model's extra dynamics.")
    J.update({"problem": prob.name, "controller": controller, "gains": g.tolist()})
    _emit(J, as_json, text)


def main():
    cli(prog_name="rbrc")


if __name__ == "__main__":
    main()
