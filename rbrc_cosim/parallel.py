"""How the numerical work uses the machine's cores.

Two measured facts decide it (a 2-core machine, 2026-12-15):

- The design model's matrices are small (tens to a few hundred rows), and OpenBLAS's own
  threads cost more than they give at these sizes: a 40-storey closed-loop gradient took
  32 ms with two BLAS threads and 8.4 ms with one. So BLAS runs on one thread.
- A pool of Python threads over independent rows of work (a Hessian's points) gained
  nothing: the work between LAPACK calls holds the GIL. So rows are shared with worker
  processes instead.

:func:`computing` sets both up for a block of work (the CLI runs every command in one).
:func:`split_rows` then evaluates ``obj.method(rows[part], ...)`` for contiguous parts of
the rows, the first part in this process and the others in worker processes (started on
first use, with ``spawn``), and joins the results in order. Each row's numbers are
computed by the same code in every process, so they do not depend on the number of
workers. The object is pickled once to a file in a temporary folder, which the workers
read once; the folder is made at the first such file and goes when the block ends
(a process killed outright leaves it in the system's temporary folder).

``RBRC_WORKERS=n`` sets the number of processes (1: this one only). A script of one's own
that calls the library inside ``computing()`` needs the usual ``if __name__ ==
"__main__":`` guard, since ``spawn`` starts each worker by importing the script's module.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import shutil
import signal
import tempfile
import weakref
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

from threadpoolctl import threadpool_limits


def cores() -> int:
    """The number of processes: ``RBRC_WORKERS`` if set, else the cores this process may
    use."""
    env = os.environ.get("RBRC_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:              # not on Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class _Session:
    workers: int
    folder: str | None = None       # made when the first object is pickled
    pool: ProcessPoolExecutor | None = None
    files: weakref.WeakKeyDictionary = field(default_factory=weakref.WeakKeyDictionary)
    broken: bool = False


_session: _Session | None = None
_depth = 0            # computing() blocks open


@contextmanager
def computing(workers: int | None = None) -> Iterator[None]:
    """BLAS on one thread, and (``workers`` > 1, default :func:`cores`) worker processes
    for :func:`split_rows`, for the duration of the block."""
    global _session, _depth
    n = cores() if workers is None else max(1, int(workers))
    previous = _session
    if not _pinned_by_environment():
        _load_blas()
    with threadpool_limits(limits=1, user_api="blas"):
        session = _Session(n) if n > 1 else None
        _session = session
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
            _session = previous
            if session is not None:
                if session.pool is not None:
                    session.pool.shutdown(wait=True, cancel_futures=True)
                if session.folder is not None:
                    shutil.rmtree(session.folder, ignore_errors=True)


def active() -> bool:
    """Inside a :func:`computing` block (of this process)."""
    return _depth > 0


def parallel() -> int:
    """How many processes :func:`split_rows` would use now (1: none but this one)."""
    return _session.workers if _session is not None and not _session.broken else 1


def split_rows(obj, method: str, rows, *args) -> list:
    """``getattr(obj, method)(rows[a:b], *args)`` for contiguous parts a:b of ``rows``, the
    first here and the others on the worker processes, the lists joined in row order.
    Without workers (outside :func:`computing`, or one core), one call here."""
    s = _session
    n = len(rows)
    parts = min(parallel(), n)
    if parts < 2:
        return getattr(obj, method)(rows, *args)
    bounds = [n * k // parts for k in range(parts + 1)]
    try:
        if s.pool is None:
            from rbrc_cosim.scratch import root
            root()                       # the workers' folders go inside this one's
            s.pool = ProcessPoolExecutor(s.workers - 1, multiprocessing.get_context("spawn"),
                                         initializer=_start_worker)
        path = s.files.get(obj)
        if path is None:
            if s.folder is None:
                s.folder = tempfile.mkdtemp(prefix="rbrc-work-")
            path = os.path.join(s.folder, f"{len(os.listdir(s.folder))}.pickle")
            with open(path, "wb") as f:
                pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
            s.files[obj] = path
        futures = [s.pool.submit(_run, path, method, rows[bounds[k]:bounds[k + 1]], args)
                   for k in range(1, parts)]
    except (OSError, BrokenProcessPool, pickle.PicklingError):
        s.broken = True              # no workers after all: everything here
        return getattr(obj, method)(rows, *args)
    here = getattr(obj, method)(rows[:bounds[1]], *args)
    out = list(here)
    for k, fut in enumerate(futures, start=1):
        try:
            out += fut.result()
        except BrokenProcessPool:    # a worker died: its part here
            s.broken = True
            out += getattr(obj, method)(rows[bounds[k]:bounds[k + 1]], *args)
    return out


_limits = None
_objects: dict[str, object] = {}


BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pin_blas_threads() -> None:
    """One BLAS thread for the whole process, set before any BLAS library loads (the
    ``rbrc`` command's start): then :func:`computing` need not load numpy's and scipy's
    BLAS up front to limit them (0.3 s that every command paid, ``rbrc example list``
    included)."""
    for var in BLAS_THREADS:
        os.environ.setdefault(var, "1")


def _pinned_by_environment() -> bool:
    import sys
    loaded = "numpy" in sys.modules or "scipy.linalg" in sys.modules
    return not loaded and all(os.environ.get(v) == "1" for v in BLAS_THREADS)


def _load_blas() -> None:
    """Load numpy's and scipy's BLAS (two libraries) so that a limit reaches both: the
    limit applies only to what is loaded when it is set."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401


def _start_worker() -> None:
    global _limits
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent handles Ctrl-C
    for var in BLAS_THREADS:
        os.environ[var] = "1"                        # read when the libraries load
    _load_blas()
    _limits = threadpool_limits(limits=1, user_api="blas")


def _run(path: str, method: str, rows, args) -> list:
    obj = _objects.get(path)
    if obj is None:
        if len(_objects) > 8:
            _objects.clear()
        with open(path, "rb") as f:
            obj = _objects[path] = pickle.load(f)
    return list(getattr(obj, method)(rows, *args))
