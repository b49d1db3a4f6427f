"""The import's two files (OUT.toml and the OUT-HASH.npz it names) under kill -9 (issue
40): SIGKILL at every step of their publication leaves the old pair or the new pair,
never a problem file beside matrices that are not its own."""
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from rbrc_cosim.model.generate import opensees_frame_script, opensees_groups
from tests.opensees_frame import opensees_works

_why = opensees_works()
pytestmark = [pytest.mark.skipif(_why is not None, reason=f"openseespy: {_why}"),
              pytest.mark.slow]

# SIGKILL this process at the K-th rename into the output folder (after it, "after"; or
# as it would happen, "before"), or as the old matrices would be removed ("unlink")
PRELUDE = """
import os, signal
folder, k, when = os.environ["KILL_FOLDER"], int(os.environ["KILL_AT"]), os.environ["KILL_WHEN"]
seen = [0]
real_replace, real_unlink = os.replace, os.unlink
def replace(src, dst, *a, **kw):
    ours = os.path.dirname(os.path.realpath(dst)) == folder
    if ours:
        seen[0] += 1
        if seen[0] == k and when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
    real_replace(src, dst, *a, **kw)
    if ours and seen[0] == k and when == "after":
        os.kill(os.getpid(), signal.SIGKILL)
def unlink(path, *a, **kw):
    if when == "unlink" and str(path).endswith(".npz") and \\
            os.path.dirname(os.path.realpath(path)) == folder:
        os.kill(os.getpid(), signal.SIGKILL)
    real_unlink(path, *a, **kw)
os.replace, os.unlink = replace, unlink
import pathlib
pathlib.Path.unlink = lambda self, missing_ok=False: (
    unlink(self) if (self.exists() or not missing_ok) else None)
from rbrc_cosim.cli import main
main()
"""


def _import(folder, storeys: int, kill: tuple[int, str] | None = None):
    frame = folder / f"frame{storeys}.py"
    frame.write_text(opensees_frame_script(storeys, 2))
    groups = [f"--group={g}" for g in opensees_groups(storeys, 2)]
    argv = ["import", "opensees", str(frame), *groups, "--sensor", f"{storeys}01.ux",
            "--out", str(folder / "frame")]
    env = dict(os.environ, KILL_FOLDER=str(folder.resolve()), KILL_AT="0", KILL_WHEN="")
    if kill is not None:
        env.update(KILL_AT=str(kill[0]), KILL_WHEN=kill[1])
    return subprocess.run([sys.executable, "-c", PRELUDE, *argv], env=env,
                          capture_output=True, text=True, timeout=300)


def _pair(folder) -> int:
    """The storeys of the pair in ``folder``, after the check that the problem file
    loads and names matrices whose content hash is in their name."""
    from rbrc_cosim.model.opensees import _digest
    from rbrc_cosim.model.loading import load_problem
    toml = folder / "frame.toml"
    name = re.search(r'^file = "([^"]+)"', toml.read_text(), re.M)[1]
    with np.load(folder / name) as z:
        assert name == f"frame-{_digest(dict(z))}.npz", name
    problem = load_problem(toml, quiet=True)
    return len([p for p in problem.uncertain if p.startswith("k_")])


@pytest.mark.parametrize("kill", [(1, "before"), (1, "after"), (2, "before"), (2, "after"),
                                  (0, "unlink")], ids=str)
def test_a_kill_during_the_import_leaves_the_old_pair_or_the_new(tmp_path, kill):
    first = _import(tmp_path, 3)
    assert first.returncode == 0, first.stderr
    assert _pair(tmp_path) == 3
    second = _import(tmp_path, 4, kill)
    assert second.returncode == -9, (second.returncode, second.stderr)
    assert _pair(tmp_path) in (3, 4)
    # and the next import, to the end, leaves the new pair alone
    third = _import(tmp_path, 4)
    assert third.returncode == 0, third.stderr
    assert _pair(tmp_path) == 4
    assert sorted(p.name for p in tmp_path.glob("frame*.npz")) == \
        [re.search(r'^file = "([^"]+)"', (tmp_path / "frame.toml").read_text(), re.M)[1]]
