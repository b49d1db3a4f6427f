"""What several commands read from their options: the problem, and the controller
(--controller, --gains, --design), validated once into a Controller."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.io.atomic import writable_problem

if TYPE_CHECKING:       # the heavy layers load when a command runs, not when rbrc starts
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.problem import Problem


class Range(click.FloatRange):
    """A number within bounds, and finite: click's FloatRange lets NaN through (every
    comparison with it is false), so ``--timeout nan`` was taken as a timeout."""

    def convert(self, value, param, ctx):
        import math
        x = super().convert(value, param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return x


def problem_option(source: str, noise_std: float | None = None,
                   fmu_timeout: float | None = None) -> Problem:
    """The problem named by a command's PROBLEM argument, with --noise-std and
    --fmu-timeout applied."""
    from rbrc_cosim.model.loading import load_problem
    problem = load_problem(source).with_noise_std(noise_std)
    if fmu_timeout is None:
        return problem
    cosim = problem.cosim.model_copy(update={"fmu_timeout": fmu_timeout,
                                             "fmu_setup_timeout": fmu_timeout})
    return problem.model_copy(update={"cosim": cosim})


THETA_WORDS = ("nominal", "actual", "prior")


def theta_option(*allowed: str, default: str, what: str):
    """--theta: the θ a command uses, named by a word of ``allowed`` (``nominal``,
    ``actual``, ``prior``) or, where ``allowed`` has ``posterior``, a posterior file; read
    by :func:`theta_value` once the problem is known."""
    words = [a for a in allowed if a in THETA_WORDS]
    files = "posterior" in allowed
    text = ", ".join(words) + (", or a posterior file (.nc)" if files else "")
    return click.option("--theta", type=str if files else click.Choice(words),
                        default=default, show_default=True, help=f"{what}: {text}")


def theta_value(text: str, problem: Problem, *allowed: str):
    """The θ of a --theta option (:func:`rbrc_cosim.model.uncertainty.theta_of`, the one
    parser of the words and files), a ParameterError naming the allowed ones otherwise."""
    from rbrc_cosim.model import uncertainty as u
    kinds = {"nominal": u.Nominal, "actual": u.Actual, "prior": u.Prior,
             "posterior": u.Posterior}
    return u.theta_of(text, problem, tuple(kinds[a] for a in allowed))


def fmu_timeout_option(f):
    """--fmu-timeout: how long an isolated (foreign) FMU's call may take."""
    return click.option("--fmu-timeout", type=Range(0.001, 86400.0),
                        help="seconds any call of an FMU that is not ours may take before "
                        "its process is stopped (default: [cosim] fmu_timeout, 10 s per "
                        "step call, 60 s per set-up call)")(f)


def parse_gains(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise ParameterError("gains", f"give comma-separated numbers, got '{text}'") from None
    return vals


def controller_options(problem: Problem, name: str | None, gains: str | None,
                       design_path: str | None) -> tuple[Problem, Controller]:
    """The controller the options name, and the problem with its design parameters set:
    from --design (a design record), else --controller with --gains, the paper's gains,
    or zeros."""
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.designer.record import read_controller
    if design_path is not None:
        try:
            c = read_controller(design_path, problem, name)
        except ProblemError as e:
            raise ParameterError("design_path", str(e)) from None
    elif name is None and not problem.controllers:
        # a bare building (identification only): nothing feeds back
        from rbrc_cosim.reliability.discrete import Layout
        import numpy as np
        c = Controller("none", Layout.none(), np.zeros(0), {}, "zero")
    elif name is None:
        raise ProblemError("give --controller NAME (or --design FILE)")
    else:
        c = Controller.of(problem, name, None if gains is None else parse_gains(gains))
    return c.applied_to(problem), c


class SchedulerAddress(click.ParamType):
    """A Dask scheduler's address, checked when the command starts (an empty or malformed
    one is a slip, never "no scheduler")."""

    name = "address"

    def convert(self, value, param, ctx):
        from rbrc_cosim.executor import SCHEDULER
        if not SCHEDULER.match(value):
            self.fail(f"a Dask scheduler's address is tcp://HOST:PORT, got '{value}'",
                      param, ctx)
        return value


def dask_options(f):
    """--workers, --scheduler: where a command's independent runs go (Dask)."""
    f = click.option("--scheduler", type=SchedulerAddress(),
                     help="address of an existing Dask scheduler (tcp://host:port)")(f)
    return click.option("--workers", type=click.IntRange(0, 256), default=2,
                        show_default=True, help="processes of a Dask LocalCluster; 0 runs "
                        "serially in this process")(f)


def gain_options(f):
    """--controller, --gains, --design: the controller a command works with."""
    for opt in reversed([
            click.option("--controller", "-c", help="a controller configuration of the problem"),
            click.option("--gains", help="free gains, comma-separated, lag-major"),
            click.option("--design", "design_path", help="take the gains from a design record")]):
        f = opt(f)
    return f


class OutputFile(click.ParamType):
    """A file a command will write: checked writable when the command starts, before any
    work (io.atomic.writable_problem)."""

    name = "file"

    def convert(self, value, param, ctx):
        why = writable_problem(value)
        if why is not None:
            self.fail(why, param, ctx)
        _distinct(value, param, ctx)
        return str(value)


def _distinct(value, param, ctx) -> None:
    """Two outputs of one command must be two files (``--out sbc.nc --png sbc.nc`` would
    have the PNG overwrite the record)."""
    import os
    if ctx is None or param is None:
        return
    real = os.path.realpath(value)
    if os.path.exists(real) and not os.path.isfile(real):
        return                                     # /dev/null may take two outputs
    seen = ctx.meta.setdefault("rbrc.outputs", {})
    other = seen.get(real)
    if other is not None and other != param.name:
        raise click.BadParameter(f"'{value}' is also the {other_flag(ctx, other)} output; "
                                 "give each output a file of its own", ctx, param) \
            from None
    seen[real] = param.name


def other_flag(ctx, name: str) -> str:
    for p in ctx.command.params:
        if p.name == name:
            return next((o for o in p.opts if o.startswith("--")), name)
    return name


class OutputFolder(click.ParamType):
    """A folder a command will write its files into, checked like :class:`OutputFile`."""

    name = "folder"

    def convert(self, value, param, ctx):
        if Path(value).exists() and not Path(value).is_dir():
            self.fail(f"'{value}' exists and is not a folder", param, ctx)
        why = writable_problem(Path(value) / "probe")
        if why is not None:
            self.fail(why.replace(f"'{Path(value) / 'probe'}'", f"into '{value}'"), param, ctx)
        return str(value)


OUTPUT = OutputFile()
OUTPUT_FOLDER = OutputFolder()


MAX_SEED = 2**32 - 1


def seed_option(help: str = "seed: the same seed gives the same numbers"):
    return click.option("--seed", type=click.IntRange(0, MAX_SEED), default=0,
                        show_default=True, help=help)


def _chain_steps(f):
    return click.option("--chain-steps", type=click.IntRange(1, 100_000), default=20,
                        show_default=True,
                        help="tmcmc: Metropolis steps per sample and stage (more in many "
                             "dimensions: with 20, 20 parameters come out a few % narrow)")(f)


def _samples(help: str):
    return click.option("--samples", type=click.IntRange(10, 10**6), default=1000,
                        show_default=True, help=help)


def sampler_options(f):
    """The sampler and its settings (identify, calibrate): --sampler, emcee's --walkers,
    --steps, --burn, TMCMC's --samples, --chain-steps; :func:`sampler_of` makes the
    settings object of identification.settings from them."""
    for opt in reversed([
            click.option("--sampler", type=click.Choice(["emcee", "tmcmc"]),
                         default="emcee", show_default=True,
                         help="emcee's ensemble from the MAP point, or transitional MCMC "
                              "from the prior (separated modes, and the log evidence)"),
            click.option("--walkers", type=click.IntRange(2, 10_000), default=32,
                         show_default=True, help="emcee: chains of the ensemble"),
            click.option("--steps", type=click.IntRange(10, 10**7), default=2000,
                         show_default=True, help="emcee: steps of each chain"),
            click.option("--burn", type=click.IntRange(0, None),
                         help="emcee: burn-in steps, fewer than --steps (default: a "
                              "quarter)"),
            _samples("tmcmc: samples per stage"), _chain_steps]):
        f = opt(f)
    return f


def tmcmc_options(f):
    """TMCMC's settings alone (select: the evidence comes from TMCMC)."""
    return _samples("TMCMC samples per stage, for each class")(_chain_steps(f))


def sampler_of(params: dict, workers: int = 0, checkpoint=None):
    """The sampler a command's options name (:func:`sampler_options`), its settings
    checked: TMCMC's likelihood batches on ``workers`` processes; emcee's chain saved to
    ``checkpoint``."""
    from identification.settings import Emcee, Tmcmc
    if params.get("sampler", "tmcmc") == "tmcmc":
        if checkpoint is not None:
            raise ParameterError("checkpoint", "a TMCMC run is not checkpointed (its stages "
                                 "are not a chain); leave out --checkpoint")
        return Tmcmc(params["samples"], params["chain_steps"], workers)
    return Emcee(params["walkers"], params["steps"], params["burn"], checkpoint)


LIKELIHOODS = ("measured", "ambient")     # identification.identify.LIKELIHOODS' names


def likelihood_option(f):
    return click.option("--likelihood", type=click.Choice(LIKELIHOODS), default="measured",
                        show_default=True,
                        help="output error with the measured excitation, or the Kalman "
                             "filter's innovations without it (ambient vibration)")(f)


def error_model_option(help: str = "white, ar:P or fft:LOW-HIGH"):
    return click.option("--error-model", default="white", show_default=True, help=help)


def json_option(f):
    return click.option("--json", "as_json", is_flag=True, help="print JSON")(f)


def noise_option(f):
    return click.option("--noise-std", type=Range(0.0, 1e3),
                        help="override every sensor's noise std (its own units: m, m/s, "
                        "m/s²)")(f)
