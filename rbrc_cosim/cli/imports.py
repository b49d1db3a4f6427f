"""``rbrc import``: an engineer's own model as a problem file."""

from __future__ import annotations

import json

import click

from rbrc_cosim.cli.app import Group, cli
from rbrc_cosim.cli.options import Range


@cli.group("import", cls=Group)
def import_():
    """Write a problem file from a model built in another tool."""


@import_.command("opensees")
@click.argument("script", type=click.Path(dir_okay=False))
@click.option("--group", "groups", multiple=True, metavar="NAME=TAGS",
              help="element tags (1-3,7) whose stiffness parameter NAME scales; repeat")
@click.option("--amd", help="the DOF label the AMD acts on (default: the top floor's, in "
              "the shaking direction)")
@click.option("--sensor", "sensors", multiple=True, metavar="LABEL",
              help="a displacement sensor's DOF label; repeat")
@click.option("--drift", "drifts", multiple=True, metavar="TOP[:BELOW]",
              help="a drift quantity between two DOF labels (default: up the first line of "
              "nodes); repeat")
@click.option("--ground", default="ux", show_default=True,
              help="the shaking direction (the end of a DOF label), or several, "
              "comma-separated (ux,uy: bidirectional)")
@click.option("--actuator", "actuators", multiple=True, metavar="NAME=LABEL[*COEF]+…",
              help="an active brace's location (b=2.ux+1.ux*-1), beside the AMD; repeat")
@click.option("--modes", type=click.IntRange(1, 50), default=6, show_default=True,
              help="frequencies to compare with OpenSees' eigen")
@click.option("--constraints", type=click.Choice(["transformation", "penalty", "plain",
              "lagrange"]), default="transformation", show_default=True,
              help="OpenSees' constraint handler that assembles M and K")
@click.option("--timeout", type=Range(0.1, 86400), default=60.0, show_default=True,
              help="seconds the script may take")
@click.option("--out", required=True, metavar="PREFIX",
              help="writes PREFIX.toml (the problem) and PREFIX-HASH.npz (the matrices, "
              "named by their content)")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def import_opensees_cmd(script, groups, amd, sensors, drifts, ground, actuators, modes,
                        constraints, timeout, out, as_json):
    """Import an openseespy model (run in a process of its own): M and K as OpenSees
    assembles them, a K_j per element group, DOF labels from its nodes."""
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.io.atomic import writable_problem
    from rbrc_cosim.errors import ParameterError
    from rbrc_cosim.designer.imported import import_opensees
    mapping = {}
    for g in groups:
        name, sep, tags = g.partition("=")
        if not sep or not name.strip() or not tags.strip():
            raise ParameterError("group", f"write a group as NAME=TAGS (k_1=1-3), got '{g}'")
        if name.strip() in mapping:
            raise ParameterError("group", f"group '{name.strip()}' is given twice")
        mapping[name.strip()] = tags.strip()
    import os
    target = out + ".toml"
    if os.path.exists(target) and not os.path.isfile(target):
        raise ProblemError(f"--out: '{target}' is not a regular file (the import writes a "
                           "pair of files, never into a FIFO or device)")
    why = writable_problem(target) if out else "a file prefix is needed, got ''"
    if why:
        raise ProblemError(f"--out: {why}")
    if os.path.isfile(script) and os.path.isfile(target) and os.path.samefile(script, target):
        raise ProblemError(f"--out: '{target}' is the script itself")
    directions = [g.strip() for g in ground.split(",")]
    if any(not g for g in directions) or len(set(directions)) != len(directions):
        raise ParameterError("ground", f"distinct directions, comma-separated (ux,uy), got "
                             f"'{ground}'")
    r = import_opensees(script, out, mapping, amd=amd, sensors=sensors, drifts=drifts,
                        ground=directions if len(directions) > 1 else directions[0],
                        modes=modes, timeout=timeout, actuators=actuators,
                        constraints=constraints)
    if as_json:
        click.echo(json.dumps(r.to_dict(), indent=2))
        return
    click.echo(f"imported {r.dofs} DOFs ({r.kept} with mass; the others are condensed out), "
               f"groups: {', '.join(r.groups) or 'none'}; AMD on {r.amd}")
    click.echo(f"{'mode':>4}  {'ours (Hz)':>14}  {'OpenSees (Hz)':>14}  {'rel. diff':>9}")
    for k, (a, b) in enumerate(zip(r.ours_hz, r.opensees_hz), start=1):
        click.echo(f"{k:4d}  {a:14.8g}  {b:14.8g}  {abs(a - b) / b:9.1e}")
    click.echo(f"written: {r.npz}, {r.toml}")
