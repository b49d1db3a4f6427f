"""``rbrc example``: the built-in problems."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import Group, cli
from rbrc_cosim.errors import ParameterError


@cli.group(cls=Group)
def example():
    """The built-in problems."""


@example.command("list")
def example_list():
    """List the built-in problems."""
    from rbrc_cosim.model.loading import builtin_names, load_problem
    for n in builtin_names():
        click.echo(f"{n:16s} {load_problem(n).title}")


@example.command("show")
@click.argument("name")
def example_show(name):
    """Print a built-in problem file (a start for your own)."""
    from rbrc_cosim.model.loading import builtin_text
    click.echo(builtin_text(name), nl=False)


@example.group("new", cls=Group)
def example_new():
    """Write a new problem file for your own building (to stdout)."""


@example_new.command("shear-building")
@click.option("--storeys", type=click.IntRange(1, 200), required=True)
@click.option("--frequency", type=float, default=2.0, show_default=True,
              help="first-mode frequency (Hz)")
@click.option("--damping", type=float, default=0.02, show_default=True,
              help="first-mode damping ratio")
@click.option("--mass-ratio", type=float, default=0.01, show_default=True,
              help="AMD mass over the building's")
@click.option("--cov-stiffness", type=float, default=0.05, show_default=True)
@click.option("--cov-damping", type=float, default=0.20, show_default=True)
@click.option("--drift-threshold", type=float,
              help="m (default 0.08 m / N: Example 1's 2 cm at four storeys)")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="seed of the actual structure's draw from the priors")
@click.option("--bare", "--no-amd", "no_amd", is_flag=True,
              help="the bare building, to identify from records: no AMD, actuator, "
              "controllers or quantities")
@click.option("--sensors", "sensor_kind", type=click.Choice(["displacement", "acceleration"]),
              default="displacement", show_default=True,
              help="what the sensors measure (accelerations absolute)")
@click.option("--floors", "sensor_floors", metavar="I,J,…",
              help="the floors with a sensor (default: the roof)")
def example_new_shear_building(storeys, frequency, damping, mass_ratio, cov_stiffness,
                               cov_damping, drift_threshold, seed, no_amd, sensor_kind,
                               sensor_floors):
    """A uniform N-storey shear building with an AMD and roof-feedback controllers (or,
    with --no-amd, without them: for identification)."""
    from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
    from rbrc_cosim.model.loading import parse_problem
    floors = None
    if sensor_floors:
        try:
            floors = tuple(int(x) for x in sensor_floors.split(","))
        except ValueError:
            raise ParameterError("floors", f"give floor numbers separated by commas, got "
                                 f"'{sensor_floors}'") from None
    text = shear_building_toml(ShearBuildingSpec(
        storeys, frequency, damping, mass_ratio, cov_stiffness, cov_damping,
        drift_threshold, seed=seed, amd=not no_amd, sensor_kind=sensor_kind,
        sensor_floors=floors))
    parse_problem(text, "generated")            # valid by construction; checked all the same
    click.echo(text)


@example_new.command("opensees-frame")
@click.option("--storeys", type=click.IntRange(1, 40), default=10, show_default=True)
@click.option("--bays", type=click.IntRange(1, 10), default=2, show_default=True)
def example_new_opensees_frame(storeys, bays):
    """An openseespy script of a plane moment frame, to try `rbrc import opensees` on (its
    header comment says which --group and --sensor fit it)."""
    from rbrc_cosim.model.generate import opensees_frame_script
    click.echo(opensees_frame_script(storeys, bays), nl=False)
