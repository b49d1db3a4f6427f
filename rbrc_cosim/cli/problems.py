"""``rbrc example``: the built-in problems."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import Group, cli
from rbrc_cosim.model.problem import builtin_names, builtin_text, load_problem


@cli.group(cls=Group)
def example():
    """The built-in problems."""


@example.command("list")
def example_list():
    """List the built-in problems."""
    for n in builtin_names():
        click.echo(f"{n:16s} {load_problem(n).title}")


@example.command("show")
@click.argument("name")
def example_show(name):
    """Print a built-in problem file (a start for your own)."""
    click.echo(builtin_text(name), nl=False)
