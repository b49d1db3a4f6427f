"""``rbrc evaluate``, ``rbrc design``, ``rbrc redesign``: the designer (eqs. 20-28)."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import bar, cli
from rbrc_cosim.cli.format import (classical_text, design_text, emit, evaluation_text,
                                   redesign_text)
from rbrc_cosim.cli.options import (OUTPUT, Range, controller_options, gain_options,
                                    json_option, noise_option, problem_option, seed_option,
                                    theta_option, theta_value)
from rbrc_cosim.errors import ParameterError


CRITERION_HELP = ("the first passage of P(F|θ): rice, Poisson out-crossings (eq. 24, the "
                  "paper's); vanmarcke, Vanmarcke's clumping correction on the discrete "
                  "loop's spectral moments, with exact gradients as well")


@cli.command()
@click.argument("problem")
@gain_options
@theta_option("nominal", "actual", default="nominal", what="θ for P(F|θ)")
@click.option("--first-passage", "first_passage", multiple=True,
              type=click.Choice(["rice", "vanmarcke", "discrete"]),
              help="P(F|θ) also by this route (repeatable): rice, Poisson out-crossings "
                   "(eq. 24); vanmarcke, its clumping correction; discrete, the exact first "
                   "passage of the discrete loop by --chains simulated chains")
@click.option("--chains", type=click.IntRange(100, 10**7), default=20000, show_default=True,
              help="--first-passage discrete: chains simulated")
@click.option("--check-draws", type=click.IntRange(0, 10**7), default=0, show_default=True,
              help="fresh prior draws on which eq. (28) is checked by plain Monte Carlo of "
                   "eq. (25), unstable loops counted as failures (4000 is a good start)")
@click.option("--criterion", type=click.Choice(["rice", "vanmarcke"]), default=None,
              help=CRITERION_HELP + "; default: the design record's (--design), else rice")
@seed_option("seed of --check-draws and of the discrete chains")
@noise_option
@json_option
def evaluate(problem, controller, gains, design_path, theta, first_passage, chains,
             check_draws, criterion, seed, noise_std, as_json):
    """Response statistics and failure probabilities of a controller (eqs. 20-28)."""
    from rbrc_cosim.designer.evaluation import evaluate as run_evaluate
    prob, ctl = controller_options(problem_option(problem, noise_std), controller, gains,
                                   design_path)
    if criterion is None:
        from rbrc_cosim.designer.record import recorded_criterion
        criterion = recorded_criterion(design_path) if design_path else "rice"
    r = run_evaluate(prob, ctl, theta_value(theta, prob, "nominal", "actual"),
                     check_draws=check_draws, first_passage=tuple(dict.fromkeys(first_passage)),
                     chains=chains, seed=seed, criterion=criterion)
    emit(r.to_dict(), as_json, evaluation_text(r))


@cli.command()
@click.argument("problem")
@click.option("--controller", "-c", required=True, help="a controller configuration")
@noise_option
@seed_option("seed of the random starts")
@click.option("--starts", type=click.IntRange(1, 50), default=3, show_default=True)
@click.option("--method", type=click.Choice(["reliability", "lqg", "h2"]),
              default="reliability", show_default=True,
              help="reliability: the gains of eq. (12) that minimise P(F|Θ); lqg, h2: the "
                   "controller python-control designs on the configuration's sensors (a "
                   "state-space controller), judged by P(F|Θ)")
@click.option("--weight", "weights", multiple=True, metavar="QUANTITY=W",
              help="lqg/h2: weight w on (q/β)² of a performance quantity (default 1 each)")
@click.option("--command-weight", type=Range(min=0.0), default=0.0, show_default=True,
              help="lqg/h2: weight ρ on u²")
@click.option("--tune", is_flag=True, help="lqg: choose the weights that minimise P(F|Θ) "
              "(Nelder–Mead from the given ones)")
@click.option("--iterations", type=click.IntRange(1, 10000), default=60, show_default=True,
              help="--tune: Nelder–Mead iterations at most")
@click.option("--integral", type=click.Choice(["laplace", "sampling", "sso"]),
              default="laplace", show_default=True,
              help="the route of P(F|Θ) the gains minimise: laplace, the asymptotic "
                   "expansion of eq. (28) (the paper's); sampling, the average of P(F|θ) "
                   "over --draws prior draws of --seed, the same for every gain (eq. 25; "
                   "an unstable loop at a draw counts as a failure); sso, stochastic "
                   "subset optimisation (Taflanidis & Beck 2008) of up to 6 gains over "
                   "the --box, then the sampling route from its final box")
@click.option("--box", type=Range(min=0.0, min_open=True), default=20.0, show_default=True,
              help="--integral sso: the box |g_i| ≤ BOX s_i searched, s_i the designer's "
                   "gain scale (0.1 ω₁² per unit of the sensor)")
@click.option("--draws", type=click.IntRange(10, 10**6), default=1000, show_default=True,
              help="prior draws of the sampled P(F|Θ) (eq. 25): --integral sampling, and "
                   "the weights --tune minimises")
@click.option("--check-draws", type=click.IntRange(0, 10**6), default=4000,
              show_default=True,
              help="fresh prior draws on which the final gains' P(F|Θ) is checked by plain "
                   "Monte Carlo (an unstable draw, or a claim beyond 3 s.e. and, for eq. "
                   "28, beyond 10 %, is a warning); 0: no check")
@click.option("--criterion", type=click.Choice(["rice", "vanmarcke"]), default="rice",
              show_default=True, help=CRITERION_HELP + " (the exact discrete first passage "
              "is sampled, without a gradient: check a design by it with `rbrc evaluate "
              "--first-passage discrete`)")
@click.option("--out", type=OUTPUT, help="write the design record (netCDF)")
@json_option
def design(problem, controller, noise_std, seed, starts, method, weights, command_weight,
           tune, iterations, integral, box, draws, check_draws, criterion, out, as_json):
    """Gains that minimise the robust failure probability P(F|Θ), or an LQG or H2
    controller on the same sensors."""
    from rbrc_cosim.designer.record import design_dataset
    from rbrc_cosim.io.records import save_dataset

    prob = problem_option(problem, noise_std)
    prob.controller_config(controller)
    if method != "reliability":
        from rbrc_cosim.designer.lqg import Weights, design_classical
        if tune and method != "lqg":
            raise ParameterError("tune", "only the LQG weights are tuned (--method lqg)")
        if criterion != "rice":
            raise ParameterError("criterion", "an LQG or H2 design is judged by eq. (24); "
                                 "--criterion vanmarcke belongs to --method reliability")
        w = Weights.of(prob, parse_weights(weights), command_weight)
        with bar(f"{method} {controller}", " eval", quiet=as_json) as b:
            d = design_classical(prob, controller, method, w, tune, iterations, draws,
                                 seed, progress=b.update)
        if out:
            save_dataset(design_dataset(d), out)
        emit(d.to_dict(), as_json, classical_text(d, out))
        return
    if weights or command_weight or tune:
        raise ParameterError("method", "--weight, --command-weight and --tune belong to "
                             "--method lqg or h2")
    from rbrc_cosim.designer.optimiser import design as run_design
    with bar(f"design {controller}", " eval", quiet=as_json) as b:
        d = run_design(prob, controller, starts=starts, seed=seed, integral=integral,
                       n_draws=draws, check_draws=check_draws, criterion=criterion,
                       box=box, progress=b.update)
    if out:
        save_dataset(design_dataset(d), out)
    emit(d.to_dict(), as_json, design_text(d, out))


def parse_weights(items) -> dict[str, float]:
    """QUANTITY=W pairs of --weight."""
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ParameterError("weight", f"give QUANTITY=W with W a number, got "
                                 f"'{item}'") from None
        if not eq:
            raise ParameterError("weight", f"give QUANTITY=W, got '{item}'")
    return out


@cli.command()
@click.argument("problem")
@click.option("--posterior", "posterior_path", required=True, type=click.Path())
@click.option("--controller", "-c", required=True)
@click.option("--method", type=click.Choice(["average", "asymptotic"]), default="average",
              show_default=True,
              help="average: P(F|θ) averaged over thinned posterior draws; asymptotic: eq. (28) "
                   "over a Gaussian fitted to all the draws in the prior's standard "
                   "coordinates")
@click.option("--draws", type=click.IntRange(2, 100000), default=200, show_default=True,
              help="thinned posterior draws to average P(F|θ) over (--method average)")
@click.option("--criterion", type=click.Choice(["rice", "vanmarcke"]), default="rice",
              show_default=True, help=CRITERION_HELP)
@seed_option()
@click.option("--out", required=True, type=OUTPUT)
@json_option
def redesign(problem, posterior_path, controller, method, draws, criterion, seed, out,
             as_json):
    """Re-optimise the gains under the posterior: P(F|D) averaged over posterior draws, or
    by eq. (28) over a Gaussian fitted to them."""
    from identification.redesign import redesign as run_redesign
    from rbrc_cosim.designer.record import design_dataset
    from rbrc_cosim.io.records import save_dataset

    prob = problem_option(problem)
    prob.controller_config(controller)
    with bar(f"redesign {controller}", " eval", quiet=as_json) as b:
        d = run_redesign(prob, controller, posterior_path, method=method, n_draws=draws,
                         seed=seed, criterion=criterion, progress=b.update)
    save_dataset(design_dataset(d), out)
    emit(d.to_dict(), as_json, redesign_text(d, out))
