"""``rbrc identify``: Bayesian updating of θ from run records or a lab's own files (emcee, or transitional MCMC)."""

from __future__ import annotations

import sys

import click

from rbrc_cosim.cli.app import cli
from rbrc_cosim.cli.format import emit, identification_text, table
from rbrc_cosim.cli.options import (OUTPUT, Range, chain_steps_option, json_option,
                                    problem_option, seed_option)


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path())
@click.option("--problem", "problem_name", required=True, help="built-in name or TOML file")
@click.option("--likelihood", type=click.Choice(["measured", "ambient"]), default="measured",
              show_default=True)
@click.option("--walkers", type=click.IntRange(2, 10_000), default=32, show_default=True)
@click.option("--steps", type=click.IntRange(10, 10**7), default=2000, show_default=True)
@click.option("--burn", type=click.IntRange(0, None),
              help="burn-in steps, fewer than --steps (default: a quarter)")
@click.option("--case", default="controlled", show_default=True, help="which case of the record")
@click.option("--columns", type=click.Path(),
              help="column mapping (TOML) of a lab's own CSV or netCDF files (default: "
                   "NAME.columns.toml beside each)")
@click.option("--transient", type=Range(0, 1e6), default=0.0, show_default=True,
              help="seconds at the start of a lab's record left out of the likelihood (a "
                   "record that does not start at rest)")
@click.option("--error-model", default="white", show_default=True,
              help="the prediction error per channel: white; ar:P (an AR(P) process whose "
                   "coefficients and variance are integrated out; for a model that fits "
                   "only approximately); or fft:LOW-HIGH (the residuals' Fourier "
                   "coefficients in that band of Hz, white: what the model cannot "
                   "represent outside the band is left out)")
@click.option("--sampler", type=click.Choice(["emcee", "tmcmc"]), default="emcee",
              show_default=True, help="emcee's ensemble from the MAP point, or transitional "
              "MCMC from the prior (separated modes, and the log evidence)")
@click.option("--samples", type=click.IntRange(10, 10**6), default=1000, show_default=True,
              help="tmcmc: samples per stage")
@chain_steps_option
@click.option("--workers", type=click.IntRange(0, 256), default=0, show_default=True,
              help="tmcmc: Dask processes for the likelihood (the same numbers with any "
                   "number)")
@seed_option()
@click.option("--checkpoint", type=OUTPUT,
              help="HDF5 file to save the chain to and resume from")
@click.option("--out", required=True, type=OUTPUT, help="posterior (netCDF)")
@json_option
def identify(runs, problem_name, likelihood, walkers, steps, burn, case, columns, transient,
             error_model, sampler, samples, chain_steps, workers, seed, checkpoint, out,
             as_json):
    """Bayesian updating of θ from run records or a lab's own files (emcee); several
    records of one structure multiply their likelihoods."""
    from identification.identify import identify as run_identify
    from identification import save_posterior
    prob = problem_option(problem_name)
    from rbrc_cosim.cli.app import bar
    with bar("tmcmc", " stage", quiet=as_json or sampler != "tmcmc") as b:
        r = run_identify(prob, list(runs) if len(runs) > 1 else runs[0],
                         likelihood=likelihood, walkers=walkers, steps=steps, burn=burn,
                         seed=seed, checkpoint=checkpoint, case=case, columns=columns,
                         transient=transient,
                         show_progress=not as_json and sys.stderr.isatty(), sampler=sampler,
                         samples=samples, workers=workers, progress=b.update,
                         error_model=error_model, chain_steps=chain_steps)
    save_posterior(out, r.posterior, r.sample_stats)
    for w in r.chains.warnings:
        click.echo(f"warning: {w}", err=True)
    emit(r.to_dict() | {"out": out}, as_json, identification_text(r, walkers, steps, out))


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path())
@click.option("--problem", "problems", multiple=True, required=True,
              help="a candidate model class (built-in name or TOML file); give two or more")
@click.option("--likelihood", type=click.Choice(["measured", "ambient"]), default="measured",
              show_default=True)
@click.option("--samples", type=click.IntRange(10, 10**6), default=1000, show_default=True,
              help="TMCMC samples per stage, for each class")
@chain_steps_option
@click.option("--workers", type=click.IntRange(0, 256), default=0, show_default=True)
@click.option("--case", default="controlled", show_default=True, help="which case of the record")
@click.option("--columns", type=click.Path(), help="column mapping of a lab's own files")
@click.option("--error-model", default="white", show_default=True,
              help="white, ar:P or fft:LOW-HIGH, the same for every class (their evidences "
                   "are then of the same data)")
@seed_option()
@json_option
def select(runs, problems, likelihood, samples, chain_steps, workers, case, columns,
           error_model, seed, as_json):
    """Model class selection by the evidence (Beck & Yuen 2004): each class's log evidence
    by TMCMC, its posterior probability, data fit and information gain."""
    from identification.selection import select as run_select
    from rbrc_cosim.errors import ParameterError
    if len(problems) < 2:
        raise ParameterError("problem", f"give at least two classes (--problem A --problem "
                             f"B), got {len(problems)}")
    probs = [problem_option(p) for p in problems]
    from rbrc_cosim.cli.app import bar
    with bar("classes", " class", total=len(probs), quiet=as_json) as b:
        res = run_select(probs, list(runs) if len(runs) > 1 else runs[0],
                         likelihood=likelihood, samples=samples, seed=seed, workers=workers,
                         case=case, columns=columns, error_model=error_model,
                         progress=b.update, chain_steps=chain_steps)
    rows = [[c.name, c.log_evidence, c.log_evidence_se, c.probability, c.data_fit,
             c.information_gain, c.stages] for c in res]
    best = max(res, key=lambda c: c.log_evidence)
    text = (table(["class", "ln p(D|M)", "± s.e.", "P(M|D)", "data fit E[ln p(D|θ)]",
                   "information gain", "stages"], rows)
            + f"\n\nmost probable: {best.name} (P = {best.probability:.4g}; equal prior "
              "probabilities)")
    emit({"classes": [c.to_dict() for c in res], "most_probable": best.name}, as_json, text)
