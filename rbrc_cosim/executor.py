"""Where independent work runs: serially here, or on a Dask cluster (a LocalCluster of
processes, or an existing scheduler). Every task is seeded by its own arguments, so results
do not depend on the number of workers (ensembles, subset simulation, SBC, fragility,
TMCMC's likelihood batches)."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import shutil
import signal
import tempfile
import threading

from rbrc_cosim.errors import ParameterError

SCHEDULER = re.compile(r"^(tcp|tls|inproc|ucx)://[^\s/:]+:\d{1,5}$")


def _refused(address: str) -> str | None:
    """Why a ``tcp://host:port`` address refuses a connection, or None (it accepts one, or
    the address is not plain TCP and Dask's client is left to judge it)."""
    import socket
    m = re.fullmatch(r"tcp://\[?([^\]]+?)\]?:(\d+)", address)
    if not m:
        return None
    try:
        with socket.create_connection((m.group(1), int(m.group(2))), timeout=2.0):
            return None
    except ConnectionRefusedError:
        return "the connection was refused (nothing listens there)"
    except OSError:
        return None                     # unreachable or slow: Dask's own timeout decides


def connect(address: str, seconds: float = 10.0):
    """A Dask client of the scheduler at ``address``, or a ParameterError within about
    ``seconds``: a refused connection, or a listener that is not a Dask scheduler (whose
    handshake would otherwise wait for ever). A refused TCP connection is reported at once
    (Dask's client would retry it until its timeout)."""
    from dask.distributed import Client
    refused = _refused(address)
    if refused:
        raise ParameterError("scheduler", f"cannot reach a Dask scheduler at '{address}': "
                             f"{refused}")
    box: dict = {}

    def attempt():
        try:
            box["client"] = Client(address, timeout=f"{seconds:g}s")
        except Exception as e:          # refused, timed out, or not a Dask scheduler
            box["error"] = e

    t = threading.Thread(target=attempt, daemon=True)
    t.start()
    t.join(seconds + 5.0)
    if "client" in box:
        return box["client"]
    why = (f"{type(box['error']).__name__}: {box['error']}" if "error" in box else
           f"no answer in {seconds + 5.0:g} s; is it a Dask scheduler?")
    raise ParameterError("scheduler", f"cannot reach a Dask scheduler at '{address}': {why}")


def _start_method() -> str:
    """How the workers' processes start: forked from a fork server that ignores SIGINT
    (a terminal's Ctrl-C reaches the whole process group; the workers then ignore it and
    only this process is interrupted, and closes the cluster, instead of each worker
    printing its own traceback). The server is started here, with SIGINT ignored for the
    moment it takes to spawn it: it inherits that, and its children inherit it from it.
    This process keeps taking SIGINT while the workers start, so that a Ctrl-C in those
    seconds stops the study. The server starts in the environment Dask gives a worker it
    spawns (one thread for BLAS, a fixed hash seed), and imports what Dask preloads in it.
    Without a fork server (Windows), spawned with SIGINT ignored here meanwhile."""
    import multiprocessing
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    from multiprocessing import forkserver
    _accept_forks()

    import dask
    from distributed.utils import get_mp_context
    env = {"PYTHONHASHSEED": "6640", **_pre_spawn_environ()}
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}), \
            _environ(env):
        get_mp_context()     # Dask's preload for the server (imports pandas: not ignoring)
        _short_socket_folder()
        with _ignoring(signal.SIGINT):     # milliseconds: a Ctrl-C in them is lost
            forkserver.ensure_running()
    return "forkserver"


SOCKET_PATH = 107        # bytes an AF_UNIX socket's path may hold (Linux: 108 with its NUL)


def _short_socket_folder() -> None:
    """The fork server listens on a socket in multiprocessing's temporary folder, made in
    TMPDIR: a long TMPDIR (a deep project folder, pytest's) made its path longer than an
    AF_UNIX path may be, and every study with workers failed with "AF_UNIX path too
    long". Such a folder is then made in the system's own temporary folder (/tmp), which
    multiprocessing removes at exit as it would the other."""
    import multiprocessing.util
    import tempfile
    # pymp-XXXXXXXX/listener-XXXXXXXX after the folder: 33 bytes
    if len(tempfile.gettempdir()) + 34 <= SOCKET_PATH:
        return
    short = next((d for d in ("/tmp", "/var/tmp", "/dev/shm")
                  if os.path.isdir(d) and os.access(d, os.W_OK | os.X_OK)), None)
    if short is None:
        return
    saved = tempfile.tempdir
    tempfile.tempdir = short
    try:
        multiprocessing.util.get_temp_dir()      # made now, and kept for this process
    finally:
        tempfile.tempdir = saved


def _pre_spawn_environ() -> dict[str, str]:
    """The environment Dask's nanny gives a worker it spawns: its configuration's
    ``distributed.nanny.pre-spawn-environ`` (a None value unsets a variable), each
    overridden by this process's own environment."""
    import dask
    cfg = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    return {k: os.environ.get(k, str(v)) for k, v in cfg.items() if v is not None}


@contextlib.contextmanager
def _environ(env: dict[str, str]):
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _ignoring(*signums):
    """These signals ignored meanwhile (only the main thread can set their handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, signal.SIG_IGN) for s in signums}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def _kill_forks() -> None:
    """SIGKILL this process's fork server and the workers forked from it, the server
    stopped first so that none is forked between the count and the kill. The server goes
    too: it may still be importing Dask's preload, with nannies' requests queued, and
    would fork their workers after the command had gone (each printing a traceback). A
    worker's nanny then sees it exit (255, the server's pipe closed); the server is not
    waited for here, so that the next cluster finds it dead and starts another."""
    import psutil

    def ours():
        try:
            kids = psutil.Process().children(recursive=True)
        except psutil.Error:
            return [], []
        servers, forks = [], []
        for p in kids:
            with contextlib.suppress(psutil.Error):
                if "multiprocessing.forkserver" in " ".join(p.cmdline()):
                    (servers if p.ppid() == os.getpid() else forks).append(p)
        return servers, forks
    servers, _ = ours()
    for p in servers:
        with contextlib.suppress(psutil.Error):
            p.suspend()
    servers, forks = ours()
    for p in servers + forks:
        with contextlib.suppress(psutil.Error):
            p.kill()
    _wait_dead(forks, 2.0)


def _wait_dead(procs, seconds: float) -> None:
    """Until each process is gone or a zombie (the forks of a killed server are reaped by
    init, which here takes a second or more), at most ``seconds``."""
    import time

    import psutil

    def alive(p):
        try:
            return p.status() != psutil.STATUS_ZOMBIE
        except psutil.Error:
            return False
    end = time.monotonic() + seconds
    while any(alive(p) for p in procs) and time.monotonic() < end:
        time.sleep(0.01)


def _refuse(fds):
    raise OSError("no new worker: the study was given up")


_CONNECT = []        # the fork server's client, while _refuse stands in for it


def _accept_forks() -> None:
    """The fork server's client back, for a new cluster."""
    if _CONNECT:
        from multiprocessing import forkserver
        forkserver.connect_to_new_process = _CONNECT.pop()


@contextlib.contextmanager
def _workers_killed():
    """For a study given up at a signal: the workers killed before the block (the
    cluster's closing) and after it, and none forked from then until the next cluster
    starts (a nanny still starting one is refused by the fork server's client; Dask's
    close can time out and leave one starting after it). A worker still being born finds
    the queues it was given gone and prints a traceback (a Ctrl-C in the workers' first
    seconds, at the command's exit), and a busy one makes its nanny wait 4 s to kill it."""
    from multiprocessing import forkserver
    if not _CONNECT:
        _CONNECT.append(forkserver.connect_to_new_process)
        forkserver.connect_to_new_process = _refuse
    try:
        _kill_forks()
        yield
    finally:
        _kill_forks()


def _shielded():
    """SIGINT and SIGTERM ignored while a study given up at a signal cleans up (a
    fraction of a second), so that a second Ctrl-C, or the next worker's start, cannot
    leave the workers running and distributed's exit hook in place to hang on them."""
    return _ignoring(signal.SIGINT, signal.SIGTERM)


def _abandon_clusters() -> None:
    """Close every LocalCluster of this process quietly and take distributed's exit hook
    off. A cluster interrupted while it starts (Ctrl-C in its first seconds, on a slow
    machine) is half made: the exit hook would close it and print a traceback (its
    workers are not yet running, and distributed asserts that they are)."""
    import atexit
    from distributed.deploy import spec
    atexit.unregister(spec.close_clusters)
    with _workers_killed():
        for cluster in list(getattr(spec.SpecCluster, "_instances", ())):
            with contextlib.suppress(Exception):
                cluster.close(timeout=2)


def _interrupt_in(e: BaseException) -> KeyboardInterrupt | None:
    """The signal (KeyboardInterrupt, or the CLI's Terminated) behind an exception: Dask
    closes a cluster interrupted while it starts, and what that close raises (an
    assertion of a nanny killed while starting, seen under load) replaced the signal."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


class Executor:
    """Serial, or a Dask client (a LocalCluster of processes or an existing scheduler)."""

    def __init__(self, workers: int = 0, scheduler: str | None = None):
        self.client = self.cluster = self.scratch = self._config = None
        if scheduler is not None or workers > 0:
            from dask.distributed import Client, LocalCluster
            if scheduler is not None:           # '' is a slip, not "no scheduler"
                if not SCHEDULER.match(scheduler):
                    raise ParameterError("scheduler", f"a Dask scheduler's address is "
                                         f"tcp://HOST:PORT, got '{scheduler}'")
                self.client = connect(scheduler)
            else:
                import dask
                # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which also fixes
                # glibc's mmap threshold at 128 KiB: every larger numpy array is then a fresh
                # mapping, faulted in page by page, and a worker spends as long in the
                # kernel as in our code. glibc's own dynamic thresholds instead.
                # No dashboard, and the scheduler's HTTP server (it starts one even with
                # dashboard_address=None, on 8787: two runs at once warned "Port 8787 is
                # already in use") on a free port of the loopback. The workers' scratch
                # space in a folder of ours, removed by close() (else every run left a
                # dask-scratch-space in TMPDIR).
                from rbrc_cosim.scratch import root
                self.scratch = tempfile.mkdtemp(prefix="rbrc-dask-", dir=root())
                # Dask's own log (a cancelled task at Ctrl-C, a restarted worker, a task's
                # failure with its traceback) is not the user's business: a task's error
                # reaches the command as an exception, and is told there in one line
                os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")
                # here too, critical included: after Ctrl-C the scheduler in this process
                # logs each task it can no longer report to the closed client
                # and the event loop's (asyncio's "Task exception was never retrieved",
                # tornado's "Exception in callback", with tracebacks: a nanny killed while
                # it starts, at a Ctrl-C in the workers' first seconds)
                for name in ("distributed", "asyncio", "tornado", "tornado.application"):
                    logging.getLogger(name).setLevel(logging.CRITICAL + 1)
                # the workers ignore SIGINT (_start_method)
                config = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                          "temporary-directory": self.scratch}
                try:
                    with dask.config.set(config):
                        method = _start_method()
                    # for the cluster's whole life: a nanny that starts a worker later (one
                    # still starting when a study is given up) forks it the same way
                    config["distributed.worker.multiprocessing-method"] = method
                    self._config = dask.config.set(config)
                    with (_ignoring(signal.SIGINT) if method == "spawn"
                          else contextlib.nullcontext()):
                        self.cluster = LocalCluster(
                            n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None, local_directory=self.scratch,
                            scheduler_kwargs={"dashboard": False,
                                              "dashboard_address": "127.0.0.1:0"})
                    self.client = Client(self.cluster)
                except BaseException as e:      # a signal while the workers start, say
                    with _shielded(), contextlib.suppress(Exception):
                        _abandon_clusters()
                        self.close()
                    signal_ = _interrupt_in(e)
                    if signal_ is not None and signal_ is not e:
                        raise signal_ from None
                    raise

    def map(self, fn, args_list: list[tuple], progress=None) -> list:
        if self.client is None:
            out = []
            for a in args_list:
                out.append(fn(*a))
                if progress:
                    progress(1)
            return out
        from dask.distributed import as_completed
        # no retries: a task's exception is deterministic (a user's error, a foreign FMU's
        # crash reported by its isolated process) and would only be run again; a worker
        # that dies is Dask's own business (its tasks go to another worker)
        futures = [self.client.submit(fn, *a, pure=False) for a in args_list]
        for _ in as_completed(futures):
            if progress:
                progress(1)
        return self.client.gather(futures)

    def close(self, abandon: bool = False):
        """Close the client and the cluster; with ``abandon`` (a study given up at a
        signal), the cluster's workers are killed first, no other signal interrupts, and
        what the closing raises (a nanny killed while it starts) does not replace the
        signal."""
        if not abandon:
            return self._close(kill=False)
        with _shielded(), contextlib.suppress(Exception):
            self._close(kill=self.cluster is not None)

    def _close(self, kill: bool):
        try:
            if self.client is not None:
                self.client.close()
            with _workers_killed() if kill else contextlib.nullcontext():
                if self.cluster is not None:
                    self.cluster.close()
        finally:
            if self.scratch is not None:
                shutil.rmtree(self.scratch, ignore_errors=True)
            if self._config is not None:
                self._config.__exit__(None, None, None)
                self._config = None

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        self.close(abandon=isinstance(value, KeyboardInterrupt))
