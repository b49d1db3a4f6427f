"""Extracting an archive we did not make (an ``.fmu``, an ``.ssp``) without trusting it.

Every entry's name must stay inside the folder (no absolute path, no ``..``, no
backslash or drive letter, no NUL), and what is written is bounded before and during the
extraction: the sizes the archive declares (in all, and against each entry's compressed
size: a zip bomb declares a ratio no real FMU has), and the bytes actually written (a
header that lies about its size is caught as the data comes out). A refusal is a
:class:`~rbrc_cosim.errors.ProblemError` naming the entry.

The limits: ``RBRC_MAX_EXTRACT_MB`` (default 1024) megabytes in all, 20 000 entries, and a
ratio of at most 200 for any entry above 16 MB (FMU binaries and data compress 2 to 10
times; a GiB of zeros compresses a thousandfold).
"""

from __future__ import annotations

import os
import re
import zipfile
import zlib
from pathlib import Path

from rbrc_cosim.errors import ProblemError

MAX_ENTRIES = 20_000
MAX_RATIO = 200.0
RATIO_FROM = 16 << 20            # bytes: smaller entries may compress as they like
_CHUNK = 1 << 20


def max_bytes() -> int:
    """The total an archive may extract to: ``RBRC_MAX_EXTRACT_MB`` megabytes (1024)."""
    text = os.environ.get("RBRC_MAX_EXTRACT_MB", "").strip()
    try:
        mb = float(text) if text else 1024.0
    except ValueError:
        mb = 1024.0
    return int(max(mb, 1.0) * (1 << 20))


def _bad_name(name: str) -> str | None:
    if "\x00" in name:
        return "has a NUL character"
    if "\\" in name:
        return "uses a backslash (a Windows path; an FMU's entries use '/')"
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        return "is an absolute path"
    if ".." in name.split("/"):
        return "leaves the archive's folder ('..')"
    return None


def check_archive(path: Path, label: str) -> list[zipfile.ZipInfo]:
    """The entries of ``path`` after the checks of names and declared sizes."""
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise ProblemError(f"{label} '{path}' is not a readable zip archive: {e}") from None
    if len(infos) > MAX_ENTRIES:
        raise ProblemError(f"{label} '{path}' has {len(infos)} entries; at most "
                           f"{MAX_ENTRIES} are extracted")
    limit, total = max_bytes(), 0
    for info in infos:
        why = _bad_name(info.filename)
        if why:
            raise ProblemError(f"{label} '{path}': its entry '{info.filename}' {why}")
        total += info.file_size
        if info.file_size > RATIO_FROM and \
                info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise ProblemError(
                f"{label} '{path}': its entry '{info.filename}' would expand "
                f"{info.compress_size} bytes into {info.file_size} (a ratio of "
                f"{info.file_size / max(info.compress_size, 1):.0f}; at most {MAX_RATIO:g} "
                "for entries over 16 MB): a zip bomb?")
    if total > limit:
        raise ProblemError(f"{label} '{path}' declares {total / (1 << 20):.0f} MB of "
                           f"content; at most {limit / (1 << 20):.0f} MB are extracted "
                           "(RBRC_MAX_EXTRACT_MB)")
    return infos


def extract(path: Path, folder: Path, label: str,
            infos: list[zipfile.ZipInfo] | None = None) -> None:
    """Extract ``path`` into ``folder`` (module docstring's checks; ``infos``: the entries
    :func:`check_archive` already returned)."""
    infos = check_archive(path, label) if infos is None else infos
    folder = Path(folder)
    base = folder.resolve()
    budget = max_bytes()
    try:
        with zipfile.ZipFile(path) as z:
            for info in infos:
                target = (folder / info.filename).resolve()
                if base != target and base not in target.parents:
                    raise ProblemError(f"{label} '{path}': its entry '{info.filename}' "
                                       "leaves the archive's folder")
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                written = 0
                with z.open(info) as src, open(target, "wb") as dst:
                    while chunk := src.read(_CHUNK):
                        written += len(chunk)
                        budget -= len(chunk)
                        if written > info.file_size or budget < 0:
                            raise ProblemError(
                                f"{label} '{path}': its entry '{info.filename}' expands "
                                "beyond the size it declares (or the archive beyond "
                                f"{max_bytes() / (1 << 20):.0f} MB): refused")
                        try:
                            dst.write(chunk)
                        except OSError as e:     # TMPDIR full: name where it was going
                            raise OSError(e.errno, f"{e.strerror} (extracting {label} "
                                          f"'{path}')", str(target)) from None
                mode = (info.external_attr >> 16) & 0o777
                if mode & 0o100:
                    os.chmod(target, 0o755)
    except (zipfile.BadZipFile, EOFError, zipfile.LargeZipFile, zlib.error) as e:
        raise ProblemError(f"{label} '{path}' cannot be extracted: {e}") from None
