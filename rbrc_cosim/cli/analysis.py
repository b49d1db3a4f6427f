"""``rbrc validate``, ``rbrc benchmark``: analyses of a design by co-simulation."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import bar, cli
from rbrc_cosim.cli.format import benchmark_text, emit, validation_text
from rbrc_cosim.cli.options import (OUTPUT, Range, controller_options, dask_options,
                                    error_model_option, fmu_timeout_option, gain_options,
                                    json_option, likelihood_option, problem_option,
                                    sampler_of, sampler_options, seed_option, theta_option,
                                    theta_value)


@cli.command()
@click.argument("problem")
@gain_options
@click.option("--samples", type=click.IntRange(1, 10**7), default=1000, show_default=True)
@click.option("--duration", type=float, help="counted interval T (default: the problem's)")
@click.option("--warmup", type=Range(0, 1e6), default=20.0, show_default=True,
              help="seconds simulated before T, so the response is stationary")
@theta_option("prior", "actual", "posterior", default="prior", what="θ of each sample")
@seed_option()
@dask_options
@click.option("--lyapunov-samples", type=click.IntRange(0, 10**7), default=0,
              help="also the sampling estimator of P(F|Θ) from this many prior draws")
@click.option("--method", type=click.Choice(["montecarlo", "subset"]), default="montecarlo",
              show_default=True, help="direct Monte Carlo, or subset simulation (small P(F))")
@click.option("--level-probability", type=float, default=0.1, show_default=True,
              help="subset simulation: p₀, the conditional probability of each level")
@click.option("--per-level", type=click.IntRange(4, 10**7), default=500, show_default=True,
              help="subset simulation: samples per level")
@click.option("--out", required=True, type=OUTPUT)
@fmu_timeout_option
@json_option
def validate(problem, controller, gains, design_path, samples, duration, warmup, theta, seed,
             workers, scheduler, lyapunov_samples, method, level_probability, per_level, out,
             fmu_timeout, as_json):
    """Monte Carlo co-simulation ensembles (or subset simulation) against the designer's
    P(F) (Rice, eq. 28)."""
    from rbrc_cosim.analysis.validation import ValidationReport
    from rbrc_cosim.analysis.validation import validate as run_validate
    from rbrc_cosim.io.records import save_dataset

    prob, ctl = controller_options(problem_option(problem, fmu_timeout=fmu_timeout),
                                   controller, gains, design_path)
    source = theta_value(theta, prob, *(("prior", "actual") if method == "subset"
                                        else ("prior", "actual", "posterior")))
    if method == "subset":
        from rbrc_cosim.analysis.subset_validation import subset_report, validate_subset
        from rbrc_cosim.cli.format import subset_text
        with bar("subset simulation", " level", quiet=as_json) as b:
            ds = validate_subset(prob, ctl, per_level=per_level,
                                 level_probability=level_probability, theta=source,
                                 duration=duration, warmup=warmup, seed=seed, workers=workers,
                                 scheduler=scheduler, progress=b.update)
        save_dataset(ds, out)
        r = subset_report(ds)
        emit(r | {"out": out}, as_json, subset_text(r, out))
        return
    with bar("ensemble", " chunk", quiet=as_json) as b:
        ds = run_validate(prob, ctl, samples=samples, duration=duration, warmup=warmup,
                          theta=source, seed=seed, workers=workers,
                          scheduler=scheduler, lyapunov_samples=lyapunov_samples,
                          progress=b.update)
    save_dataset(ds, out)
    r = ValidationReport.of(ds, prob, ctl, theta)
    emit(r.to_dict() | {"out": out}, as_json, validation_text(r, ctl.describes, out))


@cli.command()
@click.argument("problem")
@gain_options
@seed_option()
@click.option("--duration", type=float, help="seconds of stochastic excitation for J1–J5 "
              "(default: the problem's [benchmark] stochastic_duration)")
@json_option
def benchmark(problem, controller, gains, design_path, seed, duration, as_json):
    """The benchmark criteria J1–J10 by co-simulation of the evaluation model."""
    from rbrc_cosim.analysis.benchmark import SEGMENTS
    from rbrc_cosim.analysis.benchmark import benchmark as run_benchmark

    prob, ctl = controller_options(problem_option(problem), controller, gains, design_path)
    with bar("benchmark", " run", total=6, quiet=as_json) as b:
        r = run_benchmark(prob, ctl, seed=seed, duration=duration, progress=b.update)
    emit(r.to_dict(), as_json, benchmark_text(r, SEGMENTS))


@cli.command()
@click.argument("problem")
@gain_options
@click.option("--replications", type=click.IntRange(2, 100_000), default=100,
              show_default=True, help="prior draws, each co-simulated and identified")
@likelihood_option
@click.option("--duration", type=Range(0, 1e5, min_open=True),
              help="seconds of each replication's record (default: the problem's)")
@sampler_options
@error_model_option()
@seed_option()
@dask_options
@click.option("--out", required=True, type=OUTPUT)
@click.option("--png", type=OUTPUT, help="the rank histograms (PNG)")
@json_option
@click.pass_context
def calibrate(ctx, problem, controller, gains, design_path, replications, likelihood,
              duration, sampler, walkers, steps, burn, samples, chain_steps, error_model,
              seed, workers, scheduler, out, png, as_json):
    """Simulation-based calibration of the identification: ranks of prior draws among the
    posteriors of their own records (Talts et al. 2018)."""
    from rbrc_cosim.analysis.calibration import calibrate as run_calibrate
    from rbrc_cosim.analysis.calibration import rank_histograms, report
    from rbrc_cosim.cli.format import calibration_text
    from rbrc_cosim.io.records import save_dataset

    prob, ctl = controller_options(problem_option(problem), controller, gains, design_path)
    if burn is not None and burn >= steps:
        raise click.UsageError(f"--burn ({burn}) must be fewer than --steps ({steps})")
    with bar("calibration", " replication", total=replications, quiet=as_json) as b:
        ds = run_calibrate(prob, ctl, replications=replications, duration=duration,
                           likelihood=likelihood, sampler=sampler_of(ctx.params),
                           seed=seed, workers=workers, scheduler=scheduler,
                           progress=b.update, error_model=error_model)
    save_dataset(ds, out)
    if png:
        rank_histograms(ds, png)
    r = report(ds)
    emit(r | {"out": out, "png": png}, as_json, calibration_text(r, out, png))


@cli.command()
@click.argument("problem")
@click.option("--controller", "-c", help="a controller configuration of the problem")
@click.option("--gains", help="free gains, comma-separated, lag-major")
@click.option("--design", "design_paths", multiple=True,
              help="a design record (repeat for several designs: one curve each)")
@click.option("--intensity", default="0.05:1.5:15", show_default=True,
              help="PGAs in g: start:stop:count or a comma-separated list")
@click.option("--records", default="elcentro,hachinohe", show_default=True,
              help="recorded ground motions, scaled to each PGA (comma-separated; "
              "'none' for none)")
@click.option("--stochastic", type=click.IntRange(0, 10_000), default=0, show_default=True,
              help="also N artificial motions: Kanai–Tajimi under a Shinozuka–Sato envelope")
@click.option("--samples", type=click.IntRange(1, 100_000), default=10, show_default=True,
              help="θ draws per PGA and record")
@theta_option("prior", "posterior", default="prior", what="θ of the draws")
@click.option("--duration", type=float, help="seconds of each record (default: all of it)")
@seed_option()
@dask_options
@click.option("--out", required=True, type=OUTPUT)
@click.option("--png", type=OUTPUT, help="the fragility curves (PNG)")
@click.option("--rrd", type=OUTPUT, help="the fragility curves as a rerun recording")
@fmu_timeout_option
@json_option
def fragility(problem, controller, gains, design_paths, intensity, records, stochastic,
              samples, theta, duration, seed, workers, scheduler, out, png, rrd, fmu_timeout,
              as_json):
    """Fragility curves by co-simulation: P(a quantity fails | PGA) for the uncontrolled,
    passive and controlled structure, over θ draws and scaled records; lognormal fits."""
    from pathlib import Path

    from rbrc_cosim.analysis.fragility import fragility as run_fragility
    from rbrc_cosim.analysis.fragility import parse_intensities, plot, report
    from rbrc_cosim.cli.format import fragility_text
    from rbrc_cosim.io.records import save_dataset

    prob = problem_option(problem, fmu_timeout=fmu_timeout)
    a = parse_intensities(intensity)
    designs, labels = [], []
    for path in design_paths or [None]:
        p, ctl = controller_options(prob, controller, None if path else gains, path)
        designs.append(ctl)
        labels.append(f"{ctl.name} ({Path(path).stem})" if path else ctl.name)
    source = theta_value(theta, prob, "prior", "posterior") if prob.uncertain else "prior"
    recs = [r.strip() for r in records.split(",") if r.strip() and r.strip() != "none"]
    total = len(a) * (len(recs) + stochastic) * samples
    with bar("fragility", " run", total=total, quiet=as_json) as b:
        ds = run_fragility(prob, designs, labels, intensities=a, records=recs,
                           stochastic=stochastic, samples=samples, theta=source,
                           duration=duration, seed=seed,
                           workers=workers, scheduler=scheduler, progress=b.update)
    save_dataset(ds, out)
    if png:
        plot(ds, png)
    if rrd:
        from rbrc_cosim.io.view import write_fragility_rrd
        write_fragility_rrd(rrd, ds)
    r = report(ds)
    emit(r | {"out": out, "png": png, "rrd": rrd}, as_json, fragility_text(r, out, png, rrd))


@cli.command()
@click.argument("records", nargs=-1, required=True, type=click.Path())
@click.option("--out", required=True, type=OUTPUT, help="the picture (.png or .svg)")
@click.option("--quantities", help="a run record's quantities to show, comma-separated "
              "(default: all)")
@click.option("--problem", "problem_name", help="the records' problem: a posterior's actual "
              "values are marked (the posterior must be of this problem)")
def plot(records, out, quantities, problem_name):
    """A picture of a record: a run's time series, a posterior's pair plot, design records
    compared (give several), a fragility record's curves, a calibration's rank
    histograms."""
    from rbrc_cosim.analysis.plots import plot as draw
    problem = problem_option(problem_name) if problem_name else None
    names = [q.strip() for q in quantities.split(",")] if quantities else None
    path = draw(list(records), out, quantities=names, problem=problem)
    click.echo(f"written: {path}")
