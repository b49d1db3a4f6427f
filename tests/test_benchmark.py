"""The reconstructed AMD benchmark problem (groundwork for Example 2, issue 5)."""
import numpy as np
import pytest

from rbrc_cosim import load_problem
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.models import modal_properties, parameter_values, structure_mck


@pytest.fixture(scope="module")
def bench():
    return load_problem("amd-benchmark")


def test_frame_with_the_amd_locked_has_the_published_modes(bench):
    M, C, K, _ = structure_mck(bench, parameter_values(bench), with_amd=False)
    M = M.copy()
    M[2, 2] += bench.amd.mass_ratio * np.trace(M)     # the AMD's mass locked onto floor 3
    f, zeta = modal_properties(M, C, K)
    np.testing.assert_allclose(f, [5.81, 17.68, 28.53], rtol=0.005)
    np.testing.assert_allclose(zeta, [0.0033, 0.0023, 0.0030], rtol=0.005)


def test_evaluation_model_runs_with_delay_quantisation_saturation_and_anti_aliasing(bench):
    """May & Beck's published gains and ω_c (their units, not ours) in the co-simulation:
    the loop runs at 1 ms with the 0.2 ms delay, the D/A and A/D converters, saturation and
    the anti-aliasing stage, and its commands respect the converter's grid and limit."""
    c = bench.controller("MB")
    p = bench.with_values(c.paper_parameters)
    ds = simulate(p, "MB", c.paper_gains, "kanai-tajimi", duration=2.0, structure="nominal",
                  seed=1, cases=("controlled",))
    u = ds["command"].sel(case="controlled").values
    assert int(ds["diverged"].sel(case="controlled")) == 0
    assert np.abs(u).max() <= 3.0
    lsb = 6.0 / 2**12
    np.testing.assert_allclose(u / lsb, np.round(u / lsb), atol=1e-9)
    ag = ds["ground_acceleration"].values[200:]
    assert 0.05 * 9.81 < np.std(ag) < 0.2 * 9.81           # σ(ẍ_g) ≈ 0.12 g by eq. (31)
