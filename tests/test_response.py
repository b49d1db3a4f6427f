"""Eq. (20): Lyapunov σ against the sample σ of a long simulation of the same closed loop.

The simulation is an independent route: scipy's ZOH (``cont2discrete``) of the plant, the
controller u[k] = Σ G_p z[k-p] applied step by step with its own measurement history, and
Gaussian excitation and noise drawn from the stated Σ_w = 2πS0/Δt and Σ_n.
"""
import numpy as np
import pytest
from scipy.signal import cont2discrete

from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant

from .conftest import models, paper_gains


def simulate_sigma(problem, controller, gains, steps=40_000, chains=32, seed=1):
    plant = build_plant(problem, parameter_values(problem))
    n = plant.n
    B = np.hstack([plant.B, plant.Bc])
    Ad, Bd, *_ = cont2discrete((plant.A, B, np.eye(n), np.zeros((n, 2))), problem.dt,
                               method="zoh")
    Bw, Bu = Bd[:, :1], Bd[:, 1:]
    c = problem.controller_config(controller)
    L0 = np.vstack([plant.rows[s][0] for s in c.sensors]) if c.sensors else np.zeros((0, n))
    noise = np.array([problem.sensor(s).noise_std for s in c.sensors])
    n_p = max(c.lags) if c.lags else 0
    G = np.zeros((n_p + 1, len(c.sensors)))
    for j, p in enumerate(c.lags):
        G[p] = gains[j * len(c.sensors):(j + 1) * len(c.sensors)]
    names = [q.name for q in problem.quantities if q.kind == "drift"]
    P = np.vstack([plant.rows[k][0] for k in names])
    rng = np.random.default_rng(seed)
    sw = np.sqrt(2 * np.pi / problem.dt)
    v = np.zeros((n, chains))
    hist = [np.zeros((len(c.sensors), chains)) for _ in range(n_p + 1)]
    burn = 3000
    acc = np.zeros(len(names))
    for k in range(steps + burn):
        z = L0 @ v + noise[:, None] * rng.standard_normal((len(c.sensors), chains))
        hist = [z] + hist[:-1]
        u = sum(G[p] @ hist[p] for p in range(n_p + 1)) if c.sensors else np.zeros(chains)
        if k >= burn:
            acc += ((P @ v) ** 2).mean(1)
        v = Ad @ v + Bw * (sw * rng.standard_normal(chains)) + Bu * u
    return np.sqrt(acc / steps)


@pytest.mark.parametrize("controller", ["passive", "C3"])
def test_lyapunov_sigma_matches_long_simulation(four_storey, controller):
    gains = paper_gains(four_storey, controller)
    cond, _ = models(four_storey, controller)
    ev = cond.evaluate(cond.family.nominal_theta(), gains)
    sim = simulate_sigma(four_storey, controller, gains)    # 32 × 40 000 steps
    np.testing.assert_allclose(sim, ev.sigma[:4], rtol=0.03)


def test_unstable_closed_loop_is_a_result_not_an_exception(four_storey):
    cond, _ = models(four_storey, "C2")
    ev = cond.evaluate(cond.family.nominal_theta(), np.array([1e4]))
    assert not ev.stable and ev.pf == 1.0 and ev.spectral_radius >= 1.0


@pytest.mark.parametrize("n", [5, 18, 120])
def test_lyapunov_pair_against_scipy(n):
    """Both equations from one Schur form: residuals, and scipy's solver as a second route."""
    import scipy.linalg

    from rbrc_cosim.reliability.response import LyapunovPair
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    A *= 0.995 / np.abs(np.linalg.eigvals(A)).max()
    Q = rng.normal(size=(n, n))
    Q = Q @ Q.T
    W = rng.normal(size=(n, n))
    W = W + W.T
    s = LyapunovPair(A)
    X, L = s.forward(Q), s.adjoint(W)
    assert np.abs(X - A @ X @ A.T - Q).max() < 1e-10 * np.abs(X).max()
    assert np.abs(L - A.T @ L @ A - W).max() < 1e-10 * np.abs(L).max()
    ref = scipy.linalg.solve_discrete_lyapunov(A, Q, method="bilinear")
    np.testing.assert_allclose(X, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())


def test_a_stack_of_loops_keeps_its_stable_rows():
    """LyapunovPair.stack: a stable Φ, an unstable one and one with an eigenvalue at -1
    (Φ + I singular: the stack falls back to one row at a time); the stable rows' X
    against scipy, the radii against the eigenvalues; and one Φ's factors solving a stack
    of right-hand sides."""
    import scipy.linalg

    from rbrc_cosim.reliability.response import LyapunovPair
    rng = np.random.default_rng(3)
    n = 6
    base = rng.normal(size=(n, n))
    base *= 0.9 / np.abs(np.linalg.eigvals(base)).max()
    unstable = base * 1.5
    minus_one = np.diag([-1.0, 0.5, 0.2, 0.1, -0.3, 0.4])
    Q = rng.normal(size=(n, n))
    Q = Q @ Q.T
    for Phis, stable in ((np.stack([base, unstable, base.T]), [0, 2]),
                         (np.stack([unstable, base, minus_one]), [1])):
        pair, keep, radii = LyapunovPair.stack(Phis)
        assert keep.tolist() == stable
        expected = [1.0 if P is minus_one else np.abs(np.linalg.eigvals(P)).max()
                    for P in Phis]
        assert np.allclose(radii, expected, rtol=1e-10)
        X = pair.forward(np.stack([Q] * len(keep)))
        for x, r in zip(X, keep):
            ref = scipy.linalg.solve_discrete_lyapunov(Phis[r], Q)
            assert np.abs(x - ref).max() < 1e-9 * np.abs(ref).max()
    one = LyapunovPair(base)
    Ls = one.adjoint(np.stack([Q, 2 * Q, -Q]))
    assert np.allclose(Ls[1], 2 * Ls[0]) and np.allclose(Ls[2], -Ls[0])
    assert np.abs(Ls[0] - base.T @ Ls[0] @ base - Q).max() < 1e-10 * np.abs(Ls[0]).max()
