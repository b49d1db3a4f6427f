"""Prediction-error models and the posterior predictive check (issue 24).

- The AR(1) marginal likelihood (coefficient and innovation sd integrated out in closed
  form) against brute-force quadrature over (a, ln s).
- A record whose measurements carry a strongly correlated error (an AR(1) process, ρ =
  0.97, 30 × the sensor noise): the white error model's predictive check fails on the
  residuals' autocorrelation (ρ(1) > 0.5) and its c_2 lies 3.2 posterior sd from the
  actual value; with ``--error-model ar:1`` the check passes and every θ lies within 3 sd.
  The sds change less than the errors' effective sample size (1/66 of N) suggests, and
  not all one way (k_1: 1.6 times the white model's, k_4: 0.93): most of the errors' power
  lies below 0.5 Hz, under the structure's 2–10 Hz where the information on θ is, and
  there the white model, spreading the same variance evenly, overstates it.
"""
import json

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from scipy import integrate

from identification.error_models import (ErrorModel, ar_log_likelihood,
                                         band_log_likelihood, parse_error_model)
from rbrc_cosim.cli import cli
from rbrc_cosim.errors import ParameterError


def test_the_ar1_marginal_against_quadrature():
    rng = np.random.default_rng(2)
    r1 = np.cumsum(rng.standard_normal(12)) * 0.1          # strongly correlated
    r2 = rng.standard_normal(12) * 0.3                      # white

    def brute(r):
        y, x = r[1:], r[:-1]

        def f(a, ls):                                       # ∫ N(y; a x, s²) da d(ln s)
            s = np.exp(ls)
            return np.exp(-0.5 * np.sum((y - a * x) ** 2) / s**2) * s ** -len(y)
        v, _ = integrate.dblquad(f, -8, 6, -15, 15, epsabs=0, epsrel=1e-10)
        return np.log(v)

    got = ar_log_likelihood(np.stack([r1, r2], 1)[:, None, :], 1)
    assert got[0] - got[1] == pytest.approx(brute(r1) - brute(r2), abs=1e-6)


def test_the_band_marginal_against_quadrature_and_the_definition_of_the_dft():
    """ln p = −N_f Σ_i ln Σ_f |R_i(f)|² against ∫ Π_f CN(R_f; 0, S) dS/S by quadrature,
    the coefficients R_f written out as Σ_k r[k] e^{−2πi jk/K} (no FFT)."""
    rng = np.random.default_rng(4)
    K, dt = 64, 0.01
    r1 = rng.standard_normal(K) * 0.2
    r2 = np.cumsum(rng.standard_normal(K)) * 0.05            # red
    em = parse_error_model("fft:10-30")
    bins = em.bins(K, dt)
    f = np.arange(K // 2 + 1) / (K * dt)
    assert np.array_equal(bins, np.flatnonzero((f >= 10) & (f <= 30)))

    def brute(r):
        k = np.arange(K)
        R = np.array([np.sum(r * np.exp(-2j * np.pi * j * k / K)) for j in bins])
        p2 = np.sum(np.abs(R) ** 2)
        n = len(bins)

        def g(ls):                                          # ∫ S^-n exp(-p2/S) d(ln S)
            return np.exp(-n * ls - p2 * np.exp(-ls) + n * np.log(p2 / n) + n)
        v, _ = integrate.quad(g, -30, 30, epsabs=0, epsrel=1e-11, limit=200)
        return np.log(v) - n * np.log(p2 / n) - n

    got = band_log_likelihood(np.stack([r1, r2], 1)[:, None, :], bins)
    assert got[0] - got[1] == pytest.approx(brute(r1) - brute(r2), abs=1e-7)


def test_the_band_over_every_inner_frequency_is_the_white_likelihood_by_parseval():
    """Over every frequency but 0 and Nyquist, Σ_f |R(f)|² = (K/2) Σ_k r² (Parseval, for a
    residual with no mean and no Nyquist component) and N_f = K/2 − 1: the band's ln p is
    the white one's, −(K/2) ln Σ r², up to a constant and the ratio (K/2 − 1)/(K/2)."""
    rng = np.random.default_rng(5)
    K, dt = 200, 0.01
    err = rng.standard_normal((K, 2, 3)) * np.array([0.1, 2.0])[None, :, None]
    k = np.arange(K)
    err -= err.mean(0)
    nyq = np.cos(np.pi * k)
    err -= nyq[:, None, None] * np.einsum("k,kow->ow", nyq, err) / K
    bins = ErrorModel(band=(1e-9, 49.999)).bins(K, dt)
    assert len(bins) == K // 2 - 1
    band = band_log_likelihood(err, bins)
    white = -(K / 2) * np.sum(np.log(np.einsum("kow,kow->ow", err, err)), 0)
    ratio = (K / 2 - 1) / (K / 2)
    assert np.allclose(np.diff(band), ratio * np.diff(white), rtol=1e-10)


@pytest.mark.parametrize("band, message", [((0.0, 60.0), "above the record's Nyquist"),
                                           ((10.0, 10.5), "holds 2 of the record's")])
def test_a_band_the_record_cannot_hold_is_refused(band, message):
    with pytest.raises(ValueError, match=message):
        ErrorModel(band=band).bins(200, 0.01)


@pytest.mark.parametrize("text, message", [
    ("ar:0", "1 to"), ("ar:x", "'white', 'ar:P'"), ("ar:99", "1 to 50"),
    ("red", "'white', 'ar:P' .* or 'fft:LOW-HIGH'"), ("fft:3-1", "0 ≤ LOW < HIGH"),
    ("fft:a-2", "LOW-HIGH in Hz"), ("fft:-1-2", "LOW-HIGH"), ("fft:1-inf", "0 ≤ LOW")])
def test_bad_error_models(text, message):
    with pytest.raises(ParameterError, match=message):
        parse_error_model(text)


@pytest.fixture(scope="module")
def coloured(tmp_path_factory):
    d = tmp_path_factory.mktemp("ar")
    run = d / "run.nc"
    r = CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                 "--seed", "4", "--duration", "20", "--out", str(run)])
    assert r.exit_code == 0, r.output
    ds = xr.load_dataset(run)
    rng = np.random.default_rng(9)
    z = ds["measurement"].values.copy()                    # (case, time, sensor)
    e = np.zeros(z.shape[-2:])
    for k in range(1, len(e)):
        e[k] = 0.97 * e[k - 1] + 3e-3 * 0.243 * rng.standard_normal(e.shape[1])
    z += e[None]
    ds["measurement"] = (ds["measurement"].dims, z, ds["measurement"].attrs)
    out = d / "coloured.nc"
    ds.to_netcdf(out)
    return out


def identify_json(path, *extra):
    r = CliRunner().invoke(cli, ["identify", str(path), "--problem", "four-storey",
                                 "--steps", "800", "--seed", "1", "--out",
                                 str(path.with_suffix(".post.nc")), "--json", *extra])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


@pytest.mark.slow
def test_a_correlated_error_is_caught_and_modelled(coloured):
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    white = identify_json(coloured)
    ar = identify_json(coloured, "--error-model", "ar:1")
    wc, ac = white["predictive_check"][0], ar["predictive_check"][0]
    assert not wc["passed"] and min(wc["autocorrelation_lag1"]) > 0.5
    assert any("--error-model ar" in w for w in white["warnings"])
    assert ac["passed"], ac
    for k in ("k_1", "k_2", "k_3", "k_4"):
        sa = ar["parameters"][k]["sd"]
        z = (ar["parameters"][k]["mean"] - p.parameters[k].actual) / sa
        assert abs(z) < 3, (k, z)


def test_the_cli_refuses_an_ar_model_for_the_ambient_likelihood(coloured, tmp_path):
    r = CliRunner().invoke(cli, ["identify", str(coloured), "--problem", "four-storey",
                                 "--likelihood", "ambient", "--error-model", "ar:1",
                                 "--out", str(tmp_path / "p.nc")])
    assert r.exit_code == 2 and "innovations are white" in r.output
    r = CliRunner().invoke(cli, ["identify", str(coloured), "--problem", "four-storey",
                                 "--error-model", "ar:0", "--out", str(tmp_path / "p.nc")])
    assert r.exit_code == 2 and "AR order" in r.output


def test_the_cli_refuses_an_fft_band_above_nyquist_or_for_the_ambient_likelihood(coloured,
                                                                                  tmp_path):
    for extra, message in ((["--error-model", "fft:1-80"], "above the record's Nyquist"),
                           (["--error-model", "fft:1-5", "--likelihood", "ambient"],
                            "fft:1-5 applies to --likelihood measured"),
                           (["--error-model", "fft:5-1"], "0 ≤ LOW < HIGH")):
        r = CliRunner().invoke(cli, ["identify", str(coloured), "--problem", "four-storey",
                                     *extra, "--out", str(tmp_path / "p.nc")])
        assert r.exit_code == 2 and message in r.output, r.output
        assert "Traceback" not in r.output and not (tmp_path / "p.nc").exists()
