"""A general linear structure (``[structure] kind = "linear"``): an engineer's own
finite-element model as the design model of eq. (1).

    M ẍ + C ẋ + K x = −M r ẍ_g + T_c f_c,      K = Σ_j s_j K_j,

with each scale s_j a number or an entry of ``[parameters]``: the substructure
parametrisation of Bayesian model updating (a K_j per storey, per wall, per element group;
a K_j scaled by 1 is the fixed part K₀). Damping is Rayleigh (C = a₀M + a₁K, the
coefficients numbers or parameters), modal (ratios ζ_i of the undamped modes), or
C = Σ_j s_j C_j. r is the ground motion's influence vector: 1 on every DOF of the shaking
direction (the part of a DOF's label after its last dot: ``"3.ux"`` is node 3's ux), or
given.

Matrices are given inline (a list of rows) or by name: an array of the ``file`` beside the
problem (``.npz``), or a file of their own (``.mtx`` Matrix Market, ``.npy``).

A DOF without mass (a rotation of a frame whose masses are lumped at translations) is
condensed out statically after K(θ) is assembled: K_c = K_mm − K_mo K_oo⁻¹ K_om, and C
through the same transformation T = [I; −K_oo⁻¹ K_om]. That is exact for Rayleigh damping
(the a₁K part condenses to a₁K_c, since a massless DOF's equation is then
a₁ṡ + s = 0 with s its elastic force) and for C_j that touch only DOFs with mass; sensors
and quantities refer to the DOFs that keep their mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, model_validator

Value = Union[float, str]
MatrixRef = Union[str, list[list[float]]]
VectorRef = Union[str, list[float]]

MAX_DOFS = 5000        # DOFs of a model file (dense matrices: 200 MB at this size)
# DOFs with mass: the co-simulation runs them (and the AMD's) in a LinearStateSpace FMU of
# at most 200 states (fmu.specs.MAX_STATES), so 99; more needs the modal reduction
MAX_WITH_MASS = 99


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Term(_Strict):
    """s · X: a matrix and its scale (a number, or a parameter's name)."""

    matrix: MatrixRef
    scale: Value = 1.0


class Rayleigh(_Strict):
    kind: Literal["rayleigh"]
    mass: Value = 0.0         # a₀ (s⁻¹)
    stiffness: Value = 0.0    # a₁ (s)

    @model_validator(mode="after")
    def _signs(self):
        for k in ("mass", "stiffness"):
            v = getattr(self, k)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"`damping.{k}` = {v}: a Rayleigh coefficient is a finite "
                                 "number ≥ 0")
        return self


class ModalDamping(_Strict):
    kind: Literal["modal"]
    ratios: Union[Value, list[Value]] = Field(description="ζ of each undamped mode, lowest "
                                              "first; the last applies to the higher modes")


class Reduction(_Strict):
    """Modal truncation of the design model: the first ``modes`` undamped modes, or those
    within ``band`` (Hz), of K and M at the nominal parameter values. The co-simulation
    still runs the whole model, so a reduced design's error is measured, not assumed."""

    modes: int | None = Field(None, ge=1)
    band: tuple[float, float] | None = None
    static: bool = Field(False, description="static correction: the displacements add the "
                         "truncated modes' quasi-static response to the loads (ground, "
                         "actuators, the AMD's spring and dashpot), (K⁻¹ − Φ(ΦᵀKΦ)⁻¹Φᵀ)f "
                         "at the nominal parameters; velocities and accelerations stay "
                         "those of the retained modes")

    @model_validator(mode="after")
    def _one(self):
        if (self.modes is None) == (self.band is None):
            raise ValueError("`structure.reduction`: give `modes` (a count) or `band` "
                             "([low, high] Hz), one of them")
        if self.band is not None and not (0 <= self.band[0] < self.band[1]
                                          and math.isfinite(self.band[1])):
            raise ValueError(f"`structure.reduction.band` = {list(self.band)}: [low, high] "
                             "in Hz with 0 ≤ low < high")
        return self


class DampingTerms(_Strict):
    kind: Literal["matrices"]
    terms: list[Term] = Field(min_length=1)


@dataclass(frozen=True)
class LinearModel:
    """A linear structure's arrays, read and checked, as assembly needs them: M and r on
    the DOFs with mass, and each stiffness or damping term as its nonzeros (rows, columns,
    values) in the DOF order kept then free, with its scale (a storey's K_j touches a few
    DOFs of hundreds, and dense copies of every term would be kept for nothing)."""

    labels: tuple[str, ...]           # every DOF of the file
    kept: tuple[int, ...]             # DOFs with mass, in file order
    M: object                         # np.ndarray on the kept DOFs
    r: object                         # the influence vector on the kept DOFs (1st direction)
    K: tuple                          # (((rows, columns, values), scale), ...)
    C: tuple = ()                     # the same, for damping of kind "matrices"
    R: object = None                  # kept DOFs × directions: every direction's r

    @property
    def kept_labels(self) -> tuple[str, ...]:
        return tuple(self.labels[i] for i in self.kept)

    @property
    def shaken_mass(self) -> float:
        """rᵀ M r: the mass the ground shakes (an AMD's mass ratio is of it)."""
        return float(self.r @ self.M @ self.r)


class LinearStructure(_Strict):
    """The ``[structure]`` of kind ``linear``; see the module's documentation."""

    kind: Literal["linear"]
    file: str | None = Field(None, description="an .npz beside the problem file holding the "
                             "arrays that the fields name")
    dofs: Union[str, list[str]] = Field("dofs", description="the DOF labels (node.direction), "
                                        "or the name of the file's array of them")
    mass: MatrixRef = "M"
    stiffness: list[Term] = Field(min_length=1)
    damping: Annotated[Union[Rayleigh, ModalDamping, DampingTerms], Field(discriminator="kind")]
    ground: Union[str, list[str]] = Field(
        "ux", description="the shaking direction: r = 1 on the DOFs whose label ends in "
        ".GROUND; or a list of directions (bidirectional: [\"ux\", \"uy\"]), each with "
        "its own influence vector and excitation")
    influence: VectorRef | None = Field(None, description="r itself, instead of `ground`")
    reduction: Reduction | None = None
    _model: LinearModel | None = PrivateAttr(None)
    _basis: object = PrivateAttr(None)      # Φ (DOFs with mass × modes), mass-normalised
    _K0: object = PrivateAttr(None)         # K at the nominal values (the static correction)

    @property
    def directions(self) -> list[str]:
        """The shaking directions, in order (one unless `ground` lists several)."""
        return list(self.ground) if isinstance(self.ground, list) else [self.ground]

    @model_validator(mode="after")
    def _inline_sizes(self):
        if isinstance(self.ground, list) and (not 1 <= len(self.ground) <= 3
                                              or len(set(self.ground)) != len(self.ground)):
            raise ValueError(f"`structure.ground` = {self.ground}: one to three distinct "
                             "directions")
        if isinstance(self.dofs, list) and len(set(self.dofs)) != len(self.dofs):
            dup = sorted({d for d in self.dofs if self.dofs.count(d) > 1})
            raise ValueError(f"`dofs` must be unique labels; repeated: {dup}")
        return self

    # -- after loading ------------------------------------------------------------------
    @property
    def model(self) -> LinearModel:
        if self._model is None:
            raise ValueError("the linear structure's matrices are not loaded")
        return self._model

    @property
    def storeys(self) -> int:
        """The DOFs of the design model (those with mass): what a shear building's floors
        are to the rest of the package."""
        return len(self.model.kept)

    def index(self, label: str, where: str) -> int:
        """The design model's index of a DOF label (0-based), or a ValueError naming
        ``where``."""
        m = self.model
        if label not in m.labels:
            near = [x for x in m.labels if x.split(".")[0] == label.split(".")[0]]
            hint = f"this node has {near}" if near else f"e.g. {list(m.labels[:4])}"
            raise ValueError(f"{where}: no DOF '{label}' in the structure (labels are "
                             f"node.direction; {hint})")
        i = m.labels.index(label)
        if i not in m.kept:
            raise ValueError(f"{where}: DOF '{label}' has no mass, so it is condensed out of "
                             "the design model; refer to a DOF with mass")
        return m.kept.index(i)

    @property
    def basis(self):
        """Φ of the reduction (None: the design model keeps every DOF with mass)."""
        return self._basis

    def set_basis(self, resolve) -> None:
        """The reduction's modes at the values ``resolve`` gives (the nominal ones)."""
        if self.reduction is None:
            return
        import numpy as np
        import scipy.linalg
        M, _, K, _ = linear_mck(self, resolve)
        lam, Phi = scipy.linalg.eigh(np.real(K), np.real(M))
        hz = np.sqrt(np.maximum(lam, 0.0)) / (2 * math.pi)
        red = self.reduction
        if red.modes is not None:
            if red.modes > len(lam):
                raise ValueError(f"`structure.reduction.modes` = {red.modes}: the model has "
                                 f"{len(lam)} modes")
            keep = np.arange(red.modes)
        else:
            keep = np.flatnonzero((hz >= red.band[0]) & (hz <= red.band[1]))
            if not len(keep):
                raise ValueError(f"`structure.reduction.band` = {list(red.band)} Hz holds no "
                                 f"mode (the model's: {hz[0]:.4g} to {hz[-1]:.4g} Hz)")
        self._basis = Phi[:, keep]
        if red.static:
            self._K0 = np.real(K)

    def residual(self, F):
        """The static correction of loads F (DOFs with mass × columns): the truncated
        modes' quasi-static displacements (K⁻¹ − Φ(ΦᵀKΦ)⁻¹Φᵀ)F, K at the nominal values;
        None without a correction."""
        if self._K0 is None:
            return None
        import numpy as np
        K, Phi = self._K0, self._basis
        return np.linalg.solve(K, F) - Phi @ np.linalg.solve(Phi.T @ K @ Phi, Phi.T @ F)

    @property
    def default_amd_dof(self) -> int:
        """Where an AMD goes when ``[amd] dof`` is not given: the last DOF with mass that
        the ground shakes (r ≠ 0), in file order."""
        m = self.model
        shaken = [k for k in range(len(m.kept)) if m.r[k] != 0]
        return shaken[-1] if shaken else len(m.kept) - 1

    def scales(self) -> list[tuple[str, Value]]:
        """(where, value) of every scale or coefficient that may name a parameter."""
        out = [(f"structure.stiffness[{j}].scale", t.scale) for j, t in enumerate(self.stiffness)]
        d = self.damping
        if isinstance(d, Rayleigh):
            out += [("structure.damping.mass", d.mass), ("structure.damping.stiffness",
                                                          d.stiffness)]
        elif isinstance(d, ModalDamping):
            ratios = d.ratios if isinstance(d.ratios, list) else [d.ratios]
            out += [(f"structure.damping.ratios[{i}]", v) for i, v in enumerate(ratios)]
        else:
            out += [(f"structure.damping.terms[{j}].scale", t.scale)
                    for j, t in enumerate(d.terms)]
        return out

    def load(self, folder: str) -> None:
        """Read and check the arrays (ValueError naming the field on any fault)."""
        import numpy as np
        arrays = _Arrays(self.file, folder)
        labels = arrays.labels(self.dofs)
        n = len(labels)
        if not 1 <= n <= MAX_DOFS:
            raise ValueError(f"`structure.dofs`: {n} DOFs; 1 to {MAX_DOFS} are supported")
        M = arrays.matrix(self.mass, "structure.mass", n)
        _symmetric(M, "structure.mass")
        massive = np.any(M != 0, axis=1)
        kept = tuple(int(i) for i in np.flatnonzero(massive))
        if not kept:
            raise ValueError("`structure.mass` is zero: the model defines no mass")
        if len(kept) > MAX_WITH_MASS:
            raise ValueError(f"`structure.mass`: {len(kept)} DOFs have mass; at most "
                             f"{MAX_WITH_MASS} are supported (the co-simulation's "
                             "state-space FMU), so lump the masses or reduce the model")
        free = [int(i) for i in np.flatnonzero(~massive)]
        Mk = M[np.ix_(kept, kept)]
        try:
            np.linalg.cholesky(Mk)
        except np.linalg.LinAlgError:
            raise ValueError("`structure.mass` is not positive definite on the DOFs with "
                             "mass") from None
        K = tuple((arrays.matrix(t.matrix, f"structure.stiffness[{j}].matrix", n), t.scale)
                  for j, t in enumerate(self.stiffness))
        for j, (X, _) in enumerate(K):
            _symmetric(X, f"structure.stiffness[{j}].matrix")
        C = ()
        if isinstance(self.damping, DampingTerms):
            C = tuple((arrays.matrix(t.matrix, f"structure.damping.terms[{j}].matrix", n),
                       t.scale) for j, t in enumerate(self.damping.terms))
            for j, (X, _) in enumerate(C):
                _symmetric(X, f"structure.damping.terms[{j}].matrix")
                if free and np.any(X[free]):
                    raise ValueError(f"`structure.damping.terms[{j}].matrix` damps a DOF "
                                     f"without mass ('{labels[free[0]]}'...); give damping "
                                     "on DOFs with mass, or Rayleigh damping")
        if self.influence is not None:
            if isinstance(self.ground, list):
                raise ValueError("`structure.influence` gives one direction's r; with it, "
                                 "`structure.ground` names no list of directions")
            R = arrays.vector(self.influence, "structure.influence", n)[:, None]
        else:
            R = np.zeros((n, len(self.directions)))
            for d, g in enumerate(self.directions):
                R[:, d] = [1.0 if x.rsplit(".", 1)[-1] == g else 0.0 for x in labels]
                if not R[:, d].any():
                    raise ValueError(f"`structure.ground` = '{g}': no DOF label ends in "
                                     f".{g} (labels: {list(labels[:6])}...)")
        arrays.all_used()
        order = list(kept) + free
        position = np.empty(n, dtype=np.intp)
        position[order] = np.arange(n)

        def nonzeros(X):
            i, j = np.nonzero(X)
            return position[i], position[j], X[i, j]

        Rk = R[list(kept)]
        self._model = LinearModel(tuple(labels), kept, Mk, Rk[:, 0],
                                  tuple((nonzeros(X), s) for X, s in K),
                                  tuple((nonzeros(X), s) for X, s in C), Rk)


def _symmetric(X, where: str) -> None:
    import numpy as np
    scale = float(np.max(np.abs(X))) if X.size else 0.0
    if scale and float(np.max(np.abs(X - X.T))) > 1e-10 * scale:
        i, j = np.unravel_index(np.argmax(np.abs(X - X.T)), X.shape)
        raise ValueError(f"`{where}` is not symmetric: entry ({i + 1},{j + 1}) is "
                         f"{X[i, j]:.6g}, ({j + 1},{i + 1}) is {X[j, i]:.6g}")


def read_npz(file: str, folder: str, where: str) -> dict:
    """The arrays of the .npz archive ``file`` in ``folder`` (``where``: the field, for
    the message)."""
    from rbrc_cosim.io.matrices import load_npz
    path = Path(folder or ".") / file
    if path.suffix != ".npz":
        raise ValueError(f"`{where}` = '{file}': an .npz archive of arrays is expected (a "
                         "single matrix may be named by its own .mtx or .npy file instead)")
    return load_npz(path, where)


def read_named_array(name: str, where: str, folder: str, npz: dict | None, file: str | None):
    """The array a field names: an .mtx or .npy file of its own in ``folder``, or an
    array of the archive ``npz`` (read from ``file``). Sizes and kinds are bounded before
    the data is read (:mod:`rbrc_cosim.io.matrices`)."""
    from rbrc_cosim.io.matrices import load_mtx, load_npy
    if name.endswith((".mtx", ".npy")):
        path = Path(folder or ".") / name
        return load_npy(path, where) if name.endswith(".npy") else load_mtx(path, where)
    if not npz or name not in npz:
        have = f"the arrays of '{file}' are {sorted(npz or {})}" if file else \
            "no `file` is given"
        raise ValueError(f"`{where}` = '{name}': no such array ({have}; or name an "
                         ".mtx or .npy file)")
    return npz[name]


class _Arrays:
    """The arrays the fields name: of the .npz ``file``, or files of their own."""

    def __init__(self, file: str | None, folder: str):
        self.folder = folder
        self.used: set[str] = set()
        self.file = file
        self.npz: dict = {} if file is None else read_npz(file, folder, "structure.file")

    def _named(self, name: str, where: str):
        X = read_named_array(name, where, self.folder, self.npz, self.file)
        if not name.endswith((".mtx", ".npy")):
            self.used.add(name)
        return X

    def labels(self, ref) -> list[str]:
        if isinstance(ref, list):
            return list(ref)
        x = self._named(ref, "structure.dofs")
        out = [str(v) for v in x.reshape(-1)]
        if len(set(out)) != len(out):
            raise ValueError("`structure.dofs`: the labels must be unique")
        return out

    def matrix(self, ref, where: str, n: int):
        import numpy as np
        X = np.array(ref, dtype=float) if isinstance(ref, list) else self._named(ref, where)
        if X.dtype.kind not in "biuf":
            raise ValueError(f"`{where}` holds '{X.dtype}' values, not real numbers")
        try:
            X = np.asarray(X, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"`{where}` is not a matrix of numbers") from None
        if X.shape != (n, n):
            raise ValueError(f"`{where}` is {'×'.join(map(str, X.shape))}; the structure has "
                             f"{n} DOFs, so {n}×{n} is expected")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"`{where}` has a non-finite entry")
        return X

    def vector(self, ref, where: str, n: int):
        import numpy as np
        x = np.array(ref, dtype=float) if isinstance(ref, list) else self._named(ref, where)
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (n,) or not np.all(np.isfinite(x)):
            raise ValueError(f"`{where}` must be {n} finite numbers, got shape {x.shape}")
        return x

    def all_used(self) -> None:
        """A stiffness or damping matrix of the file that no term uses is a mistake (a
        substructure the model forgot), not something to ignore."""
        left = sorted(k for k in self.npz if k not in self.used and k[:1] in "KC")
        if left:
            raise ValueError(f"`structure.file` '{self.file}' has {left}, which no "
                             "`structure.stiffness` or `structure.damping` term uses")


# -- assembly (eq. 1) -------------------------------------------------------------------

def _sum(terms, n: int, resolve):
    """Σ s_j X_j (n × n), in the order kept DOFs then free ones, from each term's
    nonzeros."""
    import numpy as np
    vals = [resolve(s) for _, s in terms]
    dtype = np.result_type(float, *[np.asarray(v) for v in vals])
    out = np.zeros((n, n), dtype)
    for ((i, j, x), _), v in zip(terms, vals):
        out[i, j] += v * x                 # (i, j) pairs are distinct within a term
    return out


def linear_mck(st: LinearStructure, resolve, reduced: bool = False):
    """M, C, K and r of the structure (the DOFs with mass), at the parameter values
    ``resolve`` gives: K = Σ s_j K_j assembled, then condensed; complex values welcome
    (the complex step). ``reduced``: in the modal coordinates q of the reduction (x = Φq),
    ΦᵀMΦ, ΦᵀCΦ, ΦᵀKΦ and the participation Γ = (ΦᵀMΦ)⁻¹ΦᵀM r in place of r."""
    M, C, K, r = _condensed(st, resolve)
    Phi = st.basis
    if not reduced or Phi is None:
        return M, C, K, r
    import numpy as np
    Mr = Phi.T @ M @ Phi
    return Mr, Phi.T @ C @ Phi, Phi.T @ K @ Phi, np.linalg.solve(Mr, Phi.T @ (M @ r))


def influence_matrix(st: LinearStructure, reduced: bool = False):
    """R: every shaking direction's influence vector as a column (kept DOFs × directions),
    or in the reduction's modal coordinates its participation (ΦᵀMΦ)⁻¹ΦᵀM R."""
    R, M = st.model.R, st.model.M
    Phi = st.basis
    if not reduced or Phi is None:
        return R
    import numpy as np
    return np.linalg.solve(Phi.T @ M @ Phi, Phi.T @ (M @ R))


def _condensed(st: LinearStructure, resolve):
    import numpy as np
    m = st.model
    n, nk = len(m.labels), len(m.kept)
    K = _sum(m.K, n, resolve)               # kept DOFs first, then the free ones
    M = m.M
    if nk < n:
        try:
            X = np.linalg.solve(K[nk:, nk:], K[nk:, :nk])     # K_oo⁻¹ K_om
        except np.linalg.LinAlgError:
            raise ValueError("the stiffness of the DOFs without mass is singular (a node "
                             "with no element, or a mechanism)") from None
        T = np.vstack([np.eye(nk), -X])
        Kc = K[:nk, :nk] - K[:nk, nk:] @ X
    else:
        Kc, T = K, None
    d = st.damping
    if isinstance(d, Rayleigh):
        C = resolve(d.mass) * M + resolve(d.stiffness) * Kc
    elif isinstance(d, ModalDamping):
        C = _modal_damping(M, Kc, d.ratios if isinstance(d.ratios, list) else [d.ratios],
                           resolve)
    else:
        Cf = _sum(m.C, n, resolve)
        C = Cf if T is None else T.T @ Cf @ T
    Kc = 0.5 * (Kc + Kc.T)
    return M, C, Kc, m.r


def _modal_damping(M, K, ratios, resolve):
    """C = M Φ diag(2ζ_i ω_i) Φ⁻¹ with M⁻¹K = Φ Λ Φ⁻¹ (independent of how Φ is scaled,
    and analytic in K: the complex step goes through)."""
    import numpy as np
    lam, Phi = np.linalg.eig(np.linalg.solve(M, K))
    order = np.argsort(lam.real)
    lam, Phi = lam[order], Phi[:, order]
    z = [resolve(v) for v in ratios]
    zeta = np.array([z[min(i, len(z) - 1)] for i in range(len(lam))])
    C = M @ Phi @ np.diag(2 * zeta * np.sqrt(lam)) @ np.linalg.inv(Phi)
    return C if np.iscomplexobj(K) or np.iscomplexobj(zeta) else C.real


def check_positive(st: LinearStructure, resolve, which: str) -> None:
    """K(θ) positive definite on the design model at ``which`` values (else the model
    has a mechanism, or a scale is negative)."""
    import numpy as np
    _, C, K, _ = linear_mck(st, resolve)
    try:
        np.linalg.cholesky(np.real(K))
    except np.linalg.LinAlgError:
        w = np.linalg.eigvalsh(np.real(K))
        raise ValueError(f"the stiffness K = Σ s_j K_j at the {which} parameter values is not "
                         f"positive definite (smallest eigenvalue {w[0]:.3g}): a mechanism, "
                         "or a negative scale") from None
    if not np.all(np.isfinite(C)):
        raise ValueError(f"the damping at the {which} parameter values is not finite")
