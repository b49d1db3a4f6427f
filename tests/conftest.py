import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (loaded before the limit below, so that it reaches both BLAS)
from threadpoolctl import threadpool_limits

from rbrc_cosim import load_problem
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.reliability.robust import RobustModel

# BLAS on one thread in every test process, as the package's own parallel work runs it
# (rbrc_cosim.parallel.computing): pytest-xdist runs a process per core, and OpenBLAS's
# threads spinning beside another process's cost the suite more than they ever gave (9.5
# min against 7.2 serially on two cores, the ambient-likelihood test 82 s against 5 s).
_BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")


@pytest.fixture(scope="session")
def four_storey():
    return load_problem("four-storey")


def models(problem, controller):
    layout = Layout.of(problem, controller)
    cond = ConditionalModel(problem, layout)
    return cond, RobustModel(cond, PriorSet(problem))


def paper_gains(problem, controller):
    return np.array(problem.controller_config(controller).paper_gains or [])
