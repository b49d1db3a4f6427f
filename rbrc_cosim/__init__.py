"""rbrc-cosim: reliability-based robust control of uncertain structures.

Yuen & Beck (2003): choose output-feedback gains u[k] = Σ_p G_p z[k-p] (eq. 12) that
minimise the robust failure probability P(F|Θ) (eq. 25).

The package is layered; a module imports only from its own folder and the layers below
(``tests/test_layers.py`` checks it):

    errors, version  what every layer may raise or print; parallel: BLAS threads and
                     worker processes; scratch: the command's temporary folder
    executor, cost   a study's runs on Dask; its steps bounded before any work
    io               atomic writes, netCDF records, rerun recordings
    fmu              our FMUs: variable specifications and the reproducible build
    model            problem files, priors, the plant of eqs. 1-9, sensor and quantity kinds
    reliability      ZOH and closed loop (eqs. 10-19), Lyapunov (20-21), P(F|θ) (22-24),
                     P(F|Θ) (25-28), first passage
    designer         the Controller, the optimiser, design records
    cosim            the FMU co-simulation: binding, wiring, the stepping loop, run records
    identification   (top-level package) Bayesian updating from recorded runs
    analysis         validation by Monte Carlo, the AMD benchmark, loop stability
    demo             the whole loop of the paper
    cli              the ``rbrc`` command
"""

from rbrc_cosim.errors import ProblemError

# the Python verbs, one per command (issue 25), each imported on first use
VERBS = {
    "design": "rbrc_cosim.designer.optimiser",
    "design_classical": "rbrc_cosim.designer.lqg",
    "evaluate": "rbrc_cosim.designer.evaluation",
    "simulate": "rbrc_cosim.cosim.run",
    "identify": "identification.identify",
    "validate": "rbrc_cosim.analysis.validation",
    "validate_subset": "rbrc_cosim.analysis.subset_validation",
    "calibrate": "rbrc_cosim.analysis.calibration",
    "fragility": "rbrc_cosim.analysis.fragility",
    "benchmark": "rbrc_cosim.analysis.benchmark",
    "export_controller": "rbrc_cosim.cosim.controller_fmu",
    "select": "identification.selection",
    "redesign": "identification.redesign",
    "read_controller": "rbrc_cosim.designer.record",
    "import_opensees": "rbrc_cosim.designer.imported",
    "plot": "rbrc_cosim.analysis.plots",
    "Controller": "rbrc_cosim.designer.controller",
    "Emcee": "identification.settings",
    "Tmcmc": "identification.settings",
}

# names that do no numerical work of their own: given as they are
PLAIN = ("Controller", "read_controller", "Emcee", "Tmcmc")

__all__ = ["ProblemError", "Problem", "load_problem", "__version__", *VERBS]


def _computing(verb):
    """``verb`` run as the CLI runs its command (:func:`rbrc_cosim.parallel.computing`):
    BLAS on one thread and the worker processes for the duration of the call, the
    caller's own BLAS threads restored after it (threadpoolctl's limit is undone on
    exit), nothing changed when the call is already inside such a block."""
    import functools

    @functools.wraps(verb)
    def run(*args, **kwargs):
        from rbrc_cosim import parallel
        if parallel.active():
            return verb(*args, **kwargs)
        with parallel.computing():
            return verb(*args, **kwargs)
    return run


def __dir__():
    """The module's names and every verb: what a notebook's tab completion lists (they are
    imported on first use, so the module's own namespace lacks them until then). Type
    checkers read them from ``__init__.pyi``."""
    return sorted(set(globals()) | set(__all__))


def __getattr__(name):
    """``Problem``, ``load_problem`` and the verbs on first use: importing the package
    (and so every ``rbrc`` command, ``rbrc --version`` included) does not pay for pydantic
    and numpy."""
    if name == "Problem":
        from rbrc_cosim.model.problem import Problem
        return Problem
    if name == "load_problem":
        from rbrc_cosim.model.loading import load_problem
        return load_problem
    if name in VERBS:
        import importlib
        obj = getattr(importlib.import_module(VERBS[name]), name)
        return obj if name in PLAIN else _computing(obj)
    if name == "__version__":           # importlib.metadata: 40 ms
        from rbrc_cosim.version import __version__
        return __version__
    raise AttributeError(f"module 'rbrc_cosim' has no attribute {name!r}")
