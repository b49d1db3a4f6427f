"""The MAP search that starts the emcee ensemble (identification.sampler.find_map).

A posterior with two maxima, the lower one on the path from the prior mean: the local
search from the prior mean alone stops there, and the screen of the prior finds the
higher one. On a posterior with one maximum the screen changes nothing.
"""
import numpy as np
from scipy.special import logsumexp

from identification.sampler import LogPosterior, _local_map, find_map, screen_points


class _StandardPrior:
    """θ = u: the prior N(0, I) itself."""

    def from_standard(self, u):
        return np.asarray(u, float)

    def logpdf(self, theta):
        return np.zeros(len(np.atleast_2d(theta)))


LOW, HIGH = np.array([0.7, 0.0]), np.array([-2.2, 0.3])


def two_peaks(theta):
    """ln L: a broad low peak beside the prior mean, a narrow one 12 nats higher at HIGH."""
    t = np.atleast_2d(theta)
    a = np.log(0.2) - np.sum((t - LOW) ** 2, 1) / (2 * 0.5**2)
    b = 12.0 - np.sum((t - HIGH) ** 2, 1) / (2 * 0.3**2)
    return logsumexp(np.stack([a, b]), axis=0)


def test_the_screen_finds_the_higher_maximum_the_local_search_misses():
    logpost = LogPosterior(two_peaks, _StandardPrior())
    local = _local_map(logpost, 2, np.zeros(2))
    assert np.linalg.norm(local.x - LOW) < 0.5          # the trap: the lower peak
    u, R = find_map(logpost, 2)
    exact = HIGH / 0.3**2 / (1 / 0.3**2 + 1)            # the peak times the prior N(0, I)
    assert np.allclose(u, exact, atol=1e-3), u
    assert logpost(u[None])[0] > -local.fun + 5
    # the Laplace covariance there is the narrow peak's, not the broad one's
    assert np.all(np.sqrt(np.diag(R @ R.T)) < 0.35)


def test_the_screen_leaves_a_single_maximum_alone():
    centre = np.array([0.4, -0.3, 1.1])
    logpost = LogPosterior(lambda t: -np.sum((np.atleast_2d(t) - centre) ** 2, 1) / 0.02,
                           _StandardPrior())
    u, _ = find_map(logpost, 3)
    exact = centre / 0.02 / (1 / 0.02 + 0.5)             # the Gaussian product's mean
    assert np.allclose(u, exact, atol=1e-4)
    pts = screen_points(3)
    assert pts.shape == (64, 3) and np.array_equal(pts, screen_points(3))   # fixed points
