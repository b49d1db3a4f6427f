"""Errors a user can fix: the CLI prints their message and exits with code 2."""


class ProblemError(ValueError):
    """Bad input: a problem file, an option, a record. The message says which field, what
    was given and what is allowed."""


class ParameterError(ProblemError):
    """A bad value of a library function's parameter. The message speaks of the parameter
    (``walkers``), not of a command-line flag: the CLI names its own flag
    (``--walkers``) through :attr:`parameter`."""

    def __init__(self, parameter: str, message: str):
        super().__init__(message)
        self.parameter = parameter
