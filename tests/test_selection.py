"""Model class selection by the evidence (issue 24, Beck & Yuen 2004): a co-simulated
record of Example 1's building whose storey 2 lost 20 % of its stiffness; the class
"storey 2 damaged" (the prior of k_2 centred at 0.8 × nominal) must win over "undamaged"
and "storey 3 damaged"."""
import json

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.model.loading import builtin_text

K = 1309.3
DAMAGED = 0.8 * K


def variant(text: str, storey: int, nominal: float | None = None,
            actual: float | None = None) -> str:
    old = f"[parameters.k_{storey}]\nnominal = {K}\n"
    assert old in text
    i = text.index(old) + len(old)
    j = text.index("\n", i)                      # the `actual = …` line
    new = f"[parameters.k_{storey}]\nnominal = {nominal or K}\n"
    line = text[i:j] if actual is None else f"actual = {actual}"
    return text[:text.index(old)] + new + line + text[j:]


@pytest.fixture(scope="module")
def classes(tmp_path_factory):
    d = tmp_path_factory.mktemp("select")
    base = builtin_text("four-storey")
    files = {"truth": variant(base, 2, actual=DAMAGED), "undamaged": base,
             "storey-2-damaged": variant(base, 2, DAMAGED),
             "storey-3-damaged": variant(base, 3, DAMAGED)}
    paths = {}
    for name, text in files.items():
        paths[name] = d / f"{name}.toml"
        paths[name].write_text(text)
    run = d / "run.nc"
    r = CliRunner().invoke(cli, ["simulate", str(paths["truth"]), "-c", "C3", "-e", "white",
                                 "--seed", "5", "--duration", "10", "--out", str(run)])
    assert r.exit_code == 0, r.output
    return paths, run


@pytest.mark.slow
def test_the_damaged_storey_wins(classes):
    paths, run = classes
    r = CliRunner().invoke(cli, ["select", str(run), "--problem", str(paths["undamaged"]),
                                 "--problem", str(paths["storey-2-damaged"]),
                                 "--problem", str(paths["storey-3-damaged"]),
                                 "--samples", "200", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    by = {c["class"]: c for c in d["classes"]}
    assert d["most_probable"] == "storey-2-damaged", by
    win = by["storey-2-damaged"]
    for other in ("undamaged", "storey-3-damaged"):
        gap = win["log_evidence"] - by[other]["log_evidence"]
        assert gap > 3 * (win["log_evidence_se"] + by[other]["log_evidence_se"]), (gap, by)
    assert abs(sum(c["probability"] for c in d["classes"]) - 1) < 1e-9   # ln p(D) ~ 2e4
    for c in d["classes"]:                       # ln p(D) = data fit - information gain
        assert c["data_fit"] - c["information_gain"] == pytest.approx(c["log_evidence"])
        assert c["information_gain"] > 0


def test_select_refuses_one_class_and_a_foreign_record(classes, tmp_path):
    paths, run = classes
    r = CliRunner().invoke(cli, ["select", str(run), "--problem", str(paths["undamaged"])])
    assert r.exit_code == 2 and "at least two classes" in r.output
    r = CliRunner().invoke(cli, ["select", str(run), "--problem", "four-storey",
                                 "--problem", "four-storey"])
    assert r.exit_code == 2 and "distinct names" in r.output
    r = CliRunner().invoke(cli, ["select", str(run), "--problem", str(paths["undamaged"]),
                                 "--problem", "amd-benchmark", "--samples", "10"])
    assert r.exit_code == 2 and "class 'amd-benchmark'" in r.output, r.output
    r = CliRunner().invoke(cli, ["select", str(run), "--problem", str(paths["undamaged"]),
                                 "--problem", str(paths["storey-2-damaged"]), "--error-model",
                                 "fft:9-3"])
    assert r.exit_code == 2 and "0 ≤ LOW < HIGH" in r.output, r.output
