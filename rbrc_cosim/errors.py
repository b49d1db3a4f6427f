"""Errors a user can fix: the CLI prints their message and exits with code 2."""


class ProblemError(ValueError):
    """Bad input: a problem file, an option, a record. The message says which field, what
    was given and what is allowed."""
