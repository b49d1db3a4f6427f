"""The thin FMU layer: fmpy reads, extracts and instantiates; the hot loop calls the
library's fmi2SetReal / fmi2GetReal / fmi2DoStep directly through ctypes prototypes we set
up ourselves, with preallocated value-reference arrays.

A new :class:`Slave` per run: fmpy's ``freeInstance`` unloads the shared library, so an
instance object is never reused.
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.fmu.specs import FmuSpec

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


_UNPACKED: dict[tuple[str, str], Unpacked] = {}
_ROOT: list[str] = []        # this process's folder of extracted FMUs, removed at exit


def _extract_root() -> str:
    """One temporary folder per process for every FMU it extracts, removed when the
    process ends (fmpy's own extraction leaves a folder per FMU behind)."""
    if not _ROOT:
        root = tempfile.mkdtemp(prefix="rbrc-fmus-")
        _ROOT.append(root)
        atexit.register(shutil.rmtree, root, True)
    return _ROOT[0]


def unpack(path: str | Path, spec: FmuSpec) -> Unpacked:
    """Read and extract ``path``; check that it has the spec's variables."""
    import fmpy
    path = Path(path)
    key = (str(path.resolve()), spec.model_name)
    if key in _UNPACKED:
        return _UNPACKED[key]
    if not path.is_file():
        raise ProblemError(f"FMU '{path}' does not exist")
    if not zipfile.is_zipfile(path):
        raise ProblemError(f"'{path}' is not an FMU (not a zip archive)")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises several kinds for broken files
        raise ProblemError(f"'{path}' is not a readable FMU: {e}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise ProblemError(f"'{path}': need an FMI 2.0 co-simulation FMU, got FMI "
                           f"{md.fmiVersion}{'' if md.coSimulation else ' without co-simulation'}")
    have = {v.name: v for v in md.modelVariables}
    missing, wrong = [], []
    for group, causality in ((spec.parameters, "parameter"), (spec.inputs, "input"),
                             (spec.outputs, "output")):
        for v in group:
            if v.name not in have:
                missing.append(v.name)
            elif have[v.name].causality != causality or have[v.name].type != "Real":
                wrong.append(f"{v.name} ({have[v.name].causality} {have[v.name].type})")
    if missing or wrong:
        raise ProblemError(
            f"FMU '{path}' does not match {spec.model_name}: "
            + (f"missing variables {missing[:8]}{' …' if len(missing) > 8 else ''}"
               if missing else "")
            + ("; " if missing and wrong else "")
            + (f"wrong causality or type: {wrong[:8]}" if wrong else ""))
    ident = md.coSimulation.modelIdentifier
    try:
        unzipdir = tempfile.mkdtemp(prefix=f"{path.stem[:40]}-", dir=_extract_root())
        fmpy.extract(str(path), unzipdir=unzipdir)
    except (zipfile.BadZipFile, EOFError, OSError) as e:
        raise ProblemError(f"FMU '{path}' cannot be extracted: {e}") from None
    lib = Path(unzipdir) / "binaries" / "linux64" / f"{ident}.so"
    if not lib.is_file():
        raise ProblemError(f"FMU '{path}' has no linux64 binary ({lib.name})")
    u = Unpacked(path, spec, unzipdir, md.guid, ident, str(lib),
                 {v.name: have[v.name].valueReference for v in
                  spec.parameters + spec.inputs + spec.outputs})
    _UNPACKED[key] = u
    return u


class _Functions:
    """ctypes prototypes for the three hot-loop functions of one shared library."""

    _cache: dict[str, "_Functions"] = {}

    def __init__(self, library: str):
        try:
            lib = ctypes.CDLL(library)
            missing = [f for f in ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
                       if not hasattr(lib, f)]
        except OSError as e:
            raise ProblemError(f"the FMU's binary '{library}' cannot be loaded: {e}") from None
        if missing:
            raise ProblemError(f"the FMU's binary '{library}' lacks {', '.join(missing)}")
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
                 start_time: float = 0.0):
        from fmpy.fmi2 import FMU2Slave
        self.unpacked = unpacked
        self._fmpy = FMU2Slave(guid=unpacked.guid, unzipDirectory=unpacked.unzipdir,
                               modelIdentifier=unpacked.identifier, instanceName=name)
        self._fmpy.instantiate()
        self._fmpy.setupExperiment(startTime=start_time)
        self._fmpy.enterInitializationMode()
        if parameters:
            names = list(parameters)
            self._fmpy.setReal([unpacked.vr[n] for n in names],
                               [float(parameters[n]) for n in names])
        self._fmpy.exitInitializationMode()
        self.component = self._fmpy.component
        self.f = _Functions.of(unpacked.library)
        self._alive = True

    def port(self, names: list[str]) -> Port:
        return Port(self, names)

    def set(self, port: Port) -> None:
        if self.f.set_real(self.component, port.vr_addr, port.n, port.addr):
            raise RuntimeError(f"fmi2SetReal failed in {self.unpacked.identifier}")

    def get(self, port: Port, addr: int | None = None) -> None:
        if self.f.get_real(self.component, port.vr_addr, port.n,
                           port.addr if addr is None else addr):
            raise RuntimeError(f"fmi2GetReal failed in {self.unpacked.identifier}")

    def free(self) -> None:
        if self._alive:
            self._fmpy.terminate()
            self._fmpy.freeInstance()
            self._alive = False
