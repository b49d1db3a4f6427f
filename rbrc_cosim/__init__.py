"""rbrc-cosim: reliability-based robust control of uncertain structures.

Yuen & Beck (2003): choose output-feedback gains u[k] = Σ_p G_p z[k-p] (eq. 12) that
minimise the robust failure probability P(F|Θ) (eq. 25).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rbrc-cosim")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+source"

from .errors import ProblemError  # noqa: E402
from .problem import Problem, load_problem  # noqa: E402

__all__ = ["ProblemError", "Problem", "load_problem", "__version__"]
