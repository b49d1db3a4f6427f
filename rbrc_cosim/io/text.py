"""Text files a user hands us (problem files, ground-motion CSVs), read with a clear error
for what is not readable text."""

from __future__ import annotations

from pathlib import Path

from rbrc_cosim.errors import ProblemError


def special_kind(mode: int) -> str | None:
    """What a file that is not a regular file or a folder is ("a FIFO", …), or None."""
    import stat
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return None


def regular_input(path: str | Path, what: str) -> Path:
    """``path`` if it names a regular file (after symbolic links); a ProblemError naming
    ``what`` the file should be where it is missing, a folder, or a FIFO, device or socket
    (reading one would block, or never end)."""
    import os
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ProblemError(f"no such file: '{path}' (expected {what})") from None
    except OSError as e:
        raise ProblemError(f"cannot read {what} '{path}': {e.strerror or e}") from None
    kind = special_kind(mode)
    if kind is not None:
        raise ProblemError(f"'{path}' is {kind}: only regular files are read (as {what})")
    return path


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; a ProblemError naming ``what`` the file should be where
    it is missing, unreadable, binary, or a FIFO, device or socket."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        regular_input(path, what)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise ProblemError(f"'{path}' is a directory, not {what}") from None
    except OSError as e:
        raise ProblemError(f"cannot read {what} '{path}': {e.strerror or e}") from None
    if b"\0" in data:
        raise ProblemError(f"'{path}' is a binary file, not {what}")
    try:
        # a spreadsheet's UTF-8 byte-order mark is not part of the first column's name
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ProblemError(f"'{path}' is not UTF-8 text (byte {e.start}), not {what}") \
            from None
