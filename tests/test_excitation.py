"""Excitation samples: the designer's conventions and the shipped records."""
import math

import numpy as np
import pytest

from rbrc_cosim.cosim.excitation import ground_motion, parse_record, read_record
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.units import G
from rbrc_cosim.model.loading import builtin_text, parse_problem


def kanai_tajimi_problem(omega_g, zeta_g, dt):
    text = builtin_text("four-storey").replace("dt = 0.01 ", f"dt = {dt} ")
    start, end = text.index("[excitation]"), text.index("# Uncertain parameters")
    kt = f'[excitation]\nkind = "kanai-tajimi"\nomega_g = {omega_g}\nzeta_g = {zeta_g}\nS0 = "eq31"\n\n'
    return parse_problem(text[:start] + kt + text[end:], "kt")


def test_white_noise_variance_is_2pi_S0_over_dt(four_storey):
    gm = ground_motion(four_storey, parameter_values(four_storey), "white", 200_000,
                       np.random.default_rng(0))
    assert np.var(gm.values) == pytest.approx(2 * math.pi * 0.01 / 0.01, rel=0.01)


@pytest.mark.parametrize("omega_g,zeta_g", [(50.0, 0.5), (15.6, 0.3)])
def test_kanai_tajimi_sigma_is_0_12_g_by_eq31(omega_g, zeta_g):
    """Eq. (31) makes σ(ẍ_g) = √(0.015) g ≈ 0.1225 g for any ω_g, ζ_g: the integral of
    eq. (30), π S0 ω_g (1 + 4ζ_g²) / (2ζ_g), against the sample σ of a long sample."""
    p = kanai_tajimi_problem(omega_g, zeta_g, 0.001)
    gm = ground_motion(p, parameter_values(p), "kanai-tajimi", 400_000, np.random.default_rng(1))
    assert np.std(gm.values[2000:]) == pytest.approx(math.sqrt(0.015) * G, rel=0.03)


def test_records_resampled_and_scaled(four_storey):
    t, a, prov = read_record("elcentro")
    assert "El Centro" in prov and len(t) == 2502
    assert np.abs(a).max() == pytest.approx(3.417, abs=0.001)
    rng = np.random.default_rng(0)
    th = parameter_values(four_storey)
    gm = ground_motion(four_storey, th, "elcentro", None, rng)
    # each Δt holds the record's mean over it: the peak sample is averaged with its slopes
    assert 0.97 * 3.417 < np.abs(gm.values).max() <= 3.417
    assert "mean over it" in gm.resampling and "0.02 s" in gm.resampling
    # the velocity increment over the record (its integral) is kept exactly
    assert gm.values.sum() * 0.01 == pytest.approx(np.trapezoid(a, t), abs=1e-9)
    half = ground_motion(four_storey, th, "elcentro", None, rng, amplitude=0.5, time_scale=0.5)
    assert len(half.values) == pytest.approx(len(gm.values) / 2, abs=2)
    assert 0.9 * 3.417 / 2 < np.abs(half.values).max() <= 3.417 / 2
    hach = ground_motion(four_storey, th, "hachinohe", 1000, rng)
    assert len(hach.values) == 1000 and np.abs(hach.values).max() <= 2.251


def test_bad_records():
    with pytest.raises(ProblemError, match="non-finite"):
        parse_record("time_s,a\n0,0\n0.01,nan\n", "x.csv")
    with pytest.raises(ProblemError, match="increase"):
        parse_record("time_s,a\n0,0\n0,1\n", "x.csv")


@pytest.mark.parametrize("time_scale", [1.0, 0.3])
def test_held_record_matches_a_fine_step_reference(time_scale):
    """A 2.5 Hz, 2 % oscillator under El Centro: the response at k·Δt to the held
    step means (exact ZOH) against the exact response to the record's own linear
    interpolant (scipy's lsim, which is exact for piecewise-linear input) on a 1 ms grid
    that holds both the record's times and the control grid. At time scale 0.3 the record's step, 0.006 s,
    does not divide Δt = 0.01 s. Point samples, held, are the route this replaced: they lag
    by Δt/2 and alias."""
    from scipy import signal
    from rbrc_cosim.cosim.excitation import resample
    from rbrc_cosim.reliability.discrete import hold

    t, a, _ = read_record("elcentro")
    t = t * time_scale
    dt, n = 0.01, int(round(t[-1] / 0.01))
    w, z = 2 * np.pi * 2.5 / time_scale**0.5, 0.02
    A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
    B = np.array([[0.0], [-1.0]])
    grid = np.arange(n) * dt
    fine = np.arange(10 * n) * 0.001
    ref = signal.lsim((A, B, np.eye(2), np.zeros((2, 1))), np.interp(fine, t, a, right=0.0),
                      fine)[1][::10, 0]

    Ad, (Bd,) = hold(A, (B,), dt)

    def held_response(values):
        x, out = np.zeros(2), np.empty(n)
        for k in range(n):
            out[k] = x[0]
            x = Ad @ x + Bd[:, 0] * values[k]
        return out

    err = lambda y: np.sqrt(np.mean((y - ref) ** 2)) / np.sqrt(np.mean(ref**2))  # noqa: E731
    new = err(held_response(resample(t, a, dt, n)))
    old = err(held_response(np.interp(grid, t, a, left=0.0, right=0.0)))
    assert new < 0.01 and new < old / 5, (new, old)
