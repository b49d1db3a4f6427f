"""A laboratory's excitation is a sample of a continuous motion (identification/lab.py).

The discrete model (eq. 10) holds the ground acceleration over each step: exact for a
co-simulation, whose FMU is given a held input, but for an accelerometer's samples of a
band-limited motion a staircase that lags by Δt/2 and droops by sinc(fΔt). ``unhold``
replays the samples through the hold's inverse. Checked against a second route: scipy's
``lsim`` of the continuous frame (ẍ = −M⁻¹(Cẋ + Kx) − ag, absolute accelerations
−M⁻¹(Cẋ + Kx)), driven at a 16 times finer step by the band-limited interpolation of the
samples, then sampled at the model's Δt.
"""
import numpy as np
import pytest
from scipy import signal

from identification.data import Data
from identification.lab import load_lab, unhold
from identification.likelihood import MeasuredExcitation
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import structure_mck
from rbrc_cosim.model.loading import load_problem

from pathlib import Path

FRAME = Path(__file__).parent / "data" / "shaketable3" / "frame.toml"
FINE = 16


def _continuous_response(problem, ag, dt):
    """Absolute floor accelerations of the continuous frame at the samples' instants."""
    M, C, K, _ = structure_mck(problem, parameter_values(problem, "nominal"), with_amd=False)
    n = len(M)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    B = np.concatenate([np.zeros((n, 1)), -np.ones((n, 1))])
    Cy = np.hstack([-Mi @ K, -Mi @ C])
    fine = signal.resample_poly(ag, FINE, 1)                 # band-limited interpolation
    t = np.arange(len(fine)) * dt / FINE
    _, y, _ = signal.lsim((A, B, Cy, np.zeros((n, 1))), fine, t)
    return y[::FINE]


@pytest.fixture(scope="module")
def case():
    problem = load_problem(FRAME)
    dt = problem.dt
    rng = np.random.default_rng(1)
    k = 6000
    # a band-limited table motion: white noise low-passed at 25 Hz (the frame's three
    # modes, 3.7-10 Hz nominal, inside), tapered in from rest and out to rest
    ag = signal.sosfiltfilt(signal.butter(8, 25.0, fs=1 / dt, output="sos"),
                            rng.standard_normal(k))
    ag *= signal.windows.tukey(k, 0.1)
    return problem, dt, ag, _continuous_response(problem, ag, dt)


def _predict(problem, dt, ag):
    n = len(ag)
    data = Data(ag, np.zeros(n), np.zeros((n, 3)), ["a_1", "a_2", "a_3"], dt, "lab", "x",
                "test")
    model = MeasuredExcitation(problem, data)
    theta = np.array([[problem.parameters[p].nominal for p in model.names]])
    return model.predict(theta)[0]


def test_the_unheld_excitation_reproduces_the_continuous_response(case):
    """Held as sampled, the model's floor accelerations miss the continuous frame's by
    more than 10 % of their RMS (12-19 % here: the half-step lag at the frame's 10 Hz
    mode); replayed through the hold's inverse, by less than 0.5 % (0.09-0.18 %)."""
    problem, dt, ag, truth = case
    rms = np.sqrt(np.mean(truth ** 2, axis=0))
    err_held = np.sqrt(np.mean((_predict(problem, dt, ag) - truth) ** 2, axis=0)) / rms
    err_unheld = np.sqrt(np.mean((_predict(problem, dt, unhold(ag, dt)) - truth) ** 2,
                                 axis=0)) / rms
    assert np.all(err_held > 0.10), err_held
    assert np.all(err_unheld < 0.005), err_unheld


def test_a_mapping_says_how_its_excitation_was_made(tmp_path):
    """``excitation = "held"`` replays the samples as they are, the default ("sampled")
    through unhold; another word is one line naming the allowed ones."""
    problem = load_problem(FRAME)
    here = FRAME.parent
    (tmp_path / "run.csv").write_text((here / "flexible-northridge.csv").read_text())
    mapping = (here / "flexible-northridge.columns.toml").read_text()
    (tmp_path / "run.columns.toml").write_text(mapping)
    sampled = load_lab(tmp_path / "run.csv", problem)
    (tmp_path / "run.columns.toml").write_text('excitation = "held"\n' + mapping)
    held = load_lab(tmp_path / "run.csv", problem)
    assert np.allclose(sampled.ground_acceleration, unhold(held.ground_acceleration,
                                                           problem.dt))
    assert not np.allclose(sampled.ground_acceleration, held.ground_acceleration)
    (tmp_path / "run.columns.toml").write_text('excitation = "staircase"\n' + mapping)
    with pytest.raises(ProblemError, match='"sampled", "held"'):
        load_lab(tmp_path / "run.csv", problem)
