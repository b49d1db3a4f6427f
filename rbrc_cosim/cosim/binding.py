"""The thin FMU layer: fmpy reads, extracts and instantiates; the hot loop calls the
library's fmi2SetReal / fmi2GetReal / fmi2DoStep directly through ctypes prototypes we set
up ourselves, with preallocated value-reference arrays.

A new :class:`Slave` per run: fmpy's ``freeInstance`` unloads the shared library, so an
instance object is never reused.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rbrc_cosim.cosim.kernel import CALLS
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.specs import FmuSpec
from rbrc_cosim.io.archive import extract

_c_double_p = ctypes.c_void_p  # value arrays are passed as raw addresses (numpy buffers)


@dataclass
class Unpacked:
    """An FMU file, checked against the spec it must implement, and extracted once."""

    path: Path
    spec: FmuSpec
    unzipdir: str
    guid: str
    identifier: str
    library: str
    vr: dict[str, int]
    variable_step: bool = True     # canHandleVariableCommunicationStepSize
    variables: dict = field(default_factory=dict)   # name -> fmpy's ModelVariable
    dependencies: dict = field(default_factory=dict)  # output name -> its inputs' names
    #                                                   (None: every input, FMI's default)
    default_step: float | None = None                 # the DefaultExperiment's stepSize
    ours: bool = False            # built by this package into its cache: run in-process


_UNPACKED: dict[tuple[str, str], Unpacked] = {}
def _extract_root() -> str:
    """The folder every FMU this process extracts goes into (fmpy's own extraction
    leaves a folder per FMU behind): :func:`rbrc_cosim.scratch.root`."""
    from rbrc_cosim.scratch import root
    return root()


def unpack(path: str | Path, spec: FmuSpec | None = None) -> Unpacked:
    """Read and extract ``path``; check that it has the spec's variables (any FMU 2.0
    co-simulation FMU without a spec: a component of a system)."""
    import fmpy
    path = Path(path)
    key = (str(path.resolve()), spec.model_name if spec else "")
    if key in _UNPACKED:
        return _UNPACKED[key]
    if not path.is_file():
        raise ProblemError(f"FMU '{path}' does not exist")
    if not zipfile.is_zipfile(path):
        raise ProblemError(f"'{path}' is not an FMU (not a zip archive)")
    # extracted by our own bounded, contained extraction (io.archive), then read from
    # the folder: fmpy's would write an entry of any size, and raise a bare Exception on
    # an absolute or backslashed name
    unzipdir = tempfile.mkdtemp(prefix=f"{path.stem[:40]}-", dir=_extract_root())
    extract(path, Path(unzipdir), "FMU")
    try:
        md = fmpy.read_model_description(unzipdir, validate=False)
    except Exception as e:  # fmpy raises several kinds for broken files
        raise ProblemError(f"'{path}' is not a readable FMU: {e}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise ProblemError(f"'{path}': need an FMI 2.0 co-simulation FMU, got FMI "
                           f"{md.fmiVersion}{'' if md.coSimulation else ' without co-simulation'}")
    have = {v.name: v for v in md.modelVariables}
    missing, wrong = [], []
    for group, causality in (((spec.parameters, "parameter"), (spec.inputs, "input"),
                              (spec.outputs, "output")) if spec else ()):
        for v in group:
            if v.name not in have:
                missing.append(v.name)
            elif have[v.name].causality != causality or have[v.name].type != v.type:
                wrong.append(f"{v.name} ({have[v.name].causality} {have[v.name].type})")
    if missing or wrong:
        raise ProblemError(
            f"FMU '{path}' does not match {spec.model_name}: "
            + (f"missing variables {missing[:8]}{' …' if len(missing) > 8 else ''}"
               if missing else "")
            + ("; " if missing and wrong else "")
            + (f"wrong causality or type: {wrong[:8]}" if wrong else ""))
    ident = md.coSimulation.modelIdentifier
    lib = Path(unzipdir) / "binaries" / "linux64" / f"{ident}.so"
    if not lib.is_file():
        folder = Path(unzipdir) / "binaries"
        has = sorted(d.name for d in folder.iterdir() if d.is_dir()) if folder.is_dir() else []
        raise ProblemError(f"FMU '{path}' has no binary for this platform (linux64: "
                           f"binaries/linux64/{lib.name}); it has "
                           f"{', '.join(has) if has else 'no binaries at all'}")
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    deps = {o.variable.name: (None if o.dependencies is None else
                              tuple(d.name for d in o.dependencies if d.name in inputs))
            for o in md.outputs}
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    u = Unpacked(path, spec, unzipdir, md.guid, ident, str(lib),
                 {v.name: v.valueReference for v in md.modelVariables},
                 bool(md.coSimulation.canHandleVariableCommunicationStepSize), have, deps,
                 float(step) if step else None)
    u.ours = built_here(path)
    _UNPACKED[key] = u
    return u


def built_here(path: Path) -> bool:
    """Whether ``path`` is one of our FMUs as our build wrote it: in the build cache, with
    the sha256 its build recorded. Any other FMU (the user's, or ours copied and perhaps
    changed) is foreign and runs in a process of its own (:mod:`rbrc_cosim.cosim.isolation`)."""
    from rbrc_cosim.fmu.build import cache_dir, intact
    try:
        inside = path.resolve().parent == cache_dir().resolve()
    except OSError:
        return False
    return inside and intact(path.resolve())


REQUIRED = ("fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate", "fmi2FreeInstance",
            "fmi2SetupExperiment", "fmi2EnterInitializationMode",
            "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2SetReal", "fmi2GetReal",
            "fmi2DoStep")   # what a co-simulation run calls
# the set-up calls, numbered after the loop's own (the watchdog's trace names a call by number)
SETUP_CALLS = ("fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
               "fmi2SetReal", "fmi2ExitInitializationMode", "fmi2Terminate",
               "fmi2FreeInstance")
ALL_CALLS = CALLS + SETUP_CALLS
_TRACE: list = []       # in an isolated run's process: its Trace (cosim.isolation)
STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
WARNINGS_SHOWN = 5            # per instance; the rest are counted
_log = logging.getLogger("rbrc_cosim.fmu")


def fmu_name(path, identifier: str, instance: str) -> str:
    """How every message names an FMU instance."""
    return f"FMU '{path}' ({identifier}, instance '{instance}')"


class FmuError(ProblemError):
    """An FMU failed a call (fmi2Discard, fmi2Error, fmi2Fatal), crashed or hung: which
    FMU, which call, at which time, and the last lines of its log. The message says it for
    a person; the fields say it for a program: ``fmu`` (the file), ``instance``, ``call``
    (the FMI function; None before the first), ``status`` (``fmi2Error``, ``SIGSEGV``,
    ``timeout``, ``exit 3``, …) and ``time`` (the model time, s; None outside a step)."""

    def __init__(self, message: str, *, fmu: str | None = None, instance: str | None = None,
                 call: str | None = None, status: str | None = None,
                 time: float | None = None):
        super().__init__(message)
        self.fmu, self.instance, self.call = fmu, instance, call
        self.status, self.time = status, time

    def fields(self) -> dict:
        return {"fmu": self.fmu, "instance": self.instance, "call": self.call,
                "status": self.status, "time": self.time}


class FmuLog:
    """The messages an FMU instance logs through the fmi2CallbackLogger (the last 20)."""

    def __init__(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        self.lines: list[str] = []
        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._record)   # kept alive with the instance
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

    def _record(self, env, instance, status, category, message):
        # one line per message: an FMU's own line breaks and control characters would
        # break the one-line error it ends up in
        text = " ".join((message or b"").decode("utf-8", "replace").split())
        text = "".join(ch if ch.isprintable() else "?" for ch in text)[:500]
        label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
        self.lines = (self.lines + [f"[{label}] {text}"])[-20:]

    def tail(self, n: int = 3) -> str:
        return " | ".join(self.lines[-n:]) if self.lines else "(it logged nothing)"


class _Functions:
    """ctypes prototypes for the three hot-loop functions of one shared library."""

    _cache: dict[str, "_Functions"] = {}

    def __init__(self, library: str):
        try:
            lib = ctypes.CDLL(library)
            missing = [f for f in REQUIRED if not hasattr(lib, f)]
        except OSError as e:
            raise ProblemError(f"the FMU's binary '{library}' cannot be loaded (built for "
                               f"another platform or architecture?): {e}") from None
        if missing:
            raise ProblemError(f"the FMU's binary '{library}' lacks the FMI 2.0 function(s) "
                               f"{', '.join(missing)}")
        self.lib = lib
        self.set_real = lib.fmi2SetReal
        self.set_real.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, _c_double_p]
        self.set_real.restype = ctypes.c_int
        self.get_real = lib.fmi2GetReal
        self.get_real.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, _c_double_p]
        self.get_real.restype = ctypes.c_int
        self.do_step = lib.fmi2DoStep
        self.do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.do_step.restype = ctypes.c_int

    @classmethod
    def of(cls, library: str) -> "_Functions":
        if library not in cls._cache:
            cls._cache[library] = cls(library)
        return cls._cache[library]


class Port:
    """A preallocated set of value references with a value buffer: one FMI call moves all."""

    def __init__(self, slave: "Slave", names: list[str]):
        self.vr = np.array([slave.unpacked.vr[n] for n in names], dtype=np.uint32)
        self.values = np.zeros(len(names))
        self.n = len(names)
        self.vr_addr = self.vr.ctypes.data
        self.addr = self.values.ctypes.data


class Slave:
    """One instance of an FMU for one run."""

    def __init__(self, unpacked: Unpacked, name: str, parameters: dict[str, float],
                 start_time: float = 0.0, index: int = -1):
        from fmpy.fmi2 import FMU2Slave
        self.unpacked = unpacked
        self.name = name
        self.index = index            # the component's number in its system (the trace)
        self.failed = False           # a call returned fmi2Error or fmi2Fatal
        self.f = _Functions.of(unpacked.library)   # every function it needs is there
        self.log = FmuLog()
        self.warnings = 0
        self._alive = False
        self._fmpy = FMU2Slave(guid=unpacked.guid, unzipDirectory=unpacked.unzipdir,
                               modelIdentifier=unpacked.identifier, instanceName=name)
        try:
            with self.calling("fmi2Instantiate"):
                self._fmpy.instantiate(callbacks=self.log.callbacks, loggingOn=True)
        except Exception:
            raise self.error("fmi2Instantiate", None) from None
        self._alive = True
        try:
            with self.calling("fmi2SetupExperiment", start_time):
                self._fmpy.setupExperiment(startTime=start_time)
            with self.calling("fmi2EnterInitializationMode", start_time):
                self._fmpy.enterInitializationMode()
            integer = [n for n in parameters if unpacked.variables[n].type == "Integer"]
            real = [n for n in parameters if n not in integer]
            if real:
                with self.calling("fmi2SetReal", start_time):
                    self._fmpy.setReal([unpacked.vr[n] for n in real],
                                       [float(parameters[n]) for n in real])
            if integer:
                with self.calling("fmi2SetReal", start_time):   # traced as the setting
                    self._fmpy.setInteger([unpacked.vr[n] for n in integer],
                                          [int(parameters[n]) for n in integer])
            with self.calling("fmi2ExitInitializationMode", start_time):
                self._fmpy.exitInitializationMode()
        except Exception as e:
            call = getattr(e, "function", "its initialisation")
            status = getattr(e, "status", None)
            self.failed = status is None or status >= 3
            self.free()
            raise self.error(call, status) from None
        self.component = self._fmpy.component

    @contextlib.contextmanager
    def calling(self, call: str, t: float = float("nan")):
        """A set-up call, traced for the watchdog of an isolated run (odd ``seq`` while
        it is under way); nothing is traced in-process."""
        tr = _TRACE[0] if _TRACE else None
        if tr is not None:
            tr.unit, tr.call, tr.t = self.index, len(CALLS) + SETUP_CALLS.index(call), t
            tr.seq += 1
        try:
            yield
        finally:
            if tr is not None:
                tr.seq += 1

    def error(self, call: str, status: int | None, t: float | None = None) -> FmuError:
        self.failed = status is None or status >= 3
        what = STATUS[status] if status is not None and 0 <= status < len(STATUS) else "failure"
        when = f" at t = {t:.6g} s" if t is not None else ""
        return FmuError(f"{fmu_name(self.unpacked.path, self.unpacked.identifier, self.name)}"
                        f": {call} returned {what}{when}; its log: {self.log.tail()}",
                        fmu=str(self.unpacked.path), instance=self.name, call=call,
                        status=what, time=t)

    def status(self, st: int, call: str, t: float | None = None) -> None:
        """Act on a call's status: fmi2Warning is logged and the run goes on; anything
        else but fmi2OK ends the run with :class:`FmuError`."""
        if st == 1:
            self.warnings += 1
            if self.warnings <= WARNINGS_SHOWN:
                when = f" at t = {t:.6g} s" if t is not None else ""
                _log.warning("FMU %s (instance '%s'): %s returned fmi2Warning%s: %s%s",
                             self.unpacked.identifier, self.name, call, when,
                             self.log.tail(1), " (further warnings not shown)"
                             if self.warnings == WARNINGS_SHOWN else "")
            return
        if st:
            raise self.error(call, st, t)

    def warned(self, count: int, call: str, t: float) -> None:
        """Log the fmi2Warning returns the master's C loop counted (and went on past)."""
        self.warnings += count
        more = f" ({count - 1} more, not shown)" if count > 1 else ""
        _log.warning("FMU %s (instance '%s'): %s returned fmi2Warning at t = %.6g s: %s%s",
                     self.unpacked.identifier, self.name, call, t, self.log.tail(1), more)

    def port(self, names: list[str]) -> Port:
        return Port(self, names)

    def set(self, port: Port) -> None:
        st = self.f.set_real(self.component, port.vr_addr, port.n, port.addr)
        if st:
            self.status(st, "fmi2SetReal")

    def get(self, port: Port, addr: int | None = None) -> None:
        st = self.f.get_real(self.component, port.vr_addr, port.n,
                             port.addr if addr is None else addr)
        if st:
            self.status(st, "fmi2GetReal")

    def step(self, t: float, h: float) -> None:
        """fmi2DoStep from t over h (outside the hot loop, which calls it directly and
        passes a non-zero status to :meth:`status`)."""
        st = self.f.do_step(self.component, t, h, 1)
        if st:
            self.status(st, "fmi2DoStep", t)

    def free(self) -> None:
        """fmi2Terminate and fmi2FreeInstance; after fmi2Error or fmi2Fatal only
        fmi2FreeInstance, the one call FMI 2.0 allows there besides fmi2Reset (section
        4.2.4's state machine)."""
        if self._alive:
            self._alive = False
            if not self.failed:
                try:
                    with self.calling("fmi2Terminate"):
                        self._fmpy.terminate()
                except Exception:     # an FMU that refuses to terminate is freed anyway
                    pass
            with self.calling("fmi2FreeInstance"):
                self._fmpy.freeInstance()
