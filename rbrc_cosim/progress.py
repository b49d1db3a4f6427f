"""Progress of long work: a library function that takes ``progress`` calls it with the
number of units of work just done (``progress(1)`` after each objective evaluation, case,
or chunk); the CLI passes a progress bar's ``update``."""

from typing import Callable

Progress = Callable[[int], None]
