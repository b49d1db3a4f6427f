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


CHROMIUM = "/usr/bin/chromium"
# as root on a closed network (issue 44): no sandbox, no GPU, nothing fetched in the back
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]


def _browser_or_skip():
    import os
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright; it is in .[test])")
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} is missing (apt install chromium; .ci/run tries it)")
    return sync_playwright


@pytest.mark.slow
def test_the_web_viewer_shows_the_recording_in_a_real_browser(recording, tmp_path):
    """Headless Chromium opens the URL `rbrc view --web` prints: the page's console says
    the viewer streams the recording from the relay, and the screenshot is the viewer with
    its panels drawn, not a blank page."""
    sync_playwright = _browser_or_skip()
    port, grpc = _free_port(), _free_port()
    child = subprocess.Popen([sys.executable, "-m", "rbrc_cosim.cli", "view", "--web",
                              "--port", str(port), "--grpc-port", str(grpc), str(recording)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    console: list[str] = []
    try:
        line = child.stdout.readline()
        url = line.split(": ", 1)[1].rsplit(" (Ctrl-C", 1)[0]
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.on("console", lambda m: console.append(m.text))
            page.goto(url)
            for _ in range(120):                # the wasm viewer starts, then streams
                if any("Streaming messages from gRPC endpoint" in m for m in console):
                    break
                page.wait_for_timeout(500)
            page.wait_for_timeout(3000)         # drawn
            png = tmp_path / "web.png"
            page.screenshot(path=str(png))
            browser.close()
    finally:
        child.terminate()
        child.wait(timeout=20)
    streamed = [m for m in console if "Streaming messages from gRPC endpoint" in m]
    assert streamed and f"port: {grpc}" in streamed[0], console[-20:]
    assert any(f"localhost:{grpc}/relay" in m for m in console)
    import numpy as np
    from PIL import Image                    # Pillow comes with matplotlib
    pixels = np.asarray(Image.open(png).convert("RGB").resize((320, 200))).reshape(-1, 3)
    colours = len(np.unique(pixels, axis=0))
    assert colours > 50, f"the screenshot has {colours} colours: nearly blank"
