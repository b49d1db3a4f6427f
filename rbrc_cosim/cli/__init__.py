"""The ``rbrc`` command line. User errors print one message and exit with code 2."""

from rbrc_cosim.cli.commands import cli, main

__all__ = ["cli", "main"]
