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


@contextlib.contextmanager
def _sigint_ignored():
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def _abandon_clusters() -> None:
    """Close every LocalCluster of this process quietly and take distributed's exit hook
    off. A cluster interrupted while it starts (Ctrl-C in its first seconds, on a slow
    machine) is half made: the exit hook would close it and print a traceback (its
    workers are not yet running: an assertion in distributed, CI 2026-12-21)."""
    import atexit
    from distributed.deploy import spec
    for cluster in list(getattr(spec.SpecCluster, "_instances", ())):
        with contextlib.suppress(Exception):
            cluster.close(timeout=2)
    atexit.unregister(spec.close_clusters)


class Executor:
    """Serial, or a Dask client (a LocalCluster of processes or an existing scheduler)."""

    def __init__(self, workers: int = 0, scheduler: str | None = None):
        self.client = self.cluster = self.scratch = None
        if scheduler or workers > 0:
            from dask.distributed import Client, LocalCluster
            if scheduler:
                if not SCHEDULER.match(scheduler):
                    raise ParameterError("scheduler", f"a Dask scheduler's address is "
                                         f"tcp://HOST:PORT, got '{scheduler}'")
                self.client = connect(scheduler)
            else:
                import dask
                # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which also fixes
                # glibc's mmap threshold at 128 KiB: every larger numpy array is then a fresh
                # mapping, faulted in page by page. An SBC worker spent as long in the
                # kernel as in our code (2026-12-17). glibc's own dynamic thresholds instead.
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
                logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
                # Ctrl-C reaches the terminal's whole process group: the workers start
                # with SIGINT ignored (Python then installs no KeyboardInterrupt handler in
                # them), so that only this process is interrupted and it closes the
                # cluster, instead of each worker printing its own traceback
                try:
                    with _sigint_ignored(), dask.config.set({
                            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                            "temporary-directory": self.scratch}):
                        self.cluster = LocalCluster(
                            n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None, local_directory=self.scratch,
                            scheduler_kwargs={"dashboard": False,
                                              "dashboard_address": "127.0.0.1:0"})
                    self.client = Client(self.cluster)
                except BaseException:      # a signal while the workers start, say
                    with contextlib.suppress(Exception):
                        _abandon_clusters()
                        self.close()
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

    def close(self):
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            if self.scratch is not None:
                shutil.rmtree(self.scratch, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
