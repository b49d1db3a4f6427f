"""Text files a user hands us (problem files, ground-motion CSVs), read with a clear error
for what is not readable text."""

from __future__ import annotations

from pathlib import Path

from rbrc_cosim.errors import ProblemError


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; a ProblemError naming ``what`` the file should be where
    it is missing, unreadable or binary."""
    path = Path(path)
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
