"""rbrc fragility: the lognormal maximum-likelihood fit against data drawn from a known
curve (its standard errors against the spread over repeated data sets), and the command
end to end on the hysteretic Example 1, the same for 0 and 1 Dask workers."""
import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import special

from rbrc_cosim.analysis.fragility import curve_and_band, fit_lognormal, parse_intensities
from rbrc_cosim.cli import cli
from rbrc_cosim.io.records import open_dataset


def synthetic(rng, median=0.4, beta=0.35, per=40):
    a = np.repeat(np.linspace(0.1, 1.2, 12), per)
    y = rng.random(a.size) < special.ndtr(np.log(a / median) / beta)
    return a, y


def test_lognormal_fit_recovers_a_known_curve_with_honest_standard_errors():
    rng = np.random.default_rng(0)
    fits = [fit_lognormal(*synthetic(rng)) for _ in range(150)]
    ln_m = np.log([f["median"] for f in fits])
    ln_b = np.log([f["beta"] for f in fits])
    assert abs(np.mean(ln_m) - np.log(0.4)) < 3 * np.std(ln_m) / np.sqrt(150)
    assert abs(np.mean(ln_b) - np.log(0.35)) < 0.05                  # MLE bias is small
    # the observed-information standard errors against the spread over data sets
    assert np.median([f["se_ln_median"] for f in fits]) == pytest.approx(np.std(ln_m), rel=0.2)
    assert np.median([f["se_ln_beta"] for f in fits]) == pytest.approx(np.std(ln_b), rel=0.2)
    f = fits[0]
    p, lo, hi = curve_and_band(f, np.array([0.2, f["median"], 1.0]))
    assert p[1] == pytest.approx(0.5) and np.all(lo <= p) and np.all(p <= hi)


def test_degenerate_outcomes_give_no_fit_and_say_why():
    a = np.array([0.1, 0.2, 0.3, 0.4])
    assert "survived" in fit_lognormal(a, np.zeros(4, bool))["why"]
    assert "separated" in fit_lognormal(a, np.array([0, 0, 1, 1], bool))["why"]


def test_fragility_command_same_for_any_number_of_workers(tmp_path):
    args = ["fragility", "four-storey-hysteretic", "-c", "C3", "--intensity", "0.2,0.45",
            "--records", "elcentro", "--samples", "2", "--duration", "6", "--seed", "3",
            "--json"]
    runs = {}
    for w in (0, 1):
        out, png, rrd = (tmp_path / f"f{w}.{x}" for x in ("nc", "png", "rrd"))
        r = CliRunner().invoke(cli, args + ["--workers", str(w), "--out", str(out),
                                            "--png", str(png), "--rrd", str(rrd)])
        assert r.exit_code == 0, r.output
        runs[w] = (json.loads(r.stdout), open_dataset(out))
        assert png.read_bytes()[:4] == b"\x89PNG" and rrd.stat().st_size > 0
    d, ds = runs[0]
    assert set(d["curves"]) == {"uncontrolled", "passive", "C3"}
    assert d["intensity"] == [0.2, 0.45] and d["samples"] == 2
    np.testing.assert_array_equal(ds["peak_ratio"].values, runs[1][1]["peak_ratio"].values)
    ratio = ds["peak_ratio"].sel(curve="uncontrolled", quantity="drift_1").values
    assert np.all(ratio[1] > ratio[0])           # a stronger shaking, a larger drift
    assert np.isnan(ds["peak_ratio"].sel(curve="uncontrolled", quantity="stroke")).all()
    import rerun as rr                            # the recording holds the fractions
    reader = rr.chunk.RrdReader(str(tmp_path / "f0.rrd"))
    assert reader.blueprints()
    got = {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            got[str(chunk.entity_path)] = np.concatenate(
                [np.asarray(v).ravel() for v in batch.column("Scalars:scalars").to_pylist()])
    np.testing.assert_allclose(got["/fragility/C3/runs"],
                               ds["p_failure"].sel(curve="C3").values)


@pytest.mark.parametrize("text", ["1.0", "0:1:3", "a:b:c", "0.1,-0.2"])
def test_bad_intensities(text, tmp_path):
    with pytest.raises(Exception):
        parse_intensities(text)
    r = CliRunner().invoke(cli, ["fragility", "four-storey", "-c", "C3", "--intensity", text,
                                 "--out", str(tmp_path / "f.nc")])
    assert r.exit_code == 2 and "--intensity" in r.output, r.output


def test_artificial_motion_has_the_kanai_tajimi_variance_under_its_envelope(four_storey):
    """Over many samples, the variance at time t of the enveloped Kanai–Tajimi motion is
    e(t)² times the stationary variance of the firm-soil filter, πS₀ω_g(1 + 4ζ_g²)/(2ζ_g)
    (S₀ = 1), a closed form computed independently of our discretisation."""
    from rbrc_cosim.cosim.excitation import KT_FIRM_SOIL, enveloped_kanai_tajimi, shinozuka_sato
    from rbrc_cosim.model.parameters import parameter_values
    values = parameter_values(four_storey)
    rng = np.random.default_rng(1)
    n = 1200
    x = np.array([enveloped_kanai_tajimi(four_storey, values, n, rng).values
                  for _ in range(600)])
    t = np.arange(n) * four_storey.dt
    wg, zg = KT_FIRM_SOIL
    var_kt = np.pi * wg * (1 + 4 * zg**2) / (2 * zg)
    window = (t > 2.0) & (t < 6.0)                # near the envelope's peak (2.8 s)
    got = x[:, window].var(axis=0).mean()
    want = (shinozuka_sato(t[window]) ** 2).mean() * var_kt
    assert got == pytest.approx(want, rel=0.05)       # measured: 0.993 of it
    assert shinozuka_sato(np.array([np.log(2) / 0.25]))[0] == pytest.approx(1.0)


def test_fragility_with_artificial_motions_scales_each_to_the_pga(tmp_path):
    """--stochastic 2 --records none: two artificial motions, named, their peaks recorded;
    the same seed gives the same motions and the same peaks."""
    args = ["fragility", "four-storey", "-c", "C3", "--intensity", "0.1,0.3", "--records",
            "none", "--stochastic", "2", "--samples", "1", "--duration", "4", "--seed", "5",
            "--workers", "0", "--json"]
    outs = []
    for k in range(2):
        out = tmp_path / f"s{k}.nc"
        r = CliRunner().invoke(cli, args + ["--out", str(out)])
        assert r.exit_code == 0, r.output
        outs.append(open_dataset(out))
    ds = outs[0]
    assert list(ds["record"].values) == ["stochastic-1", "stochastic-2"]
    assert "Shinozuka–Sato" in json.loads(ds.attrs["motions"])["stochastic-2"]
    np.testing.assert_array_equal(ds["peak_ratio"].values, outs[1]["peak_ratio"].values)
    ratio = ds["peak_ratio"].sel(curve="uncontrolled", quantity="drift_1").values
    np.testing.assert_allclose(ratio[1] / ratio[0], 3.0, rtol=1e-9)   # linear: ∝ PGA
