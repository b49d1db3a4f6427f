"""A dynamic controller's matrices (``[controllers.X] kind = "state-space"``, issue 27):

    x_c[k+1] = A_c x_c[k] + B_c z[k],      u[k] = C_c x_c[k] + D_c z[k]

with z[k] the controller's (quantised) sensor readings at t_k and u[k] the command held over
[t_k, t_{k+1}). The output feedback of eq. (12) is the special case with the readings'
history as state. The matrices are given inline (a list of rows), as an array of the
controller's ``file`` (an ``.npz`` beside the problem), or as a file of their own (``.npy``,
``.mtx``); ``time = "continuous"`` gives ẋ_c = A_c x_c + B_c z, discretised here by ZOH at Δt
(z held over each step, as the sampler holds it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

MAX_ORDER = 400     # controller states: each adds a row and a column to eq. (20)'s Σ


@dataclass(frozen=True)
class ControllerMatrices:
    """A_c, B_c, C_c, D_c in discrete time at the problem's Δt (one command)."""

    A: np.ndarray      # (n_c, n_c)
    B: np.ndarray      # (n_c, n_o)
    C: np.ndarray      # (1, n_c)
    D: np.ndarray      # (n_u, n_o): one row per actuator the controller drives

    @property
    def order(self) -> int:
        return self.A.shape[0]


def _array(ref, where: str, folder: str, npz: dict | None, file: str | None) -> np.ndarray:
    from rbrc_cosim.model.linear import read_named_array
    if isinstance(ref, (int, float)):
        X = np.array([[float(ref)]])
    elif isinstance(ref, list):
        try:
            X = np.array(ref, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"`{where}` is not a matrix of numbers (a list of equal rows)") \
                from None
    else:
        X = read_named_array(ref, where, folder, npz, file)
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None, :] if X.size else X.reshape(0, 0)
    if X.ndim != 2:
        raise ValueError(f"`{where}` must be a matrix, got an array of {X.ndim} dimensions")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"`{where}` has a non-finite entry")
    return X


def _shape(X: np.ndarray, rows: int, cols: int, where: str, why: str) -> None:
    if X.shape != (rows, cols):
        raise ValueError(f"`{where}` is {X.shape[0]}×{X.shape[1]}; {why}, so {rows}×{cols} "
                         "is expected")


def held(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ẋ = A x + B z with z held over each Δt, exactly: (e^{AΔt}, ∫₀^Δt e^{As} ds B), from
    one exponential of [[A, B], [0, 0]]Δt."""
    n, m = A.shape[0], B.shape[1]
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = A * dt, B * dt
    E = expm(blk)
    return E[:n, :n], E[:n, n:]


def stable_or_error(A: np.ndarray, what: str, kind: str = "A_c") -> None:
    """Refuse a controller unstable on its own: spectral radius of its discrete A_c ≥ 1
    (the loop's stability is judged apart; an unstable controller's own state would grow
    in any saturated or open-loop moment)."""
    if A.size:
        rho = float(np.max(np.abs(np.linalg.eigvals(A))))
        if not rho < 1.0:
            raise ValueError(f"{what}: the controller is unstable on its own (spectral "
                             f"radius of {kind} = {rho:.6g} ≥ 1); a stable controller is "
                             "required")


def controller_matrices(cfg, where: str, folder: str, dt: float,
                        nu: int = 1) -> ControllerMatrices:
    """Read, check and (if continuous) discretise a state-space controller's matrices.

    Refused, each with the field named: a non-square A_c, sizes that do not match the
    sensors or the ``nu`` commands (one per actuator it drives), non-finite entries, an order above MAX_ORDER, and a
    controller unstable on its own (spectral radius of the discrete A_c ≥ 1)."""
    npz = None
    if cfg.file is not None:
        from rbrc_cosim.model.linear import read_npz
        npz = read_npz(cfg.file, folder, f"{where}.file")
    no = len(cfg.sensors)
    get = lambda name: _array(getattr(cfg, name), f"{where}.{name}", folder, npz,  # noqa: E731
                              cfg.file)
    D = get("D")
    drives = f"drives {nu} actuator(s)"
    _shape(D, nu, no, f"{where}.D", f"the controller reads {no} sensor(s) and {drives}")
    if cfg.A is None:
        if cfg.B is not None or cfg.C is not None:
            raise ValueError(f"`{where}`: `B` and `C` need an `A` (the controller's states)")
        A, B, C = np.zeros((0, 0)), np.zeros((0, no)), np.zeros((nu, 0))
    else:
        if cfg.B is None or cfg.C is None:
            raise ValueError(f"`{where}`: a controller with states (`A`) needs `B` and `C`")
        A = get("A")
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"`{where}.A` must be square, got {A.shape[0]}×{A.shape[1]}")
        n = A.shape[0]
        if n > MAX_ORDER:
            raise ValueError(f"`{where}.A`: {n} states; at most {MAX_ORDER} are supported")
        B, C = get("B"), get("C")
        _shape(B, n, no, f"{where}.B", f"A is {n}×{n} and the controller reads {no} "
               "sensor(s)")
        _shape(C, nu, n, f"{where}.C", f"A is {n}×{n} and the controller {drives}")
    if cfg.time == "continuous" and A.size:
        A, B = held(A, B, dt)
    stable_or_error(A, f"`{where}`", "e^{A_c Δt}" if cfg.time == "continuous" else "A_c")
    for X in (A, B, C, D):
        X.setflags(write=False)
    return ControllerMatrices(A, B, C, D)
