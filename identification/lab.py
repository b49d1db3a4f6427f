"""A laboratory's own record: a CSV or netCDF file with a time column and one column per
channel, mapped onto the problem's excitation, command and sensors by a small TOML file.

    # run.columns.toml (beside run.csv, or given with --columns)
    time = "t"                                   # seconds (or: { column = "t_ms", unit = "ms" })
    start = "rest"          # a shake-table run from a still table; default "stationary"
                            # (ambient vibration): the ambient likelihood's filter starts so
    excitation = "sampled"  # default: samples of the table's continuous motion; "held":
                            # a signal held over each step (a co-simulation's)
    [columns]
    ground_acceleration = { column = "table_acc", unit = "g" }
    command = { column = "valve_V", scale = 0.8 }          # command units per volt
    x_4 = { column = "roof_disp", unit = "mm" }

Each channel is multiplied by its unit's factor to SI (m, m/s², s) and then by ``scale``
(a sensor's or an amplifier's gain). A file sampled at another rate than the problem's Δt
is resampled by scipy's polyphase filter (``resample_poly``: a Kaiser-windowed FIR
anti-aliasing filter, the ratio of the rates made a fraction of small integers). Gaps
(empty or NaN samples) in a sensor's channel are kept as gaps: the samples that the gap
touches (after resampling, those within the filter's half-length of it) are left out of
the measured-excitation likelihood. The excitation and the command must be complete:
the likelihood replays them. A record that does not start at rest is handled by
``transient`` seconds left out of the likelihood at its start (the model's prediction
starts at rest, and the difference decays with the structure's damping).

The discrete model (eq. 10) holds the ground acceleration over each step. A co-simulation's
excitation is held so (``excitation = "held"``); a laboratory's accelerometer samples a
continuous, anti-aliased motion (``"sampled"``, the default), which a held staircase
delays by Δt/2 and damps by sinc(fΔt): at 11 Hz and 120 samples a second, 17° of phase,
enough to move a real frame's storey stiffnesses by ten posterior sds. A sampled
excitation is therefore replayed through the inverse of the hold (:func:`unhold`), whose
staircase has the record's own spectrum below the Nyquist frequency. A command is a
digital controller's, held by its converter over each step, and is replayed as it is.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from fractions import Fraction
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.table import read_table
from rbrc_cosim.io.text import read_text
from rbrc_cosim.model.problem import MAX_STEPS, Problem

from .data import Data

UNITS = {"": 1.0, "m": 1.0, "mm": 1e-3, "cm": 1e-2, "m/s": 1.0, "mm/s": 1e-3,
         "cm/s": 1e-2, "m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "mm/s2": 1e-3,
         "mm/s^2": 1e-3, "cm/s2": 1e-2, "cm/s^2": 1e-2, "cm/s²": 1e-2, "gal": 1e-2,
         "g": 9.80665, "s": 1.0, "ms": 1e-3, "N": 1.0, "kN": 1e3, "V": 1.0}
# what each unit measures: a channel's unit must measure what the channel is ("" and V:
# any, with the channel's scale)
DIMENSION = {"m": "displacement", "mm": "displacement", "cm": "displacement",
             "m/s": "velocity", "mm/s": "velocity", "cm/s": "velocity",
             "m/s2": "acceleration", "m/s^2": "acceleration", "m/s²": "acceleration",
             "mm/s2": "acceleration", "mm/s^2": "acceleration", "g": "acceleration",
             "cm/s2": "acceleration", "cm/s^2": "acceleration", "cm/s²": "acceleration",
             "gal": "acceleration",
             "s": "time", "ms": "time", "N": "force", "kN": "force"}
FACTOR_RANGE = (1e-9, 1e9)    # |unit × scale|: beyond, a slip (scale = 1e308 overflowed)
MAX_UPSAMPLING = 20           # finer than this the resampled record is made, not measured
INPUTS = ("ground_acceleration", "command")
FILTER_HALF_LENGTH = 10      # resample_poly's default: 10 output periods each side


def columns_file(data_path: Path) -> Path:
    """Where the column mapping of ``data_path`` is looked for: NAME.columns.toml."""
    return data_path.with_name(data_path.stem + ".columns.toml")


def read_mapping(path: Path, problem: Problem, label: str = "columns") -> tuple[dict, bool]:
    """({'time': (column, factor), channel: (column, factor)}, whether the record starts at
    rest), checked against the problem. ``start = "rest"`` says a shake-table run from a
    still table; ``"stationary"``, the default, ambient vibration. Only the ambient
    likelihood's filter uses it."""
    try:
        spec = tomllib.loads(read_text(path, label))
    except tomllib.TOMLDecodeError as e:
        raise ProblemError(f"'{path}': not valid TOML ({e})") from None
    unknown = set(spec) - {"time", "start", "excitation", "columns"}
    if unknown:
        raise ProblemError(f"'{path}': unknown key(s) {sorted(unknown)}; allowed: time, "
                           "start, excitation, [columns]")

    def entry(name, v):
        if isinstance(v, str):
            v = {"column": v}
        if not isinstance(v, dict) or not isinstance(v.get("column"), str):
            raise ProblemError(f"'{path}': `{name}` must be a column name or a table "
                               f"{{ column = \"...\", unit = \"...\", scale = ... }}, got {v!r}")
        extra = set(v) - {"column", "unit", "scale"}
        if extra:
            raise ProblemError(f"'{path}': `{name}` has unknown key(s) {sorted(extra)}")
        unit = v.get("unit", "")
        if unit not in UNITS:
            raise ProblemError(f"'{path}': `{name}` has unit '{unit}'; allowed: "
                               + ", ".join(repr(u) for u in UNITS if u))
        want = ("time" if name == "time" else "acceleration" if name == "ground_acceleration"
                else kinds.get(name))
        have = DIMENSION.get(unit)
        if want and have and have != want:
            raise ProblemError(f"'{path}': `{name}` is a{'n' if want[0] in 'aeiou' else ''} "
                               f"{want}, but its unit '{unit}' measures {have}")
        scale = v.get("scale", 1.0)
        if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not (
                math.isfinite(scale) and scale != 0):
            raise ProblemError(f"'{path}': `{name}`'s scale must be a finite non-zero number, "
                               f"got {scale!r}")
        factor = UNITS[unit] * float(scale)
        lo, hi = FACTOR_RANGE
        if not lo <= abs(factor) <= hi:
            raise ProblemError(f"'{path}': `{name}`'s unit and scale multiply its column by "
                               f"{factor:g}; between {lo:g} and {hi:g} in magnitude are "
                               "accepted (a factor beyond is a slip of the keyboard)")
        return v["column"], factor

    kinds = {s.name: s.kind for s in problem.sensors}

    out = {"time": entry("time", spec.get("time", "time"))}
    cols = spec.get("columns", {})
    if not isinstance(cols, dict):
        raise ProblemError(f"'{path}': [columns] must be a table")
    channels = set(INPUTS) | {s.name for s in problem.sensors}
    for name, v in cols.items():
        if name not in channels:
            raise ProblemError(f"'{path}': [columns] names '{name}', which is neither the "
                               f"excitation, the command nor a sensor of problem "
                               f"'{problem.name}' ({', '.join(sorted(channels))})")
        out[name] = entry(name, v)
    start = spec.get("start", "stationary")
    if start not in STARTS:
        raise ProblemError(f"'{path}': `start` = {start!r}; allowed: "
                           + ", ".join(f'"{x}"' for x in STARTS))
    excitation = spec.get("excitation", "sampled")
    if excitation not in EXCITATIONS:
        raise ProblemError(f"'{path}': `excitation` = {excitation!r}; allowed: "
                           + ", ".join(f'"{x}"' for x in EXCITATIONS))
    return out, start == "rest", excitation == "held"


STARTS = ("stationary", "rest")     # where a lab's record starts (read_mapping)
EXCITATIONS = ("sampled", "held")   # how its excitation was made (module docstring)


def unhold(x: np.ndarray, dt: float) -> np.ndarray:
    """The input u[k] whose zero-order hold (eq. 10) has, below the Nyquist frequency, the
    spectrum of the band-limited signal sampled as ``x``: x filtered by the hold's inverse
    e^{iπfΔt} / sinc(fΔt) (the staircase of u delays by Δt/2 and damps by sinc(fΔt)),
    through an FFT twice the record's length, so that its end does not wrap onto its start.
    """
    n = len(x)
    size = 2 * n
    f = np.fft.rfftfreq(size, dt) * dt                    # cycles per sample, 0 … ½
    inverse = np.exp(1j * np.pi * f) / np.sinc(f)
    return np.fft.irfft(np.fft.rfft(x, size) * inverse, size)[:n]


def _table(path: Path) -> dict[str, np.ndarray]:
    """The file's columns as float arrays (empty cells NaN)."""
    if path.suffix.lower() in (".nc", ".nc4", ".netcdf", ".h5"):
        from rbrc_cosim.io.records import open_dataset
        ds = open_dataset(path)
        out = {k: np.asarray(ds[k].values, dtype=float).ravel() for k in ds.data_vars
               if ds[k].ndim == 1}
        for k in ds.coords:
            if ds[k].ndim == 1:
                out[str(k)] = np.asarray(ds[k].values, dtype=float)
        return out
    return read_table(path, "data file")


def _rate_ratio(dt_file: float, dt: float, path: Path) -> Fraction:
    r = Fraction(dt_file / dt).limit_denominator(1000)
    if abs(float(r) - dt_file / dt) > 1e-6 * dt_file / dt or r.numerator > 1000:
        raise ProblemError(f"'{path}': sampled every {dt_file:.10g} s, {dt_file / dt:.10g} "
                           f"times the problem's Δt = {dt:.10g} s; the ratio must be one "
                           f"of small integers to 1e-6 (the nearest, {r}, is "
                           f"{abs(float(r) - dt_file / dt) / (dt_file / dt):.2g} off)")
    return r


def _fill(x: np.ndarray) -> np.ndarray:
    """NaN samples linearly interpolated (for the filter only; they stay gaps)."""
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    k = np.arange(len(x))
    return np.interp(k, k[~bad], x[~bad])


def needed_inputs(problem: Problem, likelihood: str) -> tuple[str, ...]:
    """The input channels a likelihood replays: the ground acceleration for the measured
    excitation's (not the ambient one's), the command only where the problem has an
    actuator (a structure with no AMD is never commanded: its command is zero)."""
    return tuple(ch for ch in INPUTS
                 if not (ch == "ground_acceleration" and likelihood == "ambient")
                 and not (ch == "command" and problem.amd is None))


def _resampling(t: np.ndarray, tcol: str, path: Path, problem: Problem):
    """(up, down, the file's Δt): the time column's equal step against the problem's Δt as
    a ratio of small integers, within the bounds of resampling."""
    steps = np.diff(t)
    # the step of the whole column, not of one pair of samples: a time column written to
    # 6 decimals at 120 Hz has steps of 0.008333 and 0.008334 s, and its mean step is
    # 1/120 s to a part in 10⁸ over a minute of record
    dt_file = float((t[-1] - t[0]) / (len(t) - 1))
    if not dt_file > 0 or np.max(np.abs(steps - dt_file)) > 1e-3 * dt_file:
        raise ProblemError(f"'{path}': the time column '{tcol}' must rise in equal steps "
                           f"(steps from {steps.min():g} to {steps.max():g} s)")
    ratio = _rate_ratio(dt_file, problem.dt, path)         # = up / down
    up, down = ratio.numerator, ratio.denominator
    if up / down > MAX_UPSAMPLING:
        raise ProblemError(f"'{path}': sampled every {dt_file:g} s, {up / down:g} times the "
                           f"problem's Δt = {problem.dt:g} s; resampling more than "
                           f"{MAX_UPSAMPLING} times finer makes a record up rather than "
                           "measures it (record faster, or use a problem with a larger Δt)")
    if len(t) * up / down > MAX_STEPS:
        raise ProblemError(f"'{path}': {len(t)} samples at Δt = {problem.dt:g} s are "
                           f"{len(t) * up / down:.3g} steps; at most {MAX_STEPS:.0e}")
    return up, down, dt_file


def _channel(name: str, column: tuple[str, float], table: dict, t: np.ndarray, path: Path,
             dt: float, up: int, down: int, reach: float):
    """One channel at the problem's Δt and where its gaps reach (``reach`` s either side
    of a gap sample, and half a step): the column times its factor, an input complete."""
    from scipy.signal import resample_poly
    col, f = column
    x = table[col] * f
    if np.isinf(x).any():
        raise ProblemError(f"'{path}': `{name}` (column '{col}') times its factor {f:g} "
                           "overflows")
    bad = ~np.isfinite(x)
    if name in INPUTS and bad.any():
        first = float(t[np.argmax(bad)])
        raise ProblemError(f"'{path}': `{name}` (column '{col}') has {int(bad.sum())} "
                           f"empty or NaN sample(s), the first at t = {first:g} s; the "
                           "likelihood replays the inputs, so they must be complete")
    resampled = (up, down) != (1, 1)
    y = resample_poly(_fill(x), up, down) if resampled else x.copy()
    gap = np.zeros(len(y), bool)
    if bad.any():           # output samples whose nearest gap sample is within reach
        tk = t[0] + dt * np.arange(len(y))
        tb = t[bad]
        i = np.clip(np.searchsorted(tb, tk), 1, len(tb)) - 1
        nearest = np.minimum(np.abs(tk - tb[i]), np.abs(tk - tb[np.minimum(i + 1,
                                                                          len(tb) - 1)]))
        gap = nearest <= reach + 0.5 * dt
    return y, gap


def load_lab(path, problem: Problem, columns=None, transient: float = 0.0,
             min_samples: int = 200, likelihood: str = "measured") -> Data:
    """Read a lab file (module docstring) into identification :class:`Data` at the
    problem's Δt, with the sensors' gaps and the transient marked in ``valid``. An input
    the likelihood does not replay (:func:`needed_inputs`) may be left out: it is zero."""
    path = Path(path)
    if len(problem.directions) > 1 or len(problem.actuator_names) > 1:
        raise ProblemError(f"'{path}': a lab file maps one ground motion and one command; "
                           f"problem '{problem.name}' has directions {problem.directions} "
                           f"and actuators {problem.actuator_names} (use a run record)")
    mpath = Path(columns) if columns is not None else columns_file(path)
    if not mpath.exists():
        raise ProblemError(f"'{path}' is not a run record and has no column mapping "
                           f"('{mpath}' not found; give one with --columns)")
    mapping, at_rest, held = read_mapping(mpath, problem)
    table = _table(path)
    missing = [f"{ch} = '{col}'" for ch, (col, _) in mapping.items() if col not in table]
    if missing:
        raise ProblemError(f"'{path}' has no column(s) {', '.join(missing)} (it has: "
                           f"{', '.join(table)})")
    need = [s.name for s in problem.sensors]
    inputs = needed_inputs(problem, likelihood)
    absent = [ch for ch in list(inputs) + need if ch not in mapping]
    if absent:
        what = ", ".join(["the excitation" if c == "ground_acceleration" else "the command"
                          for c in inputs] + ["every sensor"])
        raise ProblemError(f"'{mpath}' maps no column to {absent}: the {likelihood} "
                           f"likelihood of problem '{problem.name}' needs {what}")
    tcol, tf = mapping["time"]
    t = table[tcol] * tf
    ragged = [f"{ch} ('{col}': {len(table[col])})" for ch, (col, _) in mapping.items()
              if len(table[col]) != len(t)]
    if ragged:
        raise ProblemError(f"'{path}': the channels must have as many samples as the time "
                           f"column '{tcol}' ({len(t)}); {', '.join(ragged)} differ")
    if len(t) < 3 or not np.all(np.isfinite(t)):
        raise ProblemError(f"'{path}': the time column '{tcol}' must be complete")
    up, down, dt_file = _resampling(t, tcol, path, problem)
    # a gap reaches the output samples within the filter's half-length of it
    reach = FILTER_HALF_LENGTH * down * dt_file if (up, down) != (1, 1) else 0.0

    def channel(name):
        return _channel(name, mapping[name], table, t, path, problem.dt, up, down, reach)

    z, gaps = zip(*(channel(s) for s in need))
    K = min(len(x) for x in z)
    ag = channel("ground_acceleration")[0] if "ground_acceleration" in mapping \
        else np.zeros(K)
    if not held:
        ag = unhold(ag, problem.dt)
    u = channel("command")[0] if "command" in mapping else np.zeros(K)
    K = min(K, len(ag), len(u))
    z = np.stack([x[:K] for x in z], 1)
    valid = ~np.stack([g[:K] for g in gaps], 1)
    if transient < 0 or not math.isfinite(transient):
        raise ProblemError(f"the transient must be ≥ 0 s, got {transient!r}")
    valid[: int(round(transient / problem.dt))] = False
    if valid.sum(0).min() < min_samples:
        raise ProblemError(f"'{path}' leaves {int(valid.sum(0).min())} usable samples in a "
                           f"sensor's channel; identification needs at least {min_samples}")
    h = hashlib.sha256()
    with open(path, "rb") as f:             # in chunks: the file is not held twice
        while chunk := f.read(1 << 20):
            h.update(chunk)
    h.update(mpath.read_bytes() + repr(transient).encode())
    digest = h.hexdigest()
    return Data(ag[:K], u[:K], np.where(valid, z, 0.0), need, problem.dt, "lab", digest,
                str(path), valid, at_rest=at_rest)
