"""Every command's --json output is the same as when it was recorded (tests/golden): the same
keys and strings, deterministic numbers to floating-point reordering, sampled numbers
within their measured Monte Carlo error (tests/golden_cases.py says which is which)."""
import json

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli

from .golden_cases import (CASES, GOLDEN, KERNEL, SAMPLED, argv_of, differences,
                           kernel_numbers, load_golden, load_kernel_spread, load_spread,
                           sampled_numbers)


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory):
    tmp = str(tmp_path_factory.mktemp("golden"))
    outputs = {}
    for name, argv in CASES:
        r = CliRunner().invoke(cli, argv_of(argv, tmp))
        assert r.exit_code == 0, f"{name}: {r.output}"
        outputs[name] = json.loads(r.stdout)
    return tmp, outputs


def test_json_outputs_are_unchanged(golden_run):
    tmp, outputs = golden_run
    failures = [d for name, obj in outputs.items() for d in differences(name, obj, tmp)]
    assert not failures, "\n".join(failures)


def test_every_sampled_number_has_a_measured_spread():
    """A sampled number without its spread would have no tolerance; a spread of zero would
    pin a sampled number to the bit (the spread's chains did not differ: a bug in the
    recording)."""
    spread = load_spread()
    for case in SAMPLED:
        paths = list(sampled_numbers(case, load_golden(case)))
        assert paths, case
        missing = [p for p in paths if p not in spread[case]]
        assert not missing, (case, missing)
        assert all(spread[case][p] > 0 for p in paths), case



def test_every_number_that_follows_a_flat_valley_has_a_measured_kernel_spread():
    """Likewise for the numbers compared at their spread over BLAS kernels; the design's
    objective itself is not among them (pinned at 1e-6)."""
    spread = load_kernel_spread()
    for case in KERNEL:
        paths = list(kernel_numbers(case, load_golden(case)))
        assert paths and not any(p.endswith("pf_robust") for p in paths), case
        assert [p for p in paths if p not in spread[case]] == [], case
        assert all(spread[case][p] > 0 for p in paths), case


def test_a_five_percent_change_of_one_sensors_noise_fails_the_comparison(golden_run,
                                                                         monkeypatch):
    """The record of the golden chain made again with the first floor sensor's noise 5 %
    larger (the same noise stream, scaled), then identified as the golden case is: the
    comparison must fail, and through the numbers that say what the likelihood is (the
    MAP point and the log posterior there), while the sampled summaries, compared at their
    Monte Carlo error, cannot tell (printed)."""
    import rbrc_cosim.cli.cosim as cosim_cli
    tmp, _ = golden_run
    plain = cosim_cli.problem_option

    def louder(name, noise_std=None, fmu_timeout=None):
        p = plain(name, noise_std, fmu_timeout)
        sensors = list(p.sensors)
        sensors[0] = sensors[0].model_copy(update={"noise_std": 1.05 * sensors[0].noise_std})
        return p.model_copy(update={"sensors": sensors})

    monkeypatch.setattr(cosim_cli, "problem_option", louder)
    argv = dict(CASES)
    r = CliRunner().invoke(cli, argv_of(argv["simulate_white"], tmp)[:-3]
                           + ["--out", f"{tmp}/louder.nc", "--json"])
    assert r.exit_code == 0, r.output
    ident = [a.replace("run.nc", "louder.nc").replace("post.nc", "louder-post.nc")
             for a in argv_of(argv["identify"], tmp)]
    r = CliRunner().invoke(cli, ident)
    assert r.exit_code == 0, r.output
    failures = differences("identify", json.loads(r.stdout), tmp)
    print("\n".join(failures))
    assert failures
    assert any(f.startswith("identify.map.log_posterior") for f in failures)
    assert sum(f.startswith("identify.map.theta.") for f in failures) >= 4
    assert not any("keys" in f or "length" in f for f in failures)
    assert (GOLDEN / "posterior.nc").is_file()
