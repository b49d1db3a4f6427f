"""Matrix files a user hands us (``.npy``, ``.npz``, ``.mtx``), read with their sizes bounded
before any data is read.

A header is a claim, not a fact: a ``.npy`` header may claim 10¹² entries, an ``.npz``
member may inflate a thousandfold, a Matrix Market header may claim any size. Each is
checked first against:

- the entries one array may have (``MAX_ENTRIES``: a dense matrix of
  :data:`~rbrc_cosim.model.linear.MAX_DOFS` rows and columns);
- the bytes the whole file may decode to (``RBRC_MAX_EXTRACT_MB``, as for FMU archives);
- the bytes the file really holds (a ``.npy`` shorter than its header says);
- the kind of number: real (bool, integer or float). Complex, object (pickled) and
  structured arrays are refused, never cast.

A FIFO, a device or a socket is refused before it is opened (reading one would block or
never end). Every refusal is a ``ValueError`` naming the field and the file.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from rbrc_cosim.io.archive import max_bytes

MAX_ENTRIES = 5000 * 5000


def regular_file(path: Path, where: str) -> None:
    """A ValueError naming ``where`` unless ``path`` is an existing regular file (after
    symbolic links): :func:`rbrc_cosim.io.text.regular_input`'s checks."""
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.io.text import regular_input
    if not os.path.exists(path):
        raise ValueError(f"`{where}`: no file '{path}'")
    if os.path.isdir(path):
        raise ValueError(f"`{where}`: '{path}' is a directory, not a file")
    try:
        regular_input(path, "a matrix file")
    except ProblemError as e:
        raise ValueError(f"`{where}`: {e}") from None


def _check_header(shape, dtype, where: str, path: Path, member: str = "") -> int:
    """The bytes the array's data takes, after the checks of kind and size."""
    import math
    name = f"'{path}'" + (f" (array '{member}')" if member else "")
    if dtype.hasobject or dtype.fields is not None:
        what = "objects (a pickle)" if dtype.hasobject else "a structured array"
        raise ValueError(f"`{where}`: {name} holds {what}; only arrays of real numbers "
                         "are read")
    if dtype.kind not in "biuf" and not (dtype.kind in "US" and member):
        what = "complex numbers" if dtype.kind == "c" else f"'{dtype}' values"
        raise ValueError(f"`{where}`: {name} holds {what}; only real numbers are read")
    entries = math.prod(int(s) for s in shape)
    if entries > MAX_ENTRIES:
        raise ValueError(f"`{where}`: {name} claims {'×'.join(map(str, shape))} = "
                         f"{entries:.3g} entries; at most {MAX_ENTRIES:.3g} are read (a "
                         "5000×5000 matrix)")
    return entries * dtype.itemsize


def _read_npy(fp, where: str, path: Path, member: str, size: int):
    """The array of an open ``.npy`` stream whose data may take ``size`` bytes at most."""
    import numpy as np
    from numpy.lib import format as npf
    name = f"'{path}'" + (f" (array '{member}')" if member else "")
    try:
        version = npf.read_magic(fp)
        shape, fortran, dtype = (npf.read_array_header_1_0(fp) if version == (1, 0) else
                                 npf.read_array_header_2_0(fp))
    except (ValueError, OSError, EOFError, SyntaxError) as e:
        raise ValueError(f"`{where}`: {name} is not a readable .npy array: {e}") from None
    nbytes = _check_header(shape, dtype, where, path, member)
    if nbytes > size:
        raise ValueError(f"`{where}`: {name}'s header claims {nbytes} bytes of data, the "
                         f"file holds at most {size}")
    data = fp.read(nbytes)
    if len(data) != nbytes:
        raise ValueError(f"`{where}`: {name} is cut short ({len(data)} of {nbytes} bytes)")
    x = np.frombuffer(data, dtype=dtype)
    return (x.reshape(shape[::-1]).T if fortran else x.reshape(shape)).copy()


def load_npy(path: str | Path, where: str):
    path = Path(path)
    regular_file(path, where)
    size = path.stat().st_size
    with open(path, "rb") as fp:
        return _read_npy(fp, where, path, "", size)


def load_npz(path: str | Path, where: str) -> dict:
    """The arrays of an ``.npz`` archive, each member's declared size and header checked
    before it is inflated, and the total bounded."""
    path = Path(path)
    regular_file(path, where)
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise ValueError(f"`{where}` '{path}' is not a readable .npz archive: {e}") from None
    budget = max_bytes()
    out: dict = {}
    with z:
        infos = z.infolist()
        total = sum(i.file_size for i in infos)
        if total > budget:
            raise ValueError(f"`{where}`: '{path}' inflates to {total / 2**20:.0f} MB; at most "
                             f"{budget / 2**20:.0f} MB are read (RBRC_MAX_EXTRACT_MB)")
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise ValueError(f"`{where}`: '{path}' holds '{info.filename}', which is not "
                                 "an array (.npy)")
            try:
                with z.open(info) as fp:
                    out[info.filename[:-4]] = _read_npy(fp, where, path, info.filename[:-4],
                                                        info.file_size)
            except (zipfile.BadZipFile, OSError, EOFError) as e:
                raise ValueError(f"`{where}`: '{path}' member '{info.filename}' is not "
                                 f"readable: {e}") from None
    return out


def load_mtx(path: str | Path, where: str):
    """A Matrix Market file, its header's size and field checked before it is read."""
    import numpy as np
    import scipy.io
    path = Path(path)
    regular_file(path, where)
    try:
        rows, cols, entries, fmt, field, _ = scipy.io.mminfo(str(path))
    except (OSError, ValueError, TypeError, IndexError) as e:
        raise ValueError(f"`{where}`: '{path}' is not a readable Matrix Market file: "
                         f"{e}") from None
    if field not in ("real", "integer", "pattern"):
        raise ValueError(f"`{where}`: '{path}' holds {field} numbers; only real numbers "
                         "are read")
    if rows * cols > MAX_ENTRIES or entries > MAX_ENTRIES:
        raise ValueError(f"`{where}`: '{path}' claims {rows}×{cols} with {entries} entries; "
                         f"at most {MAX_ENTRIES:.3g} are read (a 5000×5000 matrix)")
    if entries > path.stat().st_size:          # an entry takes two bytes at the least
        raise ValueError(f"`{where}`: '{path}' claims {entries} entries in "
                         f"{path.stat().st_size} bytes")
    try:
        X = scipy.io.mmread(str(path))
    except (OSError, ValueError, TypeError, IndexError) as e:
        raise ValueError(f"`{where}`: '{path}' is not a readable Matrix Market file: "
                         f"{e}") from None
    return np.asarray(X.toarray() if hasattr(X, "toarray") else X, dtype=float)
