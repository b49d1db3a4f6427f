"""The ``rbrc`` command line: one module per command group (:mod:`.problems`,
:mod:`.designer`, :mod:`.cosim`, :mod:`.export`, :mod:`.identify`, :mod:`.analysis`, :mod:`.demo`), the
options they share (:mod:`.options`) and the formatting of their results
(:mod:`.format`). User errors print one message and exit with code 2."""

from rbrc_cosim.cli import (analysis, cosim, demo, designer, export, identify,  # noqa: F401
                            imports, problems)
from rbrc_cosim.cli.app import cli, handle_sigterm


def main():
    from rbrc_cosim.parallel import pin_blas_threads
    pin_blas_threads()
    handle_sigterm()
    cli(prog_name="rbrc")


__all__ = ["cli", "main"]
