"""The executor's own pieces, apart from the studies that use them."""
import dask
import pytest

from rbrc_cosim.executor import SCHEDULER
from rbrc_cosim.workers import _pre_spawn_environ


def test_the_workers_environment_is_the_one_dask_gives_them(monkeypatch):
    """What a spawned worker's nanny sets (read from Dask's public configuration),
    against distributed's own private reading of it where it still exists; a None value
    unsets a variable, and this process's environment overrides the configuration."""
    nanny = pytest.importorskip("distributed.nanny")
    own = getattr(nanny, "_get_env_variables", None)
    key = "distributed.nanny.pre-spawn-environ"
    if own is not None:
        assert _pre_spawn_environ() == own(key)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with dask.config.set({f"{key}.MALLOC_TRIM_THRESHOLD_": None,
                          f"{key}.OMP_NUM_THREADS": 1, f"{key}.RBRC_X": 7}):
        env = _pre_spawn_environ()
    assert "MALLOC_TRIM_THRESHOLD_" not in env
    assert env["OMP_NUM_THREADS"] == "3" and env["RBRC_X"] == "7"


@pytest.mark.parametrize("address, ok", [("tcp://127.0.0.1:8786", True),
                                         ("tls://host:1", True), ("", False),
                                         ("tcp://host", False), ("host:8786", False),
                                         ("tcp://a b:1", False)])
def test_a_scheduler_address_is_protocol_host_port(address, ok):
    assert bool(SCHEDULER.match(address)) == ok


def test_workers_start_under_a_long_tmpdir(tmp_path):
    """The fork server's socket lives in multiprocessing's temporary folder; under a TMPDIR
    of 90 characters its path passed the 107 an AF_UNIX path may hold, and every study with
    workers failed ("AF_UNIX path too long", CI once pytest's folders reached three
    digits). The folder is then made in /tmp, and TMPDIR is left empty."""
    import os
    import subprocess
    import sys
    deep = tmp_path / ("d" * max(1, 90 - len(str(tmp_path)) - 1))
    deep.mkdir()
    assert len(str(deep)) >= 90
    code = ("from rbrc_cosim.executor import Executor\n"
            "with Executor(1) as ex:\n"
            "    print(ex.map(abs, [(-3,), (-4,)]))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, env=dict(os.environ, TMPDIR=str(deep)))
    assert r.returncode == 0 and r.stdout.strip() == "[3, 4]", r.stderr[-2000:]
    assert list(deep.iterdir()) == []
