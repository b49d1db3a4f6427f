"""Records as xarray datasets saved as netCDF, written atomically (temporary name, rename).

netCDF attributes cannot hold bool, dict or None: such values are stored as JSON strings.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from datetime import datetime, timezone
from pathlib import Path

import xarray as xr

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.atomic import atomic_path
from rbrc_cosim.version import __version__

ENGINE = "h5netcdf"


def _local_locks():
    """In a Dask worker, xarray takes a *distributed* lock named after the file it reads
    or writes, and for an in-memory buffer the scheduler cannot resolve it ("Semaphore or
    Lock <BytesIO> not known": every SBC replication on workers failed so). Our records are
    read and written whole, in one process: the synchronous scheduler's local locks."""
    if "distributed" not in sys.modules:
        return contextlib.nullcontext()
    import dask
    return dask.config.set(scheduler="synchronous")


def save_dataset(ds: xr.Dataset, path: str | Path, group: str | None = None,
                 mode: str = "w") -> Path:
    """Write ``ds`` to ``path`` atomically: to a temporary file beside it, then rename.

    The netCDF file is made in memory and written with Python's own I/O: HDF5 does not
    survive a write that fails (a full disk or ``ulimit -f`` ended in a segfault), while
    Python's write raises an OSError naming the file. ``mode="a"`` adds ``group`` to the
    existing file's content."""
    path = Path(path)
    buffer = io.BytesIO()
    if mode == "a" and path.exists():
        buffer.write(path.read_bytes())
        buffer.seek(0)
    with _local_locks():
        ds.to_netcdf(buffer, engine=ENGINE, group=group, mode=mode if mode == "a" else "w")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(buffer.getbuffer())
    return path


def open_dataset(path: str | Path, group: str | None = None) -> xr.Dataset:
    path = Path(path)
    if path.exists() and not path.is_dir():
        from rbrc_cosim.io.text import regular_input
        regular_input(path, "a netCDF record")
    if not path.is_file():
        raise ProblemError(f"no such file: '{path}'")
    try:
        with _local_locks(), xr.open_dataset(path, engine=ENGINE, group=group) as ds:
            return ds.load()
    except (OSError, ValueError) as e:
        raise ProblemError(f"'{path}' is not a readable netCDF record"
                           f"{f' (group {group})' if group else ''}: {e}") from None


_UDUNITS = {"m/s2": "m s^-2", "m/s": "m s^-1", "m/s²": "m s^-2"}
_PER = {"m": "m^-1", "m s^-1": "s m^-1", "m s^-2": "s^2 m^-1", "N": "N^-1", "1": "1"}


def udunits(unit: str) -> str:
    """A unit as a record writes it: UDUNITS-2 spelling that pint parses too ("m s^-2"
    for the kinds' "m/s2"), so that pint-xarray's ``quantify()`` takes every record."""
    return _UDUNITS.get(unit, unit)


def common_units(units: list[str]) -> dict:
    """``{"units": u}`` where every entry of a mixed variable (sensors, quantities) has the
    same unit u, else ``{}``: a variable over quantities of several units has none of its
    own, and its ``*_units`` coordinate says each one's."""
    units = [udunits(u) for u in units]
    return {"units": units[0]} if units and len(set(units)) == 1 else {}


def per_unit(unit: str) -> str | None:
    """The reciprocal of a unit (a gain: command per sensor unit), None where unknown."""
    return _PER.get(udunits(unit))


def provenance(**extra) -> dict:
    attrs = {"rbrc_cosim_version": __version__,
             "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    for k, v in extra.items():
        attrs[k] = v if isinstance(v, (str, int, float)) and not isinstance(v, bool) \
            else json.dumps(v)
    return attrs
