"""The one failure criterion (analysis/failure.py) that validation, fragility and subset
simulation share: a crossing is |q| > b, a non-finite sample is one, a threshold exactly
met is not; the peak ratio is above 1 exactly where a first crossing exists."""
import numpy as np
import pytest

from rbrc_cosim.reliability.failure import crossed, failed, first_crossing, peak_ratio


def test_the_first_crossing_and_the_peak_ratio_agree_on_random_series():
    rng = np.random.default_rng(3)
    for _ in range(500):
        x = rng.standard_normal(rng.integers(1, 50))
        b = float(rng.uniform(0.5, 3.0))
        t = first_crossing(x, b, 0.01)
        r = peak_ratio(x, b)
        assert np.isnan(t) == (r <= 1.0)
        if not np.isnan(t):        # against a plain loop
            k = next(i for i, v in enumerate(x) if abs(v) > b)
            assert t == pytest.approx(k * 0.01)


@pytest.mark.parametrize("x, ratio, first", [
    ([0.5, -1.0, 0.2], 1.0, np.nan),             # met, not crossed
    ([0.5, -1.5, 0.2], 1.5, 0.01),
    ([0.1, np.nan, 0.1], np.inf, 0.01),          # a diverged run failed
    ([0.1, 0.2, -np.inf], np.inf, 0.02),
])
def test_edges(x, ratio, first):
    assert peak_ratio(np.array(x), 1.0) == ratio
    got = first_crossing(np.array(x), 1.0, 0.01)
    assert (np.isnan(got) and np.isnan(first)) or got == pytest.approx(first)
    assert failed([ratio]) == (ratio > 1.0)
    assert crossed(np.array(x), 1.0).any() == (ratio > 1.0)


def test_a_quantity_a_case_lacks_does_not_fail_it():
    assert failed([np.nan, 0.3]) is False and failed([np.nan, 1.2]) is True
    assert np.isnan(peak_ratio(np.array([]), 1.0))
