import numpy as np
import pytest

from rbrc_cosim import load_problem
from rbrc_cosim.model.priors import PriorSet
from rbrc_cosim.reliability.conditional import ConditionalModel
from rbrc_cosim.reliability.discrete import Layout
from rbrc_cosim.reliability.robust import RobustModel


@pytest.fixture(scope="session")
def four_storey():
    return load_problem("four-storey")


def models(problem, controller):
    layout = Layout.of(problem, controller)
    cond = ConditionalModel(problem, layout)
    return cond, RobustModel(cond, PriorSet(problem))


def paper_gains(problem, controller):
    return np.array(problem.controller_config(controller).paper_gains or [])
