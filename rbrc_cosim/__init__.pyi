"""Type stub of the package's front door: the verbs that ``__getattr__`` imports on
first use, for type checkers and IDEs (tests/test_front_door.py keeps it true)."""

from rbrc_cosim.errors import ProblemError as ProblemError
from rbrc_cosim.model.loading import load_problem as load_problem
from rbrc_cosim.model.problem import Problem as Problem
from rbrc_cosim.designer.optimiser import design as design
from rbrc_cosim.designer.lqg import design_classical as design_classical
from rbrc_cosim.designer.evaluation import evaluate as evaluate
from rbrc_cosim.cosim.run import simulate as simulate
from identification.identify import identify as identify
from rbrc_cosim.analysis.validation import validate as validate
from rbrc_cosim.analysis.subset_validation import validate_subset as validate_subset
from rbrc_cosim.analysis.calibration import calibrate as calibrate
from rbrc_cosim.analysis.fragility import fragility as fragility
from rbrc_cosim.analysis.benchmark import benchmark as benchmark
from rbrc_cosim.cosim.controller_fmu import export_controller as export_controller
from identification.selection import select as select
from identification.redesign import redesign as redesign
from rbrc_cosim.designer.record import read_controller as read_controller
from rbrc_cosim.designer.imported import import_opensees as import_opensees
from rbrc_cosim.analysis.plots import plot as plot
from rbrc_cosim.designer.controller import Controller as Controller
from identification.settings import Emcee as Emcee
from identification.settings import Tmcmc as Tmcmc

VERBS: dict[str, str]
PLAIN: tuple[str, ...]
__version__: str
__all__: list[str]

def __dir__() -> list[str]: ...
