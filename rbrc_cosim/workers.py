"""The worker processes of a local Dask cluster: how they start, and how a study given up
at a signal stops them.

The interface is three calls:

- :func:`start_method` before a cluster starts: the workers are forked from a fork server
  that ignores SIGINT (a terminal's Ctrl-C reaches the whole process group; only this
  process then takes it, and closes the cluster), started in the environment Dask gives
  a worker it spawns, with Dask's preload imported. It returns the start method for
  Dask's ``distributed.worker.multiprocessing-method``.
- :class:`Cluster`, a LocalCluster that this module can find again, even one whose start
  was interrupted (its constructor raised).
- :func:`abandon` after a signal: every such cluster closed quietly with its workers
  killed, and no worker forked after it until the next :func:`start_method`.

The standard library's fork server has no public way to refuse a fork, so
:func:`_workers_killed` swaps its module's ``connect_to_new_process`` for one that
refuses, and :func:`start_method` puts it back; nothing else here patches a library.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import signal
import threading
import weakref

SOCKET_PATH = 107        # bytes an AF_UNIX socket's path may hold (Linux: 108 with its NUL)
_CLUSTERS: "weakref.WeakSet" = weakref.WeakSet()   # every Cluster of this process
_CONNECT: list = []      # the fork server's client, while _refuse stands in for it


def start_method() -> str:
    """``forkserver`` with the server running (module docstring), or ``spawn`` where
    there is no fork server (Windows); this process takes SIGINT meanwhile, except for
    the milliseconds in which the server is spawned (it inherits SIGINT ignored)."""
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
        get_mp_context()     # sets Dask's preload for the server
        _short_socket_folder()
        with ignoring(signal.SIGINT):
            forkserver.ensure_running()
    return "forkserver"


def _short_socket_folder() -> None:
    """multiprocessing's temporary folder (where the fork server's socket goes) in /tmp
    (or /var/tmp, /dev/shm) when TMPDIR is so long that the socket's path would exceed
    an AF_UNIX path; multiprocessing removes it at exit as it would the other."""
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
def ignoring(*signums):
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


def shielded():
    """SIGINT and SIGTERM ignored while a given-up study cleans up, so that a second
    signal cannot interrupt the killing of its workers."""
    return ignoring(signal.SIGINT, signal.SIGTERM)


@functools.cache
def _local_cluster():
    from dask.distributed import LocalCluster

    class Cluster(LocalCluster):
        """A LocalCluster registered in this module before it starts."""

        def __init__(self, *args, **kwargs):
            _CLUSTERS.add(self)
            super().__init__(*args, **kwargs)
    return Cluster


def cluster(**kwargs):
    """A LocalCluster (``kwargs`` as Dask's) that :func:`abandon` can find, even when its
    start is interrupted."""
    return _local_cluster()(**kwargs)


def _kill_forks() -> None:
    """SIGKILL this process's fork server and the workers forked from it. The server is
    suspended first, so that none is forked between the count and the kill. Each is
    waited for until it is dead (a zombie: not reaped here), so that the next cluster
    finds the server dead and starts another."""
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
    _wait_dead(servers, forks, 2.0)


def _wait_dead(servers, forks, seconds: float) -> None:
    """Until each process is gone or a zombie, at most ``seconds``: the ``servers``
    (this process's children) waitable, the ``forks`` (their children) zombies."""
    import time

    import psutil

    def alive(p):
        if p in waitable:
            # waitable, not reaped (the fork server's own check reaps it): psutil's
            # "zombie" is only the first thread's, while the others are still dying
            with contextlib.suppress(ChildProcessError):
                return os.waitid(os.P_PID, p.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) \
                    is None
            return False
        try:
            return p.status() != psutil.STATUS_ZOMBIE
        except psutil.Error:
            return False
    waitable = servers if hasattr(os, "waitid") else []
    procs = servers + forks
    end = time.monotonic() + seconds
    while any(alive(p) for p in procs) and time.monotonic() < end:
        time.sleep(0.01)


def _refuse(fds):
    raise OSError("no new worker: the study was given up")


def _accept_forks() -> None:
    """The fork server's own client back, for a new cluster."""
    if _CONNECT:
        from multiprocessing import forkserver
        forkserver.connect_to_new_process = _CONNECT.pop()


@contextlib.contextmanager
def workers_killed():
    """The workers killed before the block (a cluster's closing) and after it, and no
    worker forked from then until the next :func:`start_method` (a nanny that starts one
    later is refused)."""
    from multiprocessing import forkserver
    if not _CONNECT:
        _CONNECT.append(forkserver.connect_to_new_process)
        forkserver.connect_to_new_process = _refuse
    try:
        _kill_forks()
        yield
    finally:
        _kill_forks()


def abandon() -> None:
    """Every :class:`Cluster` of this process closed quietly, with its workers killed,
    and distributed's exit hook taken off (it would close a half-started cluster again,
    and what that raises would be printed at exit)."""
    from distributed.deploy import spec
    atexit.unregister(spec.close_clusters)
    with workers_killed():
        for c in list(_CLUSTERS):
            with contextlib.suppress(Exception):
                c.close(timeout=2)


def interrupt_in(e: BaseException) -> KeyboardInterrupt | None:
    """The signal (KeyboardInterrupt, or the CLI's Terminated) behind an exception, when
    a cluster's closing raised another while the signal was handled."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None
