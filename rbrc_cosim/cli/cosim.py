"""``rbrc simulate``, ``rbrc fmus build``, ``rbrc view``: the FMU co-simulation."""

from __future__ import annotations

import sys

import click

from rbrc_cosim.cli.app import Group, UserError, bar, cli
from rbrc_cosim.cli.format import emit, run_text
from rbrc_cosim.cli.options import (OUTPUT, OUTPUT_FOLDER, controller_options,
                                    fmu_timeout_option, gain_options, json_option,
                                    noise_option, problem_option, seed_option)
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.fmu.specs import MAX_STOREYS
from rbrc_cosim.model.which import WHICH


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
@click.option("--structure", type=click.Choice(WHICH), default="actual", show_default=True,
              help="the structure's parameters")
@noise_option
@seed_option()
@click.option("--structure-fmu", type=click.Path(), help="use this structure FMU (with AMD)")
@click.option("--actuator-fmu", type=click.Path(), help="use this actuator FMU")
@click.option("--out", required=True, type=OUTPUT, help="run record (netCDF)")
@click.option("--rrd", type=OUTPUT, help="also write a rerun recording")
@fmu_timeout_option
@json_option
def simulate(problem, controller, gains, design_path, excitation, duration, amplitude,
             time_scale, structure, noise_std, seed, structure_fmu, actuator_fmu, out, rrd,
             fmu_timeout, as_json):
    """Closed-loop co-simulation of the FMUs: uncontrolled, passive and controlled cases."""
    from rbrc_cosim.analysis.run_report import RunReport
    from rbrc_cosim.cosim.run import simulate as run_simulation
    from rbrc_cosim.io.records import save_dataset

    prob, ctl = controller_options(problem_option(problem, noise_std, fmu_timeout),
                                   controller, gains, design_path)
    fmus = {k: v for k, v in (("structure", structure_fmu), ("actuator", actuator_fmu)) if v}
    with bar("co-simulation", " case", total=3, quiet=as_json) as b:
        ds = run_simulation(prob, ctl, excitation, duration=duration, structure=structure,
                            seed=seed, amplitude=amplitude, time_scale=time_scale, fmus=fmus,
                            progress=b.update)
    save_dataset(ds, out)
    if rrd:
        from rbrc_cosim.io.view import write_rrd
        write_rrd(rrd, ds, [q.name for q in prob.quantities])
    r = RunReport.of(prob, ctl, ds, excitation=excitation, structure=structure, seed=seed)
    emit(r.to_dict() | {"out": out, "rrd": rrd}, as_json, run_text(r, out, rrd))
    if r.diverged:
        raise UserError(r.divergence() + f" (the record so far is saved in {out}, marked "
                        "diverged)")


@cli.group(cls=Group)
def fmus():
    """The FMUs built from our C sources."""


@fmus.command("build")
@click.option("--storeys", default="4,3", show_default=True,
              help="shear-building sizes to build, comma-separated")
@click.option("--out", "out_dir", type=OUTPUT_FOLDER,
              help="write the FMUs here instead of the cache")
def fmus_build(storeys, out_dir):
    """Build (or find in the cache) every FMU, validate each, print path and sha256."""
    import fmpy.validation

    from rbrc_cosim.fmu.build import build_all, sha256
    try:
        sizes = tuple(int(x) for x in storeys.split(","))
    except ValueError:
        raise ParameterError("storeys", f"give comma-separated integers, got '{storeys}'") \
            from None
    bad = [n for n in sizes if not 1 <= n <= MAX_STOREYS]
    if bad:
        raise ParameterError("storeys", f"a building has 1 to {MAX_STOREYS} storeys, got {bad}")
    for path in build_all(sizes, out_dir):
        problems = fmpy.validation.validate_fmu(str(path))
        status = "valid" if not problems else "INVALID: " + "; ".join(problems)
        click.echo(f"{path}  sha256 {sha256(path)[:16]}…  {status}")


@cli.command()
@click.argument("rrd", type=click.Path())
@click.option("--web", is_flag=True, help="serve rerun's web viewer on localhost and print "
              "its URL (for a machine without a display), until Ctrl-C")
@click.option("--port", type=click.IntRange(1024, 65535), default=9090, show_default=True,
              help="--web: the web viewer's HTTP port")
@click.option("--grpc-port", type=click.IntRange(1024, 65535), default=9876,
              show_default=True, help="--web: the port of the recording's gRPC relay")
def view(rrd, web, port, grpc_port):
    """Open a rerun recording in the viewer (a window, or --web in a browser)."""
    from rbrc_cosim.io.view import open_viewer
    sys.exit(open_viewer(rrd, web=web, port=port, grpc_port=grpc_port,
                         say=lambda line: click.echo(line)))
