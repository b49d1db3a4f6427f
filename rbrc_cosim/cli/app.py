"""The ``rbrc`` group and what every command shares: user errors (exit code 2, one line,
no traceback), internal errors (exit code 1, one line), and the mapping of a library
parameter named in an error to the command's own flag."""

from __future__ import annotations

import sys

import click

from rbrc_cosim.errors import ParameterError, ProblemError


class UserError(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.format_message()}", err=True)


def flag_message(e: ProblemError, ctx: click.Context | None) -> str:
    """The error's message, prefixed by the command's flag where it names a parameter the
    command has an option for (``walkers`` → ``--walkers``)."""
    if isinstance(e, ParameterError) and ctx is not None:
        for p in ctx.command.params:
            if isinstance(p, click.Option) and p.name == e.parameter:
                return f"{next(o for o in p.opts if o.startswith('--'))}: {e}"
    return str(e)


class Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ProblemError as e:
            sub = ctx.command.get_command(ctx, ctx.invoked_subcommand) \
                if ctx.invoked_subcommand else None
            inner = click.Context(sub, parent=ctx) if sub is not None else None
            raise UserError(flag_message(e, inner)) from None


@click.group(cls=Group)
@click.version_option(package_name="rbrc-cosim")
def cli():
    """Reliability-based robust control of uncertain structures (Yuen & Beck 2003)."""


def bar(desc: str, unit: str, total=None, quiet: bool = False):
    """A progress bar on stderr (none when printing JSON or not on a terminal)."""
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                disable=quiet or not sys.stderr.isatty())
