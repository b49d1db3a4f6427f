"""``rbrc view`` on a machine without a display (issue 44, item 2): one line, exit 2, and
the way forward, ``--web``, which serves rerun's web viewer on localhost and says its URL
once the page answers."""

import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    import xarray as xr  # noqa: F401  (the run below is a dataset)

    import rbrc_cosim as r
    from rbrc_cosim.io.view import write_rrd
    p = r.load_problem("four-storey")
    ds = r.simulate(p, r.Controller.of(p, "C3"), "white", duration=2.0, seed=1)
    return write_rrd(tmp_path_factory.mktemp("rrd") / "run.rrd", ds,
                     [q.name for q in p.quantities])


def test_without_a_display_view_says_so_and_names_web(recording, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    res = CliRunner().invoke(cli, ["view", str(recording)])
    assert res.exit_code == 2, res.output
    assert "no display" in res.stderr and "--web" in res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.output


def test_view_web_serves_the_viewer_and_says_its_url(recording):
    port, grpc = _free_port(), _free_port()
    child = subprocess.Popen([sys.executable, "-m", "rbrc_cosim.cli", "view", "--web",
                              "--port", str(port), "--grpc-port", str(grpc), str(recording)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = child.stdout.readline()             # said once the page answers
        assert line.startswith(f"web viewer of {recording}: http://127.0.0.1:{port}"), (
            line + child.stderr.read() if child.poll() is not None else line)
        assert f"{grpc}" in line and "Ctrl-C" in line
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=10).read()
        assert b"<html" in page.lower() and len(page) > 1000
        # the recording is on the relay: a gRPC client (the SDK's own) can connect to it
        with socket.create_connection(("127.0.0.1", grpc), timeout=5):
            pass
    finally:
        child.terminate()
        child.wait(timeout=20)
    # it stops with its child: neither port is served any more
    time.sleep(0.5)
    with pytest.raises(OSError):
        urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=2)


def test_a_killed_view_takes_its_server_with_it(recording):
    """SIGKILL leaves rbrc no moment to stop its child: the server goes by
    PR_SET_PDEATHSIG (Linux), not left serving on the port."""
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    port, grpc = _free_port(), _free_port()
    child = subprocess.Popen([sys.executable, "-m", "rbrc_cosim.cli", "view", "--web",
                              "--port", str(port), "--grpc-port", str(grpc), str(recording)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().startswith("web viewer of")
    child.kill()
    child.wait(timeout=10)
    for _ in range(50):
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=1).close()
        except OSError:
            return
        time.sleep(0.1)
    pytest.fail(f"port {port} still served 5 s after rbrc was killed")
