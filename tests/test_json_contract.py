"""Every command's --json output is the same as before the package was reorganised into
layers (tests/golden, recorded on the flat layout): the same keys, the same strings, the
same numbers to floating-point reordering."""
import json

from click.testing import CliRunner

from rbrc_cosim.cli import cli

from .golden_cases import CASES, differences


def test_json_outputs_are_unchanged(tmp_path):
    tmp = str(tmp_path)
    failures = []
    for name, argv in CASES:
        r = CliRunner().invoke(cli, [a.replace("{tmp}", tmp) for a in argv])
        assert r.exit_code == 0, f"{name}: {r.output}"
        failures += differences(name, json.loads(r.stdout), tmp)
    assert not failures, "\n".join(failures)
