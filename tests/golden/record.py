"""Record the pinned --json outputs: python -m tests.golden.record (from the checkout).

Run only when a change of a --json output is intended, and say so in the commit."""
import json
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

from rbrc_cosim.cli import cli
from tests.golden_cases import CASES, normalise

HERE = Path(__file__).parent


def main(names=None):
    with tempfile.TemporaryDirectory() as tmp:
        for name, argv in CASES:
            r = CliRunner().invoke(cli, [a.replace("{tmp}", tmp) for a in argv])
            if r.exit_code != 0:
                raise SystemExit(f"{name}: exit {r.exit_code}: {r.output}")
            if names and name not in names:
                continue
            (HERE / f"{name}.json").write_text(
                json.dumps(normalise(json.loads(r.stdout), tmp), indent=1, sort_keys=True) + "\n")
            print(name, "recorded")


if __name__ == "__main__":
    main(sys.argv[1:])
