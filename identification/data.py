"""What a real installation records, read from a run record: the measured excitation, the
command u and the noisy sensor outputs z. The true responses are never read."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.records import open_dataset
from rbrc_cosim.model.problem import Problem

REQUIRED = ("ground_acceleration", "command", "measurement")


@dataclass
class Data:
    """Identification data: one row per sample Δt."""

    ground_acceleration: np.ndarray   # (K,)  measured excitation; (K, directions): several
    command: np.ndarray               # (K,)  the command u[k]; (K, actuators): several
    measurement: np.ndarray           # (K, N_o) z[k]
    sensors: list[str]
    dt: float
    case: str
    checksum: str
    source: str
    valid: np.ndarray | None = None   # (K, N_o): False where a sample is left out (a gap,
                                      # a discarded transient); None: every sample counts
    at_rest: bool = False             # the record starts at rest (a co-simulation of ours),
                                      # else in the middle of stationary motion (ambient)

    @property
    def n(self) -> int:
        return len(self.ground_acceleration)

    @property
    def excitation_rows(self) -> np.ndarray:
        """The ground motion as (directions, K)."""
        return np.asarray(self.ground_acceleration).reshape(self.n, -1).T

    @property
    def command_rows(self) -> np.ndarray:
        """The commands as (actuators, K)."""
        return np.asarray(self.command).reshape(self.n, -1).T


def load_data(path: str | Path, problem: Problem, case: str = "controlled",
              min_samples: int = 200, group: str | None = None,
              excitation: bool = True, same_name: bool = True) -> Data:
    """Read and check ``path``.

    With ``excitation=False`` (ambient vibration) the ground acceleration is not read. With
    ``same_name=False`` (model class selection: several problems of one structure) a record
    of another problem's name is taken if its Δt and sensors match.

    Raises ProblemError for missing variables, NaN samples, a record too short to identify
    anything, or a record from another problem (name, Δt or sensors differ).
    """
    if isinstance(path, xr.Dataset):          # a run record in memory (simulate's)
        ds, path = path, "the run record given"
    else:
        path = Path(path)
        ds = open_dataset(path, group=group)
    required = tuple(k for k in REQUIRED
                     if not (k == "ground_acceleration" and not excitation)
                     and not (k == "command" and problem.amd is None))
    missing = [k for k in required if k not in ds]
    if missing:
        raise ProblemError(f"'{path}' lacks {missing}: identification needs the measured "
                           "excitation, the command and the measurements of a run record "
                           "(written by `rbrc simulate`)")
    rec_problem = ds.attrs.get("problem")
    if same_name and rec_problem != problem.name:
        raise ProblemError(f"'{path}' was recorded for problem '{rec_problem}', not "
                           f"'{problem.name}'")
    if "case" in ds.dims:
        cases = ds["case"].values.tolist()
        if case not in cases:
            raise ProblemError(f"'{path}' has no case '{case}' (cases: {cases})")
        ds = ds.sel(case=case)
    times = ds["time"].values
    if len(times) > 1 and not np.isclose(times[1] - times[0], problem.dt):
        raise ProblemError(f"'{path}' is sampled at Δt = {times[1] - times[0]:g} s, the "
                           f"problem at {problem.dt:g} s")
    want = [s.name for s in problem.sensors]
    have = ds["sensor"].values.tolist()
    if have != want:
        raise ProblemError(f"'{path}' has sensors {have}, the problem {want}")
    directions, acts = problem.directions, problem.actuator_names
    several = "ground_acceleration_direction" if len(directions) > 1 else "ground_acceleration"
    if excitation and several not in ds:
        raise ProblemError(f"'{path}' holds one direction's ground motion; problem "
                           f"'{problem.name}' shakes {directions}")
    shape = (ds.sizes["time"],) + ((len(directions),) if len(directions) > 1 else ())
    ag = ds[several].values.astype(float) if excitation else np.zeros(shape)
    # a structure without an actuator is never commanded: its record's command (NaN in
    # the uncontrolled case, or absent) is not read
    if len(acts) > 1:
        if "actuator_command" not in ds:
            raise ProblemError(f"'{path}' holds no `actuator_command`: problem "
                               f"'{problem.name}' has the actuators {acts}")
        u = ds["actuator_command"].values.astype(float)
    else:
        u = (ds["command"].values.astype(float) if acts
             else np.zeros(ds.sizes["time"]))
    z = ds["measurement"].values.astype(float)
    for name, x in (("ground_acceleration", ag), ("command", u), ("measurement", z)):
        bad = ~np.isfinite(x)
        if bad.any():
            first = int(np.argwhere(bad)[0][0])
            raise ProblemError(f"'{path}': `{name}` has {int(bad.sum())} NaN or infinite "
                               f"sample(s), the first at t = {first * problem.dt:g} s")
    if len(ag) < min_samples:
        raise ProblemError(f"'{path}' holds {len(ag)} samples ({len(ag) * problem.dt:g} s); "
                           f"identification needs at least {min_samples}")
    if isinstance(path, Path):
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    else:                                     # the arrays the likelihood reads
        h = hashlib.sha256()
        for x in (ag, u, z, np.asarray(times)):
            h.update(np.ascontiguousarray(x).tobytes())
        digest = h.hexdigest()
    return Data(ag, u, z, want, problem.dt, case, digest, str(path), at_rest=True)


def sensor_attrs(ds) -> dict:
    return json.loads(ds.attrs.get("noise_std", "{}"))
