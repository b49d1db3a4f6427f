"""`rbrc demo`: the whole loop, and the paper's closing promise that redesign from the
posterior does no worse on the actual structure."""
import json

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.io.records import open_dataset

from .golden_cases import differences


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    r = CliRunner().invoke(cli, ["demo", "--quick", "--out", str(out), "--json", "--seed", "0"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.stdout)


def test_demo_json_is_unchanged(demo):
    out, d = demo
    assert not differences("demo_quick", d, str(out))     # as before the move into layers


def test_demo_json_contract(demo):
    _, d = demo
    assert set(d["designs"]) == {"prior", "posterior"}
    for v in d["designs"].values():
        assert len(v["gains"]) == 3 and 0 < v["pf_actual"] < 1 and 0 < v["pf_robust"] < 1
    names = [f"k_{i}" for i in range(1, 5)] + [f"c_{i}" for i in range(1, 5)]
    assert list(d["parameters"]) == names
    for v in d["parameters"].values():
        assert {"mean", "sd", "q025", "q975", "actual"} <= set(v)
    assert d["parameters"]["k_2"]["actual"] == 1177.0


def test_posterior_redesign_is_no_worse_on_the_actual_structure(demo):
    _, d = demo
    assert d["designs"]["posterior"]["pf_actual"] <= d["designs"]["prior"]["pf_actual"]


def test_demo_files(demo):
    out, _ = demo
    for g in ("prior_design", "run", "posterior", "sample_stats", "posterior_design",
              "evaluation"):
        assert open_dataset(out / "demo.nc", group=g).attrs["rbrc_cosim_version"]
    import rerun as rr
    reader = rr.chunk.RrdReader(str(out / "demo.rrd"))
    paths = {str(c.entity_path) for c in reader.stream()}
    assert "/chains/k_1/0" in paths and "/drift_1/controlled" in paths
    assert reader.blueprints()
    # the chains' own view holds data on every timeline: static trace plots, one strip
    # per chain, as many points as draws
    strips = {}
    for chunk in rr.chunk.RrdReader(str(out / "demo.rrd")).stream():
        batch = chunk.to_record_batch()
        col = [n for n in batch.schema.names if n.endswith("LineStrips2D:strips")]
        if str(chunk.entity_path).startswith("/traces/") and col:
            strips[str(chunk.entity_path)] = batch.column(col[0]).to_pylist()[0]
    assert "/traces/k_1" in strips
    assert len(strips["/traces/k_1"]) >= 1 and len(strips["/traces/k_1"][0]) > 10


def test_pint_xarray_quantifies_every_group_and_a_drift_goes_to_millimetres(demo):
    """Issue 44, item 4: every unit a record writes parses (UDUNITS spelling that pint
    reads too); a variable over quantities of several units has none of its own and a
    ``*_units`` coordinate instead."""
    import h5netcdf
    import numpy as np
    import xarray as xr
    pytest.importorskip("pint_xarray", reason="pint-xarray is in .[test]")
    out, _ = demo
    path = out / "demo.nc"
    with h5netcdf.File(path) as f:
        groups = list(f.groups)
    assert {"run", "posterior", "prior_design", "posterior_design", "evaluation"} <= set(groups)
    for g in groups:
        xr.open_dataset(path, group=g, engine="h5netcdf").pint.quantify()
    run = xr.open_dataset(path, group="run", engine="h5netcdf")
    q = run.pint.quantify()
    drift_m = run["drift_1"].sel(case="controlled").values
    mm = q["drift_1"].sel(case="controlled").pint.to("mm").pint.magnitude
    np.testing.assert_allclose(np.asarray(mm), 1000.0 * drift_m, rtol=1e-12)
    assert str(q["ground_acceleration"].pint.units) == "meter / second ** 2"
    post = xr.open_dataset(path, group="posterior", engine="h5netcdf").pint.quantify()
    assert str(post["k_1"].pint.units) == "1 / second ** 2"        # k_i/M_i (eq. 1)
    assert str(post["c_4"].pint.units) == "1 / second"
    ev = xr.open_dataset(path, group="evaluation", engine="h5netcdf")
    assert "units" not in ev["sigma"].attrs and list(ev["quantity_units"].values)[0] == "m"
