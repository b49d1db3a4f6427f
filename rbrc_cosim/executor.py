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

import rbrc_cosim.workers as procs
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


class Executor:
    """Serial, or a Dask client (a LocalCluster of processes or an existing scheduler)."""

    def __init__(self, workers: int = 0, scheduler: str | None = None):
        self.client = self.cluster = self.scratch = self._config = None
        if scheduler is not None:           # '' is a slip, not "no scheduler"
            if not SCHEDULER.match(scheduler):
                raise ParameterError("scheduler", f"a Dask scheduler's address is "
                                     f"tcp://HOST:PORT, got '{scheduler}'")
            self.client = connect(scheduler)
        elif workers > 0:
            self._start_local(workers)

    def _start_local(self, workers: int) -> None:
        """A LocalCluster of ``workers`` single-threaded processes, forked as
        :func:`rbrc_cosim.workers.start_method` says, with:

        - glibc's own malloc thresholds (Dask's MALLOC_TRIM_THRESHOLD_ would fix the mmap
          threshold at 128 KiB, and every larger numpy array would be a fresh mapping);
        - no dashboard, and the scheduler's HTTP server on a free port of the loopback;
        - the workers' scratch space in a folder of the command's, removed by close();
        - Dask's, asyncio's and tornado's logs silenced: a task's error reaches the
          command as an exception and is told there in one line.

        A signal while the workers start abandons the cluster and is raised as itself."""
        import dask
        from dask.distributed import Client

        from rbrc_cosim.scratch import root
        self.scratch = tempfile.mkdtemp(prefix="rbrc-dask-", dir=root())
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")
        for name in ("distributed", "asyncio", "tornado", "tornado.application"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
        config = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                  "temporary-directory": self.scratch}
        try:
            with dask.config.set(config):
                method = procs.start_method()
            # for the cluster's whole life: a nanny that starts a worker later forks it
            # the same way
            config["distributed.worker.multiprocessing-method"] = method
            self._config = dask.config.set(config)
            with (procs.ignoring(signal.SIGINT) if method == "spawn"
                  else contextlib.nullcontext()):
                self.cluster = procs.cluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, local_directory=self.scratch,
                    scheduler_kwargs={"dashboard": False,
                                      "dashboard_address": "127.0.0.1:0"})
            self.client = Client(self.cluster)
        except BaseException as e:
            with procs.shielded(), contextlib.suppress(Exception):
                procs.abandon()
                self.close()
            signal_ = procs.interrupt_in(e)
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
        # crash reported by its isolated process); a worker that dies is Dask's own
        # business (its tasks go to another worker)
        futures = [self.client.submit(fn, *a, pure=False) for a in args_list]
        for _ in as_completed(futures):
            if progress:
                progress(1)
        return self.client.gather(futures)

    def close(self, abandon: bool = False):
        """Close the client and the cluster; with ``abandon`` (a study given up at a
        signal), the cluster's workers are killed first, no other signal interrupts, and
        what the closing raises does not replace the signal."""
        if not abandon:
            return self._close(kill=False)
        with procs.shielded(), contextlib.suppress(Exception):
            self._close(kill=self.cluster is not None)

    def _close(self, kill: bool):
        try:
            if self.client is not None:
                self.client.close()
            with procs.workers_killed() if kill else contextlib.nullcontext():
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
