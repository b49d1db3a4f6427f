"""FMUs that are not ours run in a process of their own, watched.

A foreign FMU is code we did not write: a segfault, ``abort()`` or ``exit()`` in
fmi2DoStep would take the whole command down with no message, and a call that never
returns would hang it past Ctrl-C. So a run of a system with any foreign component
(:func:`~rbrc_cosim.cosim.binding.built_here` is false) is done in a child process
forked for that run, the design of FMPy's remoting and libcosim's proxy FMUs carried one
level up: the whole run, not each call, crosses the process boundary. The master's C loop
runs unchanged in the child, at its in-process speed per step; what isolation costs is
one ``fork`` and the result's transfer per run (``bench/cosim_speed.py`` prints both).

The child reports each FMU call before and after it in a small shared page
(:class:`~rbrc_cosim.cosim.kernel.Trace`: odd ``seq`` while a call is under way). The
parent watches the page: a call that has not returned within its timeout (the set-up
calls' and the steps' own, ``[cosim] fmu_timeout`` / ``--fmu-timeout``) gets the child
killed; a child that dies names the FMU, the call, the time and the signal or exit code.
Either ends in one :class:`~rbrc_cosim.cosim.binding.FmuError` (exit code 2), with
nothing left behind: the child is reaped and the extracted FMUs are the parent's to
remove. The child's standard output is its standard error, so an FMU's ``printf`` cannot
break ``--json``.
"""

from __future__ import annotations

import ctypes
import faulthandler
import logging
import math
import mmap
import os
import pickle
import select
import signal
import sys
import time
from dataclasses import dataclass

from rbrc_cosim.cosim import binding
from rbrc_cosim.cosim.binding import ALL_CALLS, CALLS, FmuError, fmu_name
from rbrc_cosim.cosim.kernel import Trace
from rbrc_cosim.errors import ProblemError

POLL = 0.05              # s between the watchdog's looks at the trace


@dataclass(frozen=True)
class Timeouts:
    """Seconds an FMU call may take: the loop's calls (SetReal, GetReal, DoStep) and the
    set-up calls (Instantiate through ExitInitializationMode, Terminate, FreeInstance)."""

    step: float = 10.0
    setup: float = 60.0

    def of(self, call: int) -> float:
        return self.step if call < len(CALLS) else self.setup


@dataclass(frozen=True)
class Who:
    """How a component is named in a message."""

    path: str
    identifier: str
    name: str

    def __str__(self) -> str:
        return fmu_name(self.path, self.identifier, self.name)


def _signal_name(signum: int) -> str:
    try:
        return f"{signal.Signals(signum).name}, signal {signum}"
    except ValueError:
        return f"signal {signum}"


def _where(trace: Trace, who: list[Who]) -> tuple[str, str]:
    """(the FMU, "fmi2DoStep at t = … s") of the call the trace names."""
    unit = int(trace.unit)
    what = str(who[unit]) if 0 <= unit < len(who) else "an FMU"
    call = ALL_CALLS[trace.call] if 0 <= trace.call < len(ALL_CALLS) else "a call"
    t = float(trace.t)
    return what, call + (f" at t = {t:.6g} s" if math.isfinite(t) else "")


def _fields(trace: Trace, who: list[Who], status: str) -> dict:
    """:class:`FmuError`'s fields for the call the trace names."""
    unit = int(trace.unit)
    w = who[unit] if 0 <= unit < len(who) else None
    t = float(trace.t)
    return {"fmu": w.path if w else None, "instance": w.name if w else None,
            "call": ALL_CALLS[trace.call] if 0 <= trace.call < len(ALL_CALLS) else None,
            "status": status, "time": t if math.isfinite(t) else None}


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


class _Collect(logging.Handler):
    """The child's log records (an FMU's fmi2Warning), sent to the parent to be logged
    there: the child's stderr may not be the command's (a test's captured stream)."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records: list[tuple[str, int, str]] = []

    def emit(self, record):
        self.records.append((record.name, record.levelno, record.getMessage()))


def _child(fn, args, trace: Trace, w: int) -> None:
    """The forked process: run, send the pickled outcome, leave without the parent's
    atexit handlers (they remove the parent's extracted FMUs)."""
    code = 0
    try:
        # the FMU's crash is the parent's to report, in one line: no dump of Python's
        # fault handler (on under pytest and PYTHONFAULTHANDLER)
        faulthandler.disable()
        os.dup2(2, 1)                             # an FMU's stdout goes to our stderr
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        binding._TRACE[:] = [trace]
        log = logging.getLogger("rbrc_cosim")
        collect = _Collect()
        log.handlers[:] = [collect]
        log.propagate = False
        try:
            outcome = ("ok", fn(*args), collect.records)
        except ProblemError as e:
            fields = e.fields() if isinstance(e, FmuError) else {}
            outcome = ("problem", (str(e), fields), collect.records)
        except BaseException as e:                # noqa: BLE001 - reported to the parent
            outcome = ("internal", f"{type(e).__name__}: {e}", collect.records)
        try:
            data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as e:                    # noqa: BLE001
            data = pickle.dumps(("internal", f"the run's result cannot be sent: {e}", []))
        with os.fdopen(w, "wb") as f:
            f.write(data)
    except BaseException:                         # noqa: BLE001
        code = 70
    finally:
        _flush_c_stdio()
        os._exit(code)


def _reap(pid: int) -> int:
    """Kill the child's process group (the child and whatever its FMU started), reap the
    child."""
    _kill_group(pid)
    try:
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:
        return 0


def _kill_group(pid: int) -> None:
    for kill in (os.killpg, os.kill):
        try:
            kill(pid, signal.SIGKILL)
            return
        except (ProcessLookupError, PermissionError):
            continue


def run_isolated(fn, args: tuple, who: list[Who], timeouts: Timeouts):
    """``fn(*args)`` in a forked child watched as the module docstring says; its return
    value, or its :class:`ProblemError` as an :class:`FmuError`, or one for a crash or a
    hang.

    Long, and kept whole: the fork, the child's side and the parent's watch share the
    pipe, the trace page and the child's pid, and every path out (a result, a crash, a
    hang, a signal here) must close and reap them in one place."""
    page = mmap.mmap(-1, ctypes.sizeof(Trace))
    trace = Trace.from_buffer(page)
    trace.seq, trace.unit, trace.call, trace.t = 0, -1, -1, math.nan
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        os.setpgid(0, 0)          # a group of its own: what the FMU starts goes with it
        _child(fn, args, trace, w)
    try:
        os.setpgid(pid, pid)      # (both sides set it: no race with the first kill)
    except OSError:
        pass
    os.close(w)
    chunks: list[bytes] = []
    try:
        seen, since = -1, time.monotonic()
        status = None
        while True:
            ready, _, _ = select.select([r], [], [], POLL)
            if ready:
                data = os.read(r, 1 << 20)
                if not data:
                    break
                chunks.append(data)
                continue
            # the child gone while the pipe stays open (a process the FMU started holds
            # it): what it sent is all there will be
            done, code = os.waitpid(pid, os.WNOHANG)
            if done:
                status = code
                while select.select([r], [], [], 0)[0] and (data := os.read(r, 1 << 20)):
                    chunks.append(data)
                break
            now, seq = time.monotonic(), int(trace.seq)
            if seq != seen:
                seen, since = seq, now
            elif seq % 2 and now - since > timeouts.of(int(trace.call)):
                what, call = _where(trace, who)
                fields = _fields(trace, who, "timeout")
                limit = timeouts.of(int(trace.call))
                _reap(pid)
                pid = 0
                raise FmuError(f"{what} did not return from {call} within {limit:g} s (the "
                               "FMU timeout, --fmu-timeout); its process was stopped",
                               **fields)
        if status is None:
            status = os.waitpid(pid, 0)[1]
        _kill_group(pid)          # processes the FMU left behind (the child is reaped)
        pid = 0
        during, last = bool(trace.seq % 2), _where(trace, who) if trace.seq else None
        how_status = (_signal_name(os.WTERMSIG(status)).split(",")[0]
                      if os.WIFSIGNALED(status) else f"exit {os.WEXITSTATUS(status)}")
        fields = _fields(trace, who, how_status) if trace.seq else {"status": how_status}
    except BaseException:
        if pid:
            _reap(pid)
        raise
    finally:
        os.close(r)
        del trace
        page.close()
    outcome = None
    if chunks:
        try:
            outcome = pickle.loads(b"".join(chunks))
        except Exception:                          # noqa: BLE001 - a torn message
            outcome = None
    if outcome is not None and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
        kind, value, records = outcome
        for name, level, message in records:
            logging.getLogger(name).log(level, "%s", message)
        if kind == "ok":
            return value
        if kind == "problem":
            message, problem_fields = value
            raise FmuError(message, **problem_fields)
        raise RuntimeError(f"in the isolated co-simulation: {value}")
    how = (f"crashed ({_signal_name(os.WTERMSIG(status))})" if os.WIFSIGNALED(status)
           else f"ended its process (exit code {os.WEXITSTATUS(status)})")
    if last is None:
        raise FmuError(f"the co-simulation's process {how} before its first FMU call",
                       **fields)
    what, call = last
    tail = "; it ran in a process of its own, which was cleaned up"
    if during:
        raise FmuError(f"{what} {how} in {call}{tail}", **fields)
    raise FmuError(f"{what}: the co-simulation's process {how} after {call}{tail}",
                   **fields)
