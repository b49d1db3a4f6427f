"""Compiled helpers that are not FMUs (the master's loop, the likelihood's state-space
filter): C sources shipped as package data, compiled with gcc on first use, cached beside
the FMUs by the hash of the source, the flags and the compiler's version, written under a
temporary name and renamed, and loaded with ctypes."""

from __future__ import annotations

import ctypes
import functools
import hashlib
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

from rbrc_cosim.fmu.build import (BuildError, CompileError, _compiler_version, cache_dir,
                                  compiler, sanitizer_flags, warning_flags)
from rbrc_cosim.io.atomic import atomic_path


@functools.lru_cache(maxsize=None)
def compiled_library(package: str, source: str, cflags: tuple | list,
                     what: str) -> ctypes.CDLL:
    """``source`` of ``package`` compiled with ``cflags`` (a shared library), loaded.
    ``what`` names it in a failure's message."""
    src = resources.files(package).joinpath(source).read_bytes()
    return compiled_source(src, source, cflags, what)


def compiled_source(src: bytes, source: str, cflags: tuple | list, what: str) -> ctypes.CDLL:
    """C source text ``src`` (named ``source``) compiled with ``cflags`` into the cache
    (by the hash of the text, the flags and the compiler's version), loaded."""
    cc = compiler()
    cflags = tuple(cflags) + warning_flags() + sanitizer_flags()
    h = hashlib.sha256(src)
    for part in (" ".join(cflags), _compiler_version(cc)):
        h.update(part.encode())
    stem = source.rsplit(".", 1)[0]
    target = cache_dir().parent / "kernels" / f"{stem}-{h.hexdigest()[:16]}.so"
    if not target.is_file():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(prefix=".build-", dir=target.parent) as tmp:
                (Path(tmp) / source).write_bytes(src)
                r = subprocess.run([cc, *cflags, source, "-o", "kernel.so", "-lm"], cwd=tmp,
                                   capture_output=True, text=True)
                if r.returncode != 0:
                    raise CompileError(what, r.stderr)
                with atomic_path(target) as part:
                    Path(part).write_bytes((Path(tmp) / "kernel.so").read_bytes())
        except OSError as e:
            raise BuildError(f"cannot write the cache '{target.parent}': {e.strerror or e} "
                             "(set RBRC_CACHE_DIR to a writable folder)") from None
    return ctypes.CDLL(str(target))


def check_layout(structs: dict, source: bytes, label: str) -> None:
    """Check ctypes mirrors of C structs against the C compiler's own layout: a probe
    generated from the ctypes fields (``sizeof`` and each ``offsetof``), compiled with
    ``source`` (which defines the structs) and cached like the kernels. ``structs`` maps
    each C typedef name to its ctypes class. A mismatch is an internal error naming the
    field: the loop would otherwise read and write the wrong bytes."""
    lines = [source.decode(), "", "#include <stddef.h>"]
    for i, (cname, cls) in enumerate(structs.items()):
        items = [f"sizeof({cname})"] + [f"offsetof({cname}, {f[0]})" for f in cls._fields_]
        lines.append(f"__attribute__((visibility(\"default\"))) size_t rbrc_layout_{i}(int k)"
                     f" {{ static const size_t t[] = {{{', '.join(items)}}}; return t[k]; }}")
    lib = compiled_source("\n".join(lines).encode(), f"{label}_layout.c",
                          ("-std=c99", "-O0", "-shared", "-fPIC"), f"the layout probe of {label}")
    for i, (cname, cls) in enumerate(structs.items()):
        fn = getattr(lib, f"rbrc_layout_{i}")
        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_size_t
        if fn(0) != ctypes.sizeof(cls):
            raise RuntimeError(f"{label}: {cname} is {fn(0)} bytes in C and "
                               f"{ctypes.sizeof(cls)} in its ctypes mirror {cls.__name__}")
        for k, f in enumerate(cls._fields_, start=1):
            if fn(k) != getattr(cls, f[0]).offset:
                raise RuntimeError(f"{label}: {cname}.{f[0]} is at offset {fn(k)} in C and "
                                   f"{getattr(cls, f[0]).offset} in {cls.__name__}")
