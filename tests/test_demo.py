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
