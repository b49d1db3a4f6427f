"""The sampler's checkpoint: the chain so far, saved every few seconds, so that a run
that is killed resumes where it was (``rbrc identify --checkpoint FILE``).

An HDF5 file of our own layout (group ``rbrc_checkpoint``: the chain, log posterior and
acceptance counts so far, the generator's state, the MAP point the walkers started
from, and the fingerprint of what the chain depends on). It is made in memory and
written with Python's own I/O to a temporary name, then renamed: a full disk or a file
size limit is an OSError naming the file, never a half-written checkpoint (emcee's own
HDF5 backend wrote each step into the file, and HDF5 ended in a segfault when a write
failed).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.io.atomic import atomic_path

GROUP = "rbrc_checkpoint"


@dataclass
class Checkpoint:
    chain: np.ndarray           # (steps done, walkers, dim)
    log_prob: np.ndarray        # (steps done, walkers)
    accepted: np.ndarray        # (walkers,) accepted moves so far
    random_state: tuple         # numpy RandomState.get_state()
    map_u: np.ndarray
    fingerprint: str

    @property
    def steps(self) -> int:
        return int(self.chain.shape[0])


def save(path: str | Path, c: Checkpoint) -> None:
    import h5py
    name, keys, pos, has_gauss, cached = c.random_state
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        g = f.create_group(GROUP)
        g.create_dataset("chain", data=c.chain)
        g.create_dataset("log_prob", data=c.log_prob)
        g.create_dataset("accepted", data=c.accepted)
        g.create_dataset("rng_keys", data=np.asarray(keys, dtype=np.uint32))
        g.attrs["rng"] = str(name)
        g.attrs["rng_pos"], g.attrs["rng_has_gauss"] = int(pos), int(has_gauss)
        g.attrs["rng_cached_gaussian"] = float(cached)
        g.attrs["map_u"] = np.asarray(c.map_u, dtype=float)
        g.attrs["fingerprint"] = c.fingerprint
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as out:
            out.write(buffer.getbuffer())


def load(path: str | Path) -> Checkpoint:
    """The checkpoint in ``path``; a ParameterError (of ``checkpoint``) for a file that is
    not one."""
    import h5py
    try:
        with h5py.File(path, "r") as f:
            g = f[GROUP]
            state = (str(g.attrs["rng"]), np.asarray(g["rng_keys"][...], dtype=np.uint32),
                     int(g.attrs["rng_pos"]), int(g.attrs["rng_has_gauss"]),
                     float(g.attrs["rng_cached_gaussian"]))
            return Checkpoint(np.asarray(g["chain"][...]), np.asarray(g["log_prob"][...]),
                              np.asarray(g["accepted"][...]), state,
                              np.asarray(g.attrs["map_u"]), str(g.attrs["fingerprint"]))
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise ParameterError("checkpoint", f"'{path}' is not a checkpoint of rbrc identify "
                             f"({type(e).__name__}: {e}); delete it or name another file") \
            from None
