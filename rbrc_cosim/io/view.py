"""Rerun recordings (.rrd) of runs, with a blueprint: one time-series view per quantity,
uncontrolled against controlled. Everything is sent in columns (``send_columns``), never
sample by sample."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.atomic import atomic_path

COLORS = {"uncontrolled": [160, 160, 160], "passive": [80, 140, 220], "controlled": [220, 60, 40]}


@contextlib.contextmanager
def _recording(rec, path: Path, views, traces: str | None = None):
    """Log into memory, then write the file with Python's own I/O: a full disk or a file
    size limit is then an OSError naming the file (rerun's file sink, like HDF5's, does
    not survive it cleanly), and the file appears whole or not at all."""
    memory = rec.memory_recording()
    rec.send_blueprint(_blueprint(views, traces), make_active=False, make_default=True)
    yield
    rec.flush()
    data = memory.drain_as_bytes()
    rec.disconnect()
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def _blueprint(views: list[tuple[str, str, list[str]]], traces: str | None = None):
    """One time-series view per entry of ``views``; with ``traces``, beside them a 2D view
    of the MCMC chains' trace plots (static: on every timeline)."""
    import rerun.blueprint as rrb
    series = rrb.Vertical(*[rrb.TimeSeriesView(origin=origin, name=name, contents=contents)
                            for name, origin, contents in views])
    if traces is None:
        return rrb.Blueprint(series, collapse_panels=True)
    return rrb.Blueprint(rrb.Horizontal(series, rrb.Spatial2DView(
        origin=traces, name="posterior chains (draws; θ in posterior sd about its mean)")),
        collapse_panels=True)


def _series(rec, path: str, times: np.ndarray, values: np.ndarray, name: str, color=None):
    import rerun as rr
    ok = np.isfinite(values)
    if not ok.any():
        return
    rec.log(path, rr.SeriesLines(names=name, colors=color), static=True)
    rec.send_columns(path, indexes=[rr.TimeColumn("time", duration=times[ok])],
                     columns=rr.Scalars.columns(scalars=values[ok]))


def write_rrd(path: str | Path, run: xr.Dataset, quantities: list[str],
              chains: xr.Dataset | None = None) -> Path:
    """Write ``run`` (and optionally MCMC chains over the draw index) to ``path``."""
    import rerun as rr
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("rbrc-cosim", recording_id=f"rbrc-{run.attrs.get('problem', '')}")
    views = [("ground acceleration (m/s²)", "/ground_acceleration", ["$origin/**"])]
    shown = [c for c in ("uncontrolled", "controlled") if c in run["case"].values]
    for q in quantities + ["control_force"]:
        views.append((f"{q} ({run[q].attrs.get('units', '')})", f"/{q}",
                      [f"$origin/{c}" for c in shown]))
    if chains is not None:
        views.append(("posterior chains", "/chains", ["$origin/**"]))
    with _recording(rec, path, views, "/traces" if chains is not None else None):
        t = run["time"].values
        _series(rec, "/ground_acceleration", t, run["ground_acceleration"].values,
                "ground acceleration")
        for q in quantities + ["control_force"]:
            for c in run["case"].values.tolist():
                _series(rec, f"/{q}/{c}", t, run[q].sel(case=c).values, c, COLORS.get(c))
        if chains is not None:
            for name in chains.data_vars:
                x = chains[name].values       # (chain, draw)
                draws = np.arange(x.shape[1])
                for ci in range(x.shape[0]):
                    p = f"/chains/{name}/{ci}"
                    rec.log(p, rr.SeriesLines(names=f"{name} chain {ci}"), static=True)
                    rec.send_columns(p, indexes=[rr.TimeColumn("draw", sequence=draws)],
                                     columns=rr.Scalars.columns(scalars=x[ci]))
            _traces(rec, chains)
    return path


def _traces(rec, chains: xr.Dataset) -> None:
    """The chains as static trace plots, one band per parameter: x the draw (in hundreds),
    y the value in posterior sd about the mean, offset by 8 per parameter. Static data
    shows on whichever timeline is active: the time series of the chains above live on
    the ``draw`` timeline, and the run's on ``time``."""
    import rerun as rr
    for k, name in enumerate(chains.data_vars):
        x = np.asarray(chains[name].values, dtype=float)       # (chain, draw)
        mu, sd = np.nanmean(x), np.nanstd(x) or 1.0
        draws = np.arange(x.shape[1]) / 100.0
        strips = [np.column_stack([draws, -8.0 * k - (row - mu) / sd]) for row in x]
        rec.log(f"/traces/{name}", rr.LineStrips2D(strips, radii=0.01,
                                                    labels=[f"{name}"] * len(strips)),
                static=True)


def viewer_executable() -> str:
    """The rerun viewer that rerun-sdk installs beside this Python, or the one on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    exe = str(beside) if beside.is_file() else shutil.which("rerun")
    if exe is None:
        raise ProblemError("the rerun viewer executable is not installed (it comes with "
                           "rerun-sdk: pip install rerun-sdk)")
    return exe


def viewer_binary() -> str:
    """The viewer's own binary (rerun-sdk's ``rerun_cli/rerun``), where the ``rerun`` on
    PATH is a Python wrapper that would start it as a grandchild: a server must be our
    child to stop with us; else :func:`viewer_executable`."""
    try:
        import rerun_cli
    except ImportError:
        return viewer_executable()
    binary = Path(rerun_cli.__file__).parent / "rerun"
    return str(binary) if binary.is_file() else viewer_executable()


def has_display() -> bool:
    """Whether a desktop window can open here (on Linux: an X or Wayland display)."""
    import os
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(path: str | Path, web: bool = False, port: int = 9090,
                grpc_port: int = 9876, say=print) -> int:
    """Open ``path`` in the rerun viewer: a desktop window, or with ``web`` rerun's web
    viewer served on localhost (``port``; the recording through its gRPC relay on
    ``grpc_port``), its URL said once it answers, until Ctrl-C."""
    path = Path(path)
    if not path.is_file():
        raise ProblemError(f"no such recording: '{path}'")
    if not web:
        if not has_display():
            raise ProblemError("no display here (DISPLAY and WAYLAND_DISPLAY are unset) for "
                               f"the viewer's window: `rbrc view --web {path}` serves it to "
                               "a browser instead")
        return subprocess.call([viewer_executable(), str(path)])
    return _serve_web(path, port, grpc_port, say)


def _connect_url(log, url: str, grpc_port: int) -> str:
    """The URL rerun's log says to open (the web viewer with the relay's address), or
    the one it has said in rerun 0.41-0.47 where the log does not say it."""
    import re
    log.seek(0)
    found = re.search(r"connect at (http://\S+)", log.read().decode(errors="replace"))
    return (found.group(1) if found else
            f"{url}?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc_port}%2Frelay")


def _serve_web(path: Path, port: int, grpc_port: int, say) -> int:
    """``rerun --serve-web`` on ``path``, its log kept out of the terminal (the first lines
    of it in the error if it stops before it answers)."""
    import signal
    import tempfile
    import time
    import urllib.request
    log = tempfile.TemporaryFile()
    child = subprocess.Popen([viewer_binary(), "--serve-web", "--web-viewer-port",
                              str(port), "--port", str(grpc_port), str(path)],
                             stdout=log, stderr=subprocess.STDOUT,
                             preexec_fn=_dies_with_parent)
    url = f"http://127.0.0.1:{port}"

    def stop(signum, frame):
        raise KeyboardInterrupt
    before = signal.signal(signal.SIGTERM, stop)    # a kill stops the server too
    try:
        for _ in range(600):
            if child.poll() is not None:
                log.seek(0)
                tail = log.read().decode(errors="replace").strip().splitlines()[-1:]
                raise ProblemError(f"rerun's web viewer stopped before it served (exit "
                                   f"{child.returncode}): {' '.join(tail) or 'no message'}"
                                   f" (is port {port} or {grpc_port} taken? --port)")
            try:
                urllib.request.urlopen(url, timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        say(f"web viewer of {path}: {_connect_url(log, url, grpc_port)} (Ctrl-C to stop)")
        return child.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, before)
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()


def _dies_with_parent() -> None:
    """In the server's process, before it runs: on Linux, a SIGTERM when its parent dies
    (prctl PR_SET_PDEATHSIG), so that not even a SIGKILL of ``rbrc`` leaves it serving."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal
        try:
            ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))
        except (OSError, AttributeError):
            pass


def write_fragility_rrd(path: str | Path, ds: xr.Dataset) -> Path:
    """Fragility curves (a ``rbrc fragility`` dataset) as a recording: one view, the
    fitted curve and the fraction of runs that failed of each curve over the PGA, which
    is the timeline (``pga_mg``: PGA in thousandths of g)."""
    import rerun as rr
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("rbrc-cosim", recording_id=f"rbrc-fragility-{ds.attrs['problem']}")
    views = [("P(any quantity fails) against PGA", "/fragility", ["$origin/**"])]
    palette = [[160, 160, 160], [80, 140, 220], [220, 60, 40], [60, 170, 90], [150, 80, 200]]
    with _recording(rec, path, views):
        for k, c in enumerate(ds["curve"].values.tolist()):
            col = palette[k % len(palette)]
            for kind, axis, values in (("fitted", "pga", ds["fitted"].sel(curve=c).values),
                                       ("runs", "intensity",
                                        ds["p_failure"].sel(curve=c).values)):
                ok = np.isfinite(values)
                if not ok.any():
                    continue
                p = f"/fragility/{c}/{kind}"
                rec.log(p, rr.SeriesLines(names=f"{c} {kind}", colors=col), static=True)
                mg = np.round(ds[axis].values[ok] * 1000).astype(np.int64)
                rec.send_columns(p, indexes=[rr.TimeColumn("pga_mg", sequence=mg)],
                                 columns=rr.Scalars.columns(scalars=values[ok]))
    return path
