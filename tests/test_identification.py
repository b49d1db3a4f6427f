"""Bayesian updating from co-simulated records (identification/)."""
import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from identification import identify, summary
from identification.data import load_data
from identification.likelihood import (Ambient, MeasuredExcitation, filter_riccati,
                                       lti_response, lti_response_fft)
from identification.posterior import load_posterior, posterior_draws, save_posterior
from rbrc_cosim.cli import cli
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.io.records import open_dataset, save_dataset

from .conftest import paper_gains
from identification.settings import Emcee

STIFFNESS = ["k_1", "k_2", "k_3", "k_4"]
DAMPING = ["c_1", "c_2", "c_3", "c_4"]


@pytest.fixture(scope="module")
def record(four_storey, tmp_path_factory):
    """20 s of white-noise shaking of the actual structure with C3 running (FMUs)."""
    ds = simulate(four_storey, Controller.of(four_storey, "C3", paper_gains(four_storey, "C3")),
                  "white", duration=20.0,
                  seed=0)
    return save_dataset(ds, tmp_path_factory.mktemp("id") / "run.nc")


@pytest.fixture(scope="module")
def posterior(four_storey, record):
    r = identify(four_storey, record, sampler=Emcee(walkers=32, steps=800, burn=200), seed=0)
    post, stats, chains = r.posterior, r.sample_stats, r.chains
    return post, stats, chains


def test_stiffnesses_recovered_from_measured_excitation(four_storey, posterior):
    """Each stiffness recovered within 4 posterior sd and 2 % of the actual value (this
    record's, not tuned; with the noise streams of 2026-12-16 k₂ lies 2.3 sd from its
    posterior mean, outside its 95 % interval, as one in twenty should)."""
    post, _, chains = posterior
    s = summary(post)
    for k in STIFFNESS:
        actual = four_storey.parameters[k].actual
        # recovery within 4 posterior sd: one record's 95 % intervals miss a calibrated
        # posterior's actual value 5 % of the time each (19 % for four); calibration
        # itself is the SBC tests' job (test_sampler_calibration.py, test_calibration.py)
        assert abs(s[k]["mean"] - actual) <= 4 * s[k]["sd"], (k, s[k], actual)
        assert s[k]["mean"] == pytest.approx(actual, rel=0.02)
    # the dampings are resolved too: 20 s is about 40 cycles of the first mode
    for k in DAMPING:
        actual = four_storey.parameters[k].actual
        # recovery within 4 posterior sd: one record's 95 % intervals miss a calibrated
        # posterior's actual value 5 % of the time each (19 % for four); calibration
        # itself is the SBC tests' job (test_sampler_calibration.py, test_calibration.py)
        assert abs(s[k]["mean"] - actual) <= 4 * s[k]["sd"], (k, s[k], actual)
    assert 0.15 < chains.acceptance_fraction.mean() < 0.7


def test_prediction_in_c_equals_the_numpy_recursion(four_storey, record):
    data = load_data(record, four_storey)
    lik = MeasuredExcitation(four_storey, data)
    th = np.array([[four_storey.parameters[n].actual for n in four_storey.uncertain]] * 2)
    th[1] *= 1.02
    a, b = lik.predict(th), lik.predict_by_recursion(th)
    assert np.abs(a - b).max() < 1e-10 * np.abs(b).max()
    # at the actual θ the residual is the sensors' noise (0.1 mm)
    np.testing.assert_allclose((a[0] - data.measurement).std(0), 1e-4, rtol=0.05)


@pytest.mark.parametrize("W", [5, 20])       # one system after another; interleaved
def test_state_space_stepping_in_c_equals_the_fft_convolution(W):
    """The C stepper against Markov parameters and an FFT (another route), for a batch of
    random stable systems of Example 1's sizes; an unstable system's rows turn NaN where
    its state overflows, and the other systems are untouched. Interleaved (the walkers
    in lock-step, W ≥ 8) it gives the per-system stepper's numbers to the bit."""
    from identification.likelihood import lti_response_per_system
    rng = np.random.default_rng(7)
    n, ni, no, K = 10, 5, 4, 1500
    A = rng.normal(size=(W, n, n))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max(-1)[:, None, None]
    B, C = rng.normal(size=(W, n, ni)), rng.normal(size=(W, no, n))
    u = rng.normal(size=(ni, K))
    a, b = lti_response(A, B, C, u), lti_response_fft(A, B, C, u)
    assert np.all(a[:, 0] == 0)                     # x[0] = 0
    assert np.abs(a - b).max() < 1e-12 * np.abs(b).max()
    A[2] *= 3.0                                     # spectral radius 2.9: overflows
    c = lti_response(A, B, C, u)
    assert np.isnan(c[2, -1]).all() and np.isfinite(c[2, :10]).all()
    np.testing.assert_array_equal(np.delete(c, 2, 0), np.delete(a, 2, 0))
    np.testing.assert_array_equal(c, lti_response_per_system(A, B, C, u))


def test_doubling_riccati_against_scipy(four_storey, record):
    from scipy.linalg import solve_discrete_are
    lik = Ambient(four_storey, load_data(record, four_storey))
    th = np.array([[four_storey.parameters[n].nominal for n in four_storey.uncertain]])
    d, L0 = lik.matrices(th)
    Q = 2 * np.pi / four_storey.dt * d.Bd @ np.swapaxes(d.Bd, -1, -2)
    P = filter_riccati(d.Ad, L0, Q, lik.R)[0]
    ref = solve_discrete_are(d.Ad[0].T, L0[0].T, Q[0] + 1e-14 * np.eye(10), lik.R)
    np.testing.assert_allclose(P, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())


def _kalman_by_hand(lik, th, P0):
    """ln p(D|θ) of the time-varying Kalman filter stepped over every sample, one system
    at a time: the route that shares nothing with the batched filter and its switch to
    the steady state."""
    d, L0 = lik.matrices(th)
    Q = 2 * np.pi / lik.problem.dt * d.Bd @ np.swapaxes(d.Bd, -1, -2)
    z, u = lik.data.measurement, lik.data.command_rows
    out = []
    for w in range(len(th)):
        A, C, Bc = d.Ad[w], L0[w], d.Bcd[w]
        P, x, ll = P0(A, Q[w]), np.zeros(A.shape[0]), 0.0
        for k in range(len(z)):
            S = C @ P @ C.T + lik.R
            Si = np.linalg.inv(S)
            G = A @ P @ C.T @ Si
            e = z[k] - C @ x
            ll -= 0.5 * (e @ Si @ e + np.linalg.slogdet(S)[1] + len(e) * np.log(2 * np.pi))
            x = A @ x + G @ e + Bc @ u[:, k]
            P = A @ P @ A.T + Q[w] - G @ S @ G.T
        out.append(ll)
    return np.array(out)


@pytest.mark.parametrize("at_rest", [True, False])
def test_the_ambient_likelihood_is_the_kalman_filter_from_the_records_start(
        four_storey, record, at_rest):
    """The innovations likelihood from the record's initial state: at rest (x = 0 known,
    P₀ = 0: a co-simulated record) or in stationary motion (P₀ the state's stationary
    covariance: an ambient record), the filter stepped until it is the steady-state one,
    which takes over; against the time-varying filter over every sample. (The stationary
    start's first update cancels most of P₀, so both routes round differently there.)"""
    import dataclasses

    import scipy.linalg

    from rbrc_cosim.model.priors import PriorSet
    data = dataclasses.replace(load_data(record, four_storey), at_rest=at_rest)
    data = dataclasses.replace(data, measurement=data.measurement[:600],
                               command=data.command[:600],
                               ground_acceleration=data.ground_acceleration[:600])
    lik = Ambient(four_storey, data)
    th = PriorSet(four_storey).sample(3, np.random.default_rng(2))
    P0 = ((lambda A, Q: np.zeros_like(A)) if at_rest
          else (lambda A, Q: scipy.linalg.solve_discrete_lyapunov(A, Q)))
    np.testing.assert_allclose(lik(th), _kalman_by_hand(lik, th, P0), rtol=0,
                               atol=1e-3 if at_rest else 0.05)


@pytest.mark.parametrize("at_rest", [True, False])
def test_the_filters_start_in_c_equals_numpy(four_storey, record, at_rest):
    """The time-varying filter's first steps, stepped in C, against the batched numpy
    route: the same number of steps, Σ e S⁻¹ e, Σ ln det S and x̂[M]."""
    from identification.likelihood import (stationary_covariance, transient_filter,
                                           transient_filter_numpy)
    from rbrc_cosim.model.priors import PriorSet
    lik = Ambient(four_storey, load_data(record, four_storey))
    th = PriorSet(four_storey).sample(5, np.random.default_rng(4))
    d, L0 = lik.matrices(th)
    Q = 2 * np.pi / four_storey.dt * d.Bd @ np.swapaxes(d.Bd, -1, -2)
    P = filter_riccati(d.Ad, L0, Q, lik.R)
    P0 = np.zeros_like(P) if at_rest else stationary_covariance(d.Ad, Q, np.ones(5, bool))
    args = (d.Ad, d.Bcd, L0, Q, lik.R, P0, P, lik.data.measurement, lik.data.command_rows)
    (M, q, ld, x), (M2, q2, ld2, x2) = transient_filter(*args), transient_filter_numpy(*args)
    assert M == M2 and 50 < M < len(lik.data.measurement)
    np.testing.assert_allclose(q, q2, rtol=1e-9)
    np.testing.assert_allclose(ld, ld2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(x, x2, rtol=0, atol=1e-9 * np.abs(x2).max())


def test_a_non_finite_theta_has_no_likelihood(four_storey, record):
    """−inf for a θ with an infinite or NaN entry (a standard coordinate far out), the
    other rows of the batch as on their own."""
    th = np.array([[four_storey.parameters[n].nominal for n in four_storey.uncertain]] * 3)
    th[1, 0], th[2, 3] = np.inf, np.nan
    for lik in (Ambient(four_storey, load_data(record, four_storey)),
                MeasuredExcitation(four_storey, load_data(record, four_storey))):
        ll = lik(th)
        assert ll[0] == lik(th[:1])[0] and np.isfinite(ll[0])
        assert np.all(ll[1:] == -np.inf)


def test_our_records_start_at_rest_and_a_labs_in_stationary_motion(four_storey, record,
                                                                   quake_record, tmp_path):
    from identification.lab import load_lab
    from rbrc_cosim.errors import ProblemError
    assert load_data(record, four_storey).at_rest
    path = _lab_file(quake_record, tmp_path)
    assert not load_lab(path, four_storey).at_rest
    mapping = path.with_suffix(".columns.toml")
    text = mapping.read_text()
    mapping.write_text('start = "rest"\n' + text)
    assert load_lab(path, four_storey).at_rest
    mapping.write_text('start = "moving"\n' + text)
    with pytest.raises(ProblemError, match='`start` = \'moving\'; allowed: "stationary", '
                                           '"rest"'):
        load_lab(path, four_storey)


def test_ambient_likelihood_recovers_stiffnesses_without_the_excitation(four_storey, record, tmp_path):
    ds = open_dataset(record).drop_vars("ground_acceleration")
    path = save_dataset(ds, tmp_path / "ambient.nc")
    post = identify(four_storey, path, likelihood="ambient",
                    sampler=Emcee(walkers=16, steps=500, burn=150), seed=1).posterior
    s = summary(post)
    for k in STIFFNESS:
        actual = four_storey.parameters[k].actual
        assert s[k]["mean"] == pytest.approx(actual, rel=0.02), (k, s[k])
        # recovery within 4 posterior sd: one record's 95 % intervals miss a calibrated
        # posterior's actual value 5 % of the time each (19 % for four); calibration
        # itself is the SBC tests' job (test_sampler_calibration.py, test_calibration.py)
        assert abs(s[k]["mean"] - actual) <= 4 * s[k]["sd"], (k, s[k], actual)
    with pytest.raises(Exception, match="ground_acceleration"):
        identify(four_storey, path, likelihood="measured", sampler=Emcee(walkers=16, steps=20))


def test_same_seed_same_posterior_and_resume_equals_uninterrupted(four_storey, record, tmp_path):
    a = identify(four_storey, record, sampler=Emcee(walkers=16, steps=60, burn=10),
                 seed=5).posterior
    b = identify(four_storey, record, sampler=Emcee(walkers=16, steps=60, burn=10),
                 seed=5).posterior
    for k in a.data_vars:
        np.testing.assert_array_equal(a[k].values, b[k].values)
    ck = tmp_path / "chain.h5"
    identify(four_storey, record, sampler=Emcee(walkers=16, steps=25, burn=10, checkpoint=ck),
             seed=5)  # "interrupted"
    c = identify(four_storey, record,
                 sampler=Emcee(walkers=16, steps=60, burn=10, checkpoint=ck), seed=5).posterior
    for k in a.data_vars:
        np.testing.assert_array_equal(a[k].values, c[k].values)


def test_posterior_layout_and_round_trip(four_storey, posterior, tmp_path):
    post, stats, _ = posterior
    assert post["k_1"].dims == ("chain", "draw")
    assert post.sizes["chain"] == 32
    assert {"lp", "accepted"} <= set(stats.data_vars)
    for a in ("prior", "data_sha256", "seed"):
        assert a in post.attrs
    path = tmp_path / "post.nc"
    save_posterior(path, post, stats)
    back = load_posterior(path, four_storey)
    xr.testing.assert_identical(back, post)
    assert "lp" in open_dataset(path, group="sample_stats")


def cli_run(*args):
    r = CliRunner().invoke(cli, list(args))
    return r.exit_code, r.output


def _edited(record, tmp_path, edit):
    ds = open_dataset(record)
    ds = edit(ds)
    return str(save_dataset(ds, tmp_path / "bad.nc"))


def _with_nan(ds):
    ds = ds.copy(deep=True)
    ds["measurement"][2, 100, 1] = np.nan
    return ds


def _other_problem(ds):
    ds = ds.copy()
    ds.attrs["problem"] = "amd-benchmark"
    return ds


@pytest.mark.parametrize("edit,words", [
    (_with_nan, ["measurement", "NaN", "t = 1"]),
    (lambda ds: ds.isel(time=slice(0, 50)), ["50 samples", "at least"]),
    (lambda ds: ds.drop_vars("command"), ["lacks", "command"]),
    (_other_problem, ["amd-benchmark", "four-storey"]),
])
def test_bad_data(record, tmp_path, edit, words):
    path = _edited(record, tmp_path, edit)
    code, out = cli_run("identify", path, "--problem", "four-storey", "--steps", "20",
                        "--walkers", "16", "--out", str(tmp_path / "p.nc"))
    assert code == 2, out
    for w in words:
        assert w in out, out


def test_identified_frequencies_are_the_actual_structure_s(four_storey, posterior):
    """The structure's undamped frequencies over the posterior (``rbrc identify`` prints
    them; a record's response peaks are compared with them) against scipy's generalised
    symmetric eigenproblem K φ = ω² M φ of the actual structure: within 1 % and within
    4 of their own posterior sds (the stiffnesses' own allowance above)."""
    from scipy.linalg import eigh
    from identification.identify import identified_frequencies
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.plant import structure_mck
    post, _, _ = posterior
    f = identified_frequencies(four_storey, post)
    M, _, K, _ = structure_mck(four_storey, parameter_values(four_storey, "actual"),
                               with_amd=False)
    actual = np.sqrt(eigh(K, M, eigvals_only=True)[:3]) / (2 * np.pi)
    mean, sd = np.array(f["hz_mean"]), np.array(f["hz_sd"])
    assert f["draws"] == 100 and np.all(sd > 0), f
    assert np.allclose(mean, actual, rtol=0.01), (mean, actual)
    assert np.all(np.abs(mean - actual) <= 4 * sd + 1e-9), (mean, sd, actual)


def test_identify_and_redesign_cli(record, tmp_path):
    post = tmp_path / "post.nc"
    code, out = cli_run("identify", str(record), "--problem", "four-storey", "--walkers", "16",
                        "--steps", "80", "--out", str(post))
    assert code == 0, out
    assert "identified frequencies (undamped, over 100 posterior draws):" in out, out
    code, out = cli_run("identify", str(record), "--problem", "four-storey", "--walkers", "16",
                        "--steps", "80", "--out", str(post), "--json")
    assert code == 0, out
    code, out = cli_run("redesign", "four-storey", "--posterior", str(post), "-c", "C2",
                        "--draws", "20", "--out", str(tmp_path / "d.nc"), "--json")
    assert code == 0, out
    import json
    d = json.loads(out)
    assert d["draws"] == 20 and 0 < d["pf_robust"] < 1 and len(d["gains"][0]) == 1
    code, out = cli_run("redesign", "four-storey", "--posterior", str(post), "-c", "C2",
                        "--method", "asymptotic", "--out", str(tmp_path / "a.nc"), "--json")
    assert code == 0, out
    a = json.loads(out)
    assert a["method"] == "asymptotic" and 0 < a["pf_robust"] < 1 and set(a["design_point"])
    assert open_dataset(tmp_path / "a.nc").attrs["over"] == "posterior gaussian"


def test_asymptotic_redesign_equals_the_draw_average(four_storey, posterior):
    """§3.2's route: eq. (28) over a Gaussian fitted to the posterior draws (in the prior's
    standard coordinates), against the average of P(F|θ) over 400 of the draws, at the
    paper's C3 gains and at the gains the asymptotic redesign chooses: within 5 %."""
    from rbrc_cosim.designer.optimiser import design, robust_model
    from rbrc_cosim.model.priors import FittedGaussian, PriorSet
    from rbrc_cosim.reliability.discrete import Layout
    from rbrc_cosim.reliability.robust import average
    post, _, _ = posterior
    names = four_storey.uncertain
    D = posterior_draws(post, names)
    density = FittedGaussian.fit(PriorSet(four_storey), D)
    m = robust_model(four_storey, Layout.of(four_storey, "C3"), density=density)
    d = design(four_storey, "C3", theta=density, starts=1)
    assert d.over == "posterior gaussian" and d.to_dict()["method"] == "asymptotic"
    for g in (paper_gains(four_storey, "C3"), d.gains):
        lap = m.laplace(g)
        avg = average(m.cond, g, posterior_draws(post, names, 400))
        assert lap.pf == pytest.approx(avg.pf, rel=0.05), (g, lap.pf, avg.pf)


def test_fitted_gaussian_is_the_prior_for_the_prior_draws(four_storey):
    """N(0, I) in standard coordinates is the prior itself: the same l(u), its gradient,
    and P(F|Θ); a Gaussian fitted to prior draws comes out near N(0, I)."""
    from rbrc_cosim.designer.optimiser import robust_model
    from rbrc_cosim.model.priors import FittedGaussian, PriorSet
    from rbrc_cosim.reliability.discrete import Layout
    prior = PriorSet(four_storey)
    n = len(prior)
    lay = Layout.of(four_storey, "C3")
    g = paper_gains(four_storey, "C3")
    a = robust_model(four_storey, lay)
    b = robust_model(four_storey, lay, density=FittedGaussian(prior, np.zeros(n), np.eye(n)))
    u = np.linspace(-0.5, 0.5, n)
    ia, ib = a.integrand(u, g), b.integrand(u, g)
    assert ia.l == pytest.approx(ib.l, rel=1e-12)
    assert np.allclose(ia.grad_u, ib.grad_u, rtol=1e-10, atol=0)
    assert a.laplace(g).pf == pytest.approx(b.laplace(g).pf, rel=1e-9)
    fit = FittedGaussian.fit(prior, prior.sample(20000, np.random.default_rng(3)))
    assert np.abs(fit.mean).max() < 0.05 and np.abs(fit.cov - np.eye(n)).max() < 0.05
    v = np.random.default_rng(4).normal(size=(3, n))
    assert np.allclose(fit.to_standard(fit.from_standard(v)), v)


def test_fitted_gaussian_bad_draws(four_storey):
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.model.priors import FittedGaussian, PriorSet
    prior = PriorSet(four_storey)
    n = len(prior)
    with pytest.raises(ProblemError, match="not determined"):
        FittedGaussian.fit(prior, prior.sample(n, np.random.default_rng(0)))
    same = np.repeat(prior.sample(1, np.random.default_rng(0)), 50, axis=0)
    with pytest.raises(ProblemError, match="singular"):
        FittedGaussian.fit(prior, same)


def _lab_file(record, folder, gap=(7.0, 7.5)):
    """The co-simulated record as a lab would write it: its own column names, the roof
    displacement in mm, the table's acceleration in g, a comma-separated file at 200 Hz
    (the 100 Hz record interpolated by a polyphase filter: band-limited, as a faster
    logger would have seen it) with a gap cut out of the displacement. Its mapping says
    the excitation was held over each step, as the co-simulation held it."""
    from scipy.signal import resample_poly
    ds = open_dataset(record).sel(case="controlled")
    t = np.arange(2 * ds.sizes["time"]) * 0.005
    ag = resample_poly(ds["ground_acceleration"].values, 2, 1) / 9.80665
    u = resample_poly(ds["command"].values, 2, 1)
    cols = {"t_s": t, "table_acc_g": ag, "valve": u}
    for i, s in enumerate(ds["sensor"].values.tolist()):
        cols[f"ch{i}_{s}"] = resample_poly(ds["measurement"].values[:, i], 2, 1) * 1e3
    first = f"ch0_{ds['sensor'].values.tolist()[0]}"
    cols[first][(t >= gap[0]) & (t < gap[1])] = np.nan
    lines = [",".join(cols)] + [",".join("" if not np.isfinite(v) else repr(float(v))
                                         for v in row) for row in zip(*cols.values())]
    path = folder / "lab.csv"
    path.write_text("\n".join(lines) + "\n")
    mapping = ['time = "t_s"', 'excitation = "held"', "[columns]",
               'ground_acceleration = { column = "table_acc_g", unit = "g" }',
               'command = "valve"']
    mapping += [f'{s} = {{ column = "ch{i}_{s}", unit = "mm" }}'
                for i, s in enumerate(ds["sensor"].values.tolist())]
    (folder / "lab.columns.toml").write_text("\n".join(mapping) + "\n")
    return path


@pytest.fixture(scope="module")
def quake_record(four_storey, tmp_path_factory):
    """20 s of El Centro (scaled by 0.3) on the actual structure with C3: a band-limited
    excitation, as a lab's would be (white noise sampled at 100 Hz reaches the Nyquist
    frequency, where no resampling can keep it: its round trip through 200 Hz loses 12 %
    of its RMS to the anti-aliasing filter)."""
    ds = simulate(four_storey, Controller.of(four_storey, "C3", paper_gains(four_storey, "C3")),
                  "elcentro", amplitude=0.3, duration=20.0, seed=0)
    return save_dataset(ds, tmp_path_factory.mktemp("quake") / "run.nc")


def test_lab_file_gives_the_record_s_posterior(four_storey, quake_record, tmp_path):
    """A lab's CSV (renamed columns, mm and g, 200 Hz for the 100 Hz problem, a 0.5 s gap)
    read through its column mapping: the same posterior as the record itself, each
    parameter's mean within half its posterior sd, and the sds within 25 %."""
    from identification.lab import load_lab
    path = _lab_file(quake_record, tmp_path)
    data = load_lab(path, four_storey)
    gap = ~data.valid[:, 0]
    assert 50 <= gap.sum() <= 80 and data.valid[:, 1:].all()     # 0.5 s, the filter's reach
    settings = dict(sampler=Emcee(walkers=24, steps=400, burn=100), seed=0)
    lab = summary(identify(four_storey, path, **settings).posterior)
    orig = summary(identify(four_storey, quake_record, **settings).posterior)
    for k in orig:
        assert abs(lab[k]["mean"] - orig[k]["mean"]) < orig[k]["sd"] / 2, (k, lab[k], orig[k])
        assert lab[k]["sd"] == pytest.approx(orig[k]["sd"], rel=0.25), (k, lab[k], orig[k])


@pytest.mark.parametrize("edit,words", [
    (lambda m: m.replace('"t_s"', '"time_s"'), ["no column", "time_s"]),
    (lambda m: m.replace('unit = "mm"', 'unit = "furlong"'), ["unit", "furlong", "mm"]),
    (lambda m: m + 'x_9 = "t_s"\n', ["x_9", "neither"]),
    (lambda m: m.replace('command = "valve"\n', ""), ["maps no column", "command"]),
    (lambda m: m.replace('command = "valve"', 'command = { column = "valve", scale = 0 }'),
     ["scale", "non-zero"]),
    (lambda m: m + "[[", ["not valid TOML"]),
    (lambda m: m.replace('excitation = "held"', 'excitation = "staircase"'),
     ["excitation", "staircase", '"sampled", "held"']),
])
def test_bad_column_mappings(record, tmp_path, edit, words):
    path = _lab_file(record, tmp_path)
    m = tmp_path / "lab.columns.toml"
    m.write_text(edit(m.read_text()))
    code, out = cli_run("identify", str(path), "--problem", "four-storey", "--steps", "20",
                        "--walkers", "16", "--out", str(tmp_path / "p.nc"))
    assert code == 2, out
    assert "Traceback" not in out
    for w in words:
        assert w in out, out


def test_lab_inputs_with_a_gap_and_ambient_with_gaps_are_refused(record, tmp_path):
    path = _lab_file(record, tmp_path)
    code, out = cli_run("identify", str(path), "--problem", "four-storey", "--likelihood",
                        "ambient", "--steps", "20", "--walkers", "16",
                        "--out", str(tmp_path / "p.nc"))
    assert code == 2 and "gaps" in out, out
    text = path.read_text().splitlines()
    cells = text[5].split(",")
    cells[1] = ""
    text[5] = ",".join(cells)
    path.write_text("\n".join(text) + "\n")
    code, out = cli_run("identify", str(path), "--problem", "four-storey", "--steps", "20",
                        "--walkers", "16", "--out", str(tmp_path / "p.nc"))
    assert code == 2 and "ground_acceleration" in out and "complete" in out, out


def test_two_records_multiply(four_storey, record, tmp_path):
    """Two copies of one record: the likelihood is the sum of the two (the same data twice
    is twice as informative)."""
    from identification.identify import read_record
    from identification.likelihood import MeasuredExcitation, Product
    from rbrc_cosim.model.priors import PriorSet
    d = read_record(record, four_storey)
    one = MeasuredExcitation(four_storey, d)
    both = Product([one, MeasuredExcitation(four_storey, d)])
    th = PriorSet(four_storey).sample(3, np.random.default_rng(0))
    assert np.allclose(both(th), 2 * one(th))


def test_lab_netcdf_reads_as_the_csv(four_storey, record, tmp_path):
    """The same lab data as a netCDF file (one variable per channel along its time
    coordinate) gives the same identification data as the CSV."""
    from identification.lab import _table, load_lab
    csv = _lab_file(record, tmp_path)
    table = _table(csv)
    ds = xr.Dataset({k: (("t_s",), v) for k, v in table.items() if k != "t_s"},
                    coords={"t_s": table["t_s"]})
    nc = tmp_path / "lab.nc"
    ds.to_netcdf(nc, engine="h5netcdf")
    (tmp_path / "lab.columns.toml").rename(tmp_path / "map.toml")
    a = load_lab(csv, four_storey, columns=tmp_path / "map.toml")
    b = load_lab(nc, four_storey, columns=tmp_path / "map.toml")
    assert np.array_equal(a.valid, b.valid)
    assert np.allclose(a.measurement, b.measurement, rtol=0, atol=1e-15)
    assert np.allclose(a.ground_acceleration, b.ground_acceleration, rtol=0, atol=1e-15)
    code, out = cli_run("identify", str(nc), "--problem", "four-storey", "--steps", "20",
                        "--walkers", "16", "--out", str(tmp_path / "p.nc"))
    assert code == 2 and "column mapping" in out, out      # no map beside it
