"""A text table a user hands us (a lab's CSV: a header line naming the columns, then rows of
numbers), streamed into one float array with its size bounded before and while it is read.

The file may hold at most ``RBRC_MAX_EXTRACT_MB`` megabytes (1024, as for FMU archives and
matrix files), checked before it is opened; its rows are counted as they are parsed, and
the numbers they decode to (8 bytes a value) may take at most as much. The text is never
held whole: numpy's C parser takes the lines in chunks (about 8 bytes a cell at C speed),
and only a file with empty cells or ``NA`` is parsed again, line by line.

Lines that are empty or start with ``#`` are skipped; the separator is a comma if the
header has one, else white space. Every refusal is a ProblemError naming the file (and the
line where one is at fault).
"""

from __future__ import annotations

import array
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.archive import max_bytes
from rbrc_cosim.io.text import regular_input

MISSING = ("", "nan", "NaN", "NA")


class _Lines:
    """The file's lines that hold data, each numbered, with the bounds checked as they
    pass: the text must be UTF-8 without NUL, the decoded values within the budget."""

    def __init__(self, path: Path, what: str):
        self.path, self.what = path, what
        self.header: list[str] | None = None
        self.sep: str | None = None
        self.rows = 0

    def __iter__(self):
        budget = max_bytes()
        try:
            with open(self.path, encoding="utf-8-sig", newline="") as f:
                for number, line in enumerate(f, start=1):
                    if "\0" in line:
                        raise ProblemError(f"'{self.path}' is a binary file, not {self.what}")
                    text = line.strip()
                    if not text or text.startswith("#"):
                        continue
                    if self.header is None:
                        self._read_header(text)
                        continue
                    self.rows += 1
                    if self.rows * len(self.header) * 8 > budget:
                        raise ProblemError(
                            f"'{self.path}': more than {self.rows - 1} rows of "
                            f"{len(self.header)} columns; at most {budget >> 20} MB of "
                            "numbers are read (RBRC_MAX_EXTRACT_MB)")
                    yield number, text
        except UnicodeDecodeError:
            raise ProblemError(f"'{self.path}' is not UTF-8 text, not {self.what}") from None
        except OSError as e:
            raise ProblemError(f"cannot read {self.what} '{self.path}': "
                               f"{e.strerror or e}") from None

    def _read_header(self, text: str) -> None:
        self.sep = "," if "," in text else None
        self.header = [h.strip() for h in text.split(self.sep)]
        if all(_is_number(h) for h in self.header):
            raise ProblemError(f"'{self.path}': the first line must name the columns, got "
                               f"numbers ({text[:60]})")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _checked(path: Path, what: str) -> None:
    """A regular file (:func:`~rbrc_cosim.io.text.regular_input`) within the budget."""
    if path.is_dir():
        raise ProblemError(f"'{path}' is a directory, not {what}")
    size = regular_input(path, what).stat().st_size
    budget = max_bytes()
    if size > budget:
        raise ProblemError(f"'{path}' holds {size / (1 << 20):.1f} MB; {what}s of at "
                           f"most {budget >> 20} MB are read (RBRC_MAX_EXTRACT_MB)")


def read_table(path: str | Path, what: str = "data file") -> dict[str, np.ndarray]:
    """The columns of the text table at ``path`` as float arrays, by header name (empty
    and ``NA`` cells NaN)."""
    path = Path(path)
    _checked(path, what)
    lines = _Lines(path, what)
    try:
        table = _fast(lines)
    except ValueError:              # empty cells, NA, or a bad line: found line by line
        table = _slow(_Lines(path, what))
    header = lines.header
    if header is None or table.shape[0] == 0:
        raise ProblemError(f"'{path}': a header line and at least one row of numbers are "
                           "needed")
    return {h: table[:, j] for j, h in enumerate(header)}


def _fast(lines: _Lines) -> np.ndarray:
    """numpy's C parser over the streamed lines; a ValueError where a cell is not a
    number or a row has another count of cells."""
    it = iter(lines)
    first = next(it, None)           # the header is read on the way to the first row
    if first is None:
        return np.empty((0, len(lines.header or ())))

    def rows():
        yield first[1]
        for _, text in it:
            yield text
    table = np.loadtxt(rows(), delimiter=lines.sep, dtype=float, ndmin=2, comments=None)
    if table.shape[1] != len(lines.header):
        raise ValueError("columns")
    return table


def _slow(lines: _Lines) -> np.ndarray:
    """Line by line, the missing cells NaN; a ProblemError naming the line at fault."""
    values = array.array("d")
    width = None
    for number, text in lines:
        width = len(lines.header)
        cells = [c.strip() for c in text.split(lines.sep)]
        if len(cells) != width:
            raise ProblemError(f"'{lines.path}', line {number}: {len(cells)} values for "
                               f"{width} columns")
        try:
            values.extend(float(c) if c not in MISSING else float("nan") for c in cells)
        except ValueError:
            raise ProblemError(f"'{lines.path}', line {number}: not a number in "
                               f"'{text[:60]}'") from None
    if width is None:
        return np.empty((0, 0))
    return np.frombuffer(values, dtype=float).reshape(-1, width)
