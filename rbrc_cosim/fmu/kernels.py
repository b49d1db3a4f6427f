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

from rbrc_cosim.fmu.build import BuildError, _compiler_version, cache_dir, compiler
from rbrc_cosim.io.atomic import atomic_path


@functools.lru_cache(maxsize=None)
def compiled_library(package: str, source: str, cflags: tuple | list,
                     what: str) -> ctypes.CDLL:
    """``source`` of ``package`` compiled with ``cflags`` (a shared library), loaded.
    ``what`` names it in a failure's message."""
    cc = compiler()
    src = resources.files(package).joinpath(source).read_bytes()
    h = hashlib.sha256(src)
    for part in (" ".join(cflags), _compiler_version(cc)):
        h.update(part.encode())
    stem = source.rsplit(".", 1)[0]
    target = cache_dir().parent / "kernels" / f"{stem}-{h.hexdigest()[:16]}.so"
    if not target.is_file():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(prefix="rbrc-kernel-") as tmp:
                (Path(tmp) / source).write_bytes(src)
                r = subprocess.run([cc, *cflags, source, "-o", "kernel.so", "-lm"], cwd=tmp,
                                   capture_output=True, text=True)
                if r.returncode != 0:
                    raise BuildError(f"compiling {what} failed:\n{r.stderr}")
                with atomic_path(target) as part:
                    Path(part).write_bytes((Path(tmp) / "kernel.so").read_bytes())
        except OSError as e:
            raise BuildError(f"cannot write the cache '{target.parent}': {e.strerror or e} "
                             "(set RBRC_CACHE_DIR to a writable folder)") from None
    return ctypes.CDLL(str(target))
