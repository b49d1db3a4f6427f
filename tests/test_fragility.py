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
