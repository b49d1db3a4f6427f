"""``rbrc identify``: Bayesian updating of θ from run records or a lab's own files (emcee, or transitional MCMC)."""

from __future__ import annotations

import sys

import click

from rbrc_cosim.cli.app import cli
from rbrc_cosim.cli.format import emit, identification_text, table
from rbrc_cosim.cli.options import (OUTPUT, Range, error_model_option, json_option,
                                    likelihood_option, problem_option, sampler_of,
                                    sampler_options, seed_option, tmcmc_options)


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path())
@click.option("--problem", "problem_name", required=True, help="built-in name or TOML file")
@likelihood_option
@click.option("--case", default="controlled", show_default=True, help="which case of the record")
@click.option("--columns", type=click.Path(),
              help="column mapping (TOML) of a lab's own CSV or netCDF files (default: "
                   "NAME.columns.toml beside each)")
@click.option("--transient", type=Range(0, 1e6), default=0.0, show_default=True,
              help="seconds at the start of a lab's record left out of the likelihood (a "
                   "record that does not start at rest)")
@error_model_option(
    "the prediction error per channel: white; ar:P (an AR(P) process whose coefficients "
    "and variance are integrated out; for a model that fits only approximately); or "
    "fft:LOW-HIGH (the residuals' Fourier coefficients in that band of Hz, white: what "
    "the model cannot represent outside the band is left out)")
@sampler_options
@click.option("--workers", type=click.IntRange(0, 256), default=0, show_default=True,
              help="tmcmc: Dask processes for the likelihood (the same numbers with any "
                   "number)")
@seed_option()
@click.option("--checkpoint", type=OUTPUT,
              help="HDF5 file to save the chain to and resume from")
@click.option("--out", required=True, type=OUTPUT, help="posterior (netCDF)")
@json_option
@click.pass_context
def identify(ctx, runs, problem_name, likelihood, case, columns, transient, error_model,
             sampler, walkers, steps, burn, samples, chain_steps, workers, seed, checkpoint,
             out, as_json):
    """Bayesian updating of θ from run records or a lab's own files (emcee); several
    records of one structure multiply their likelihoods."""
    from identification.identify import identify as run_identify
    from identification import save_posterior
    prob = problem_option(problem_name)
    settings = sampler_of(ctx.params, workers, checkpoint)
    from rbrc_cosim.cli.app import bar
    with bar("tmcmc", " stage", quiet=as_json or sampler != "tmcmc") as b:
        r = run_identify(prob, list(runs) if len(runs) > 1 else runs[0], sampler=settings,
                         likelihood=likelihood, seed=seed, case=case, columns=columns,
                         transient=transient, error_model=error_model,
                         show_progress=not as_json and sys.stderr.isatty(),
                         progress=b.update)
    save_posterior(out, r.posterior, r.sample_stats)
    for w in r.chains.warnings:
        click.echo(f"warning: {w}", err=True)
    emit(r.to_dict() | {"out": out}, as_json, identification_text(r, walkers, steps, out))


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path())
@click.option("--problem", "problems", multiple=True, required=True,
              help="a candidate model class (built-in name or TOML file); give two or more")
@likelihood_option
@tmcmc_options
@click.option("--workers", type=click.IntRange(0, 256), default=0, show_default=True)
@click.option("--case", default="controlled", show_default=True, help="which case of the record")
@click.option("--columns", type=click.Path(), help="column mapping of a lab's own files")
@error_model_option("white, ar:P or fft:LOW-HIGH, the same for every class (their "
                    "evidences are then of the same data)")
@seed_option()
@json_option
@click.pass_context
def select(ctx, runs, problems, likelihood, samples, chain_steps, workers, case, columns,
           error_model, seed, as_json):
    """Model class selection by the evidence (Beck & Yuen 2004): each class's log evidence
    by TMCMC, its posterior probability, data fit and information gain."""
    from identification.selection import select as run_select
    from rbrc_cosim.errors import ParameterError
    if len(problems) < 2:
        raise ParameterError("problem", f"give at least two classes (--problem A --problem "
                             f"B), got {len(problems)}")
    probs = [problem_option(p) for p in problems]
    settings = sampler_of(ctx.params, workers)
    from rbrc_cosim.cli.app import bar
    with bar("classes", " class", total=len(probs), quiet=as_json) as b:
        res = run_select(probs, list(runs) if len(runs) > 1 else runs[0],
                         likelihood=likelihood, sampler=settings, seed=seed, case=case,
                         columns=columns, error_model=error_model, progress=b.update)
    rows = [[c.name, c.log_evidence, c.log_evidence_se, c.probability, c.data_fit,
             c.information_gain, c.stages] for c in res]
    best = max(res, key=lambda c: c.log_evidence)
    text = (table(["class", "ln p(D|M)", "± s.e.", "P(M|D)", "data fit E[ln p(D|θ)]",
                   "information gain", "stages"], rows)
            + f"\n\nmost probable: {best.name} (P = {best.probability:.4g}; equal prior "
              "probabilities)")
    emit({"classes": [c.to_dict() for c in res], "most_probable": best.name}, as_json, text)
