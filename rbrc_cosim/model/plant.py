"""Continuous-time models, eqs. (1)-(9).

Structure (eq. 1) with an AMD on the roof, the excitation filter (eq. 2), the actuator
(eqs. 5-7) and sensor filters (eq. 4) assembled into

    v̇ = A v + B w + B_c u,     v = [w_f, y, y_f],  y = [x, ẋ]            (eq. 8-9)

with w of unit spectral intensity. Every function accepts complex parameter values, so
derivatives can be taken by the complex step.

Degrees of freedom x: floor displacements relative to the ground, then the AMD's
displacement relative to the ground. The control force f_c acts in +x on the AMD and in
-x on the roof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rbrc_cosim.model.kinds import QUANTITY_KINDS, Rows, measured_state
from rbrc_cosim.model.linear import LinearStructure, influence_matrix, linear_mck
from rbrc_cosim.model.parameters import ParameterValues, resolve
from rbrc_cosim.model.problem import (
    HydraulicActuator,
    KanaiTajimi,
    Matrices,
    Problem,
    ShearBuilding,
)
from rbrc_cosim.model.stages import FilterStage, sensor_filter
from rbrc_cosim.model.units import G


@dataclass
class Plant:
    """A, B, B_c of eq. (8), with named rows for outputs.

    ``rows`` maps an output name to (P, D): output = P v + D u. Sensors are stored under
    their own names, performance quantities under theirs.
    """

    A: np.ndarray
    B: np.ndarray
    Bc: np.ndarray
    n_dof: int
    n_wf: int
    has_amd: bool
    rows: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.A.shape[-1]


def shear_building_mck(masses, k_per_m, c_per_m):
    """M, C, K of a shear building: storey i (stiffness k_i = (k/M)_i M_i) joins floor i-1
    and floor i; floor 0 is the ground."""
    n = len(masses)
    k = [k_per_m[i] * masses[i] for i in range(n)]
    c = [c_per_m[i] * masses[i] for i in range(n)]
    dtype = np.result_type(*[np.asarray(x) for x in k + c], float)
    M = np.diag(np.asarray(masses, dtype=float)).astype(dtype)
    K = np.zeros((n, n), dtype)
    C = np.zeros((n, n), dtype)
    for i in range(n):
        for mat, val in ((K, k[i]), (C, c[i])):
            mat[i, i] += val
            if i > 0:
                mat[i - 1, i - 1] += val
                mat[i, i - 1] -= val
                mat[i - 1, i] -= val
    return M, C, K


@dataclass
class StructureModel:
    """Eq. (1) in the design model's coordinates: M, C, K, T_c, the ground's influence r
    (M⁻¹ times the ground force per unit −ẍ_g), and ψ, the physical DOFs in terms of the
    coordinates (None: they are the physical DOFs; a reduced model's x = Φq)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Tc: np.ndarray
    r: np.ndarray
    psi: np.ndarray | None = None
    R: np.ndarray | None = None     # every shaking direction's r (columns); None: r alone

    @property
    def influences(self) -> np.ndarray:
        """R, DOFs × directions."""
        return self.r[:, None] if self.R is None else self.R


def structure_mck(problem: Problem, values: ParameterValues, with_amd: bool = True):
    """M, C, K and the control-force distribution T_c (eq. 1) of the whole structure, AMD
    included if asked (what the co-simulation runs)."""
    s = structure_model(problem, values, with_amd)
    return s.M, s.C, s.K, s.Tc


def structure_model(problem: Problem, values: ParameterValues, with_amd: bool = True,
                    reduced: bool = False) -> StructureModel:
    """The structure of eq. (1), AMD included if asked; ``reduced``: in the modal
    coordinates of a linear structure's reduction, if it has one."""
    st = problem.structure
    Phi = st.basis if reduced and isinstance(st, LinearStructure) else None
    M, C, K, r = _structure(problem, values, Phi is not None)
    R = influence_matrix(st, Phi is not None) if isinstance(st, LinearStructure) else None
    n = M.shape[0]
    braces = _brace_columns(problem, n, Phi) if with_amd else np.zeros((n, 0))
    if not (with_amd and problem.amd is not None):
        return StructureModel(M, C, K, braces, r, Phi, R)
    a = problem.amd_dof
    r = np.concatenate([r, influence(problem)[[a]]])  # the AMD is shaken as its DOF is
    if R is not None:
        R = np.vstack([R, st.model.R[[a]]])
    if Phi is not None:
        out = _reduced_with_amd(problem, values, M, C, K, r, Phi)
        out.R = R
        return out
    ms, ks, cs = amd_properties(problem, values)
    dtype = np.result_type(M, C, K, np.asarray(ms), np.asarray(ks), np.asarray(cs))
    Ma, Ca, Ka = (np.zeros((n + 1, n + 1), dtype) for _ in range(3))
    Ma[:n, :n], Ca[:n, :n], Ka[:n, :n] = M, C, K
    Ma[n, n] = ms
    for mat, val in ((Ka, ks), (Ca, cs)):
        mat[a, a] += val
        mat[n, n] += val
        mat[n, a] -= val
        mat[a, n] -= val
    Tc = np.zeros((n + 1, 1 + braces.shape[1]))
    Tc[a, 0], Tc[n, 0] = -1.0, 1.0
    Tc[:n, 1:] = braces
    return StructureModel(Ma, Ca, Ka, Tc, r, None, R)


def _brace_columns(problem: Problem, n: int, Phi) -> np.ndarray:
    """T_c's columns of the [[actuators]]: each one's location vector on the structure's
    DOFs (in modal coordinates Φᵀt when reduced)."""
    nphys = n if Phi is None else Phi.shape[0]
    T = np.zeros((nphys, len(problem.actuators)))
    for j, a in enumerate(problem.actuators):
        for dof, c in a.vector:
            T[dof, j] += c
    return T if Phi is None else Phi.T @ T


def _reduced_with_amd(problem, values, M, C, K, r, Phi) -> StructureModel:
    """The AMD joined to x_a = t q (t: the attachment DOF's row of Φ) by its spring and
    dashpot; its force acts on q through −tᵀ."""
    ms, ks, cs = amd_properties(problem, values)
    t = Phi[problem.amd_dof]
    m = M.shape[0]
    dtype = np.result_type(M, C, K, np.asarray(ms), np.asarray(ks), np.asarray(cs))
    Ma, Ca, Ka = (np.zeros((m + 1, m + 1), dtype) for _ in range(3))
    Ma[:m, :m], Ca[:m, :m], Ka[:m, :m] = M, C, K
    Ma[m, m] = ms
    for mat, val in ((Ka, ks), (Ca, cs)):
        mat[:m, :m] += val * np.outer(t, t)
        mat[m, m] += val
        mat[m, :m] -= val * t
        mat[:m, m] -= val * t
    braces = _brace_columns(problem, Phi.shape[0], Phi)
    Tc = np.zeros((m + 1, 1 + braces.shape[1]))
    Tc[:m, 0], Tc[m, 0] = -t, 1.0
    Tc[:m, 1:] = braces
    psi = np.zeros((Phi.shape[0] + 1, m + 1))
    psi[:-1, :m], psi[-1, m] = Phi, 1.0
    return StructureModel(Ma, Ca, Ka, Tc, r, psi)


def _structure(problem: Problem, values: ParameterValues, reduced: bool = False):
    """M, C, K of the structure alone and its influence vector r (eq. 1)."""
    st = problem.structure
    if isinstance(st, ShearBuilding):
        M, C, K = shear_building_mck(st.floor_mass,
                                     [resolve(v, values) for v in st.stiffness_per_mass],
                                     [resolve(v, values) for v in st.damping_per_mass])
    elif isinstance(st, LinearStructure):
        return linear_mck(st, lambda v: resolve(v, values), reduced)
    else:
        assert isinstance(st, Matrices)
        M, C, K = (np.array(getattr(st, k), dtype=float) for k in ("M", "C", "K"))
    return M, C, K, np.ones(M.shape[0])


def influence(problem: Problem) -> np.ndarray:
    """r of eq. (1): the ground acceleration's share of each DOF of the structure."""
    st = problem.structure
    if isinstance(st, LinearStructure):
        return st.model.r
    return np.ones(st.storeys)


def amd_mass(problem: Problem, values: ParameterValues):
    """M_s = μ · rᵀ M r: μ times the mass the ground shakes (Σ M_i of a shear building)."""
    st = problem.structure
    if isinstance(st, ShearBuilding):
        total = sum(st.floor_mass)
    elif isinstance(st, LinearStructure):
        total = st.model.shaken_mass
    else:
        total = float(np.trace(st.M))
    return resolve(problem.amd.mass_ratio, values) * total


def amd_properties(problem: Problem, values: ParameterValues):
    """(M_s, k_s, c_s) of the AMD (eq. 1): its mass, and its spring and dashpot per unit
    of that mass times the mass."""
    ms = amd_mass(problem, values)
    return (ms, resolve(problem.amd.stiffness_per_mass, values) * ms,
            resolve(problem.amd.damping_per_mass, values) * ms)


def kanai_tajimi_S0(omega_g, zeta_g):
    """Eq. (31): S0 = 0.03 ζ_g / (π ω_g (4ζ_g² + 1)) g² s, so that σ(ẍ_g) ≈ 0.12 g."""
    return 0.03 * zeta_g / (math.pi * omega_g * (4 * zeta_g**2 + 1)) * G**2


def excitation_filter(problem: Problem, values: ParameterValues, ex=None):
    """Eq. (2): A_wf, B_wf, C_wf, and the direct term D_wf for white noise (f = D_wf w), of
    the problem's excitation (or of ``ex``, one direction's)."""
    ex = problem.excitation if ex is None else ex
    if ex.kind == "white-noise":
        S0 = resolve(ex.S0, values)
        return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                np.sqrt(S0) * np.ones((1, 1)))
    assert isinstance(ex, KanaiTajimi)
    wg, zg = resolve(ex.omega_g, values), resolve(ex.zeta_g, values)
    S0 = kanai_tajimi_S0(wg, zg) if ex.S0 == "eq31" else resolve(ex.S0, values)
    # x_f'' + 2ζω x_f' + ω² x_f = √S0 w ;  ẍ_g = -(2ζω x_f' + ω² x_f)  gives eq. (30)
    dtype = np.result_type(np.asarray(wg), np.asarray(zg), float)
    A = np.array([[0, 1], [-wg**2, -2 * zg * wg]], dtype=dtype)
    B = np.array([[0], [np.sqrt(S0)]], dtype=np.result_type(np.asarray(S0), float))
    C = np.array([[-wg**2, -2 * zg * wg]], dtype=dtype)
    return A, B, C, np.zeros((1, 1))


def _stacked(filters):
    """Several directions' excitation filters as one: A_wf block-diagonal, a column of
    B_wf and D_wf and a row of C_wf per direction (independent unit white noises)."""
    if len(filters) == 1:
        return filters[0]
    from scipy.linalg import block_diag
    A = block_diag(*[f[0] for f in filters]) if any(f[0].size for f in filters) else \
        np.zeros((0, 0))
    B = block_diag(*[f[1] for f in filters])
    C = block_diag(*[f[2] for f in filters])
    D = block_diag(*[f[3] for f in filters])
    n = sum(f[0].shape[0] for f in filters)
    return (A.reshape(n, n), B.reshape(n, len(filters)), C.reshape(len(filters), n), D)


def build_plant(problem: Problem, values: ParameterValues, with_amd: bool = True,
                sensors=None) -> Plant:
    """Assemble eq. (8)-(9) at the parameter values (every parameter by name).

    ``sensors``: the sensors to include (default all); a controller's design model needs
    only its own, and leaving the others' filter states out changes no response statistic.

    Long, and kept whole: it writes the blocks of one state-space matrix (structure,
    ground filter, actuators, sensor filters) into shared index ranges, so that eq. (8)
    reads top to bottom as the paper states it.
    """
    sm = structure_model(problem, values, with_amd, reduced=True)
    M, C, K, Tc, psi = sm.M, sm.C, sm.K, sm.Tc, sm.psi
    nd = M.shape[0]
    n_phys = nd if psi is None else psi.shape[0]     # physical DOFs, the AMD's included
    nu = Tc.shape[1]                                 # actuators: the AMD's, then braces'
    ncol = max(nu, 1)          # u's width: without actuators, one command acting on nothing
    has_amd = nu > 0 and problem.amd is not None
    filters = [excitation_filter(problem, values, problem.excitation_for(d))
               for d in problem.directions]          # one per shaking direction
    Awf, Bwf, Cwf, Dwf = _stacked(filters)
    nwf = Awf.shape[0]
    Minv = np.linalg.inv(M)
    ones = sm.influences
    hydraulic = has_amd and isinstance(problem.actuator, HydraulicActuator)
    keep = (lambda s: True) if sensors is None else (lambda s: s.name in sensors)  # noqa: E731
    filtered = [s for s in problem.sensors if s.cutoff is not None and keep(s)]
    pumps = [j for j, a in enumerate(problem.actuators if nu else (), start=int(has_amd))
             if a.dynamics is not None]            # braces with actuator dynamics
    nyf = int(hydraulic) + len(pumps) + 2 * len(filtered)
    n = nwf + 2 * nd + nyf
    cut = [np.asarray(resolve(s.cutoff, values)) for s in filtered]
    dtype = np.result_type(M, C, K, Awf, Bwf, Cwf, Dwf, float, *cut)
    A = np.zeros((n, n), dtype)
    B = np.zeros((n, len(filters)), dtype)
    Bc = np.zeros((n, ncol), dtype)
    ix, iv, if0 = nwf, nwf + nd, nwf + 2 * nd   # offsets of x, ẋ, y_f
    A[:nwf, :nwf] = Awf
    B[:nwf] = Bwf
    # ground acceleration ẍ_g = C_wf w_f + D_wf w enters as -M·1·ẍ_g, i.e. -1·ẍ_g per mass
    A[iv:iv + nd, :nwf] = -ones @ Cwf
    B[iv:iv + nd] = -ones @ Dwf
    A[ix:ix + nd, iv:iv + nd] = np.eye(nd)
    A[iv:iv + nd, ix:ix + nd] = -Minv @ K
    A[iv:iv + nd, iv:iv + nd] = -Minv @ C
    # control forces f = F_P v + F_D u, one per actuator: the AMD's f_c = κ u (ideal) or
    # its actuator's state (eqs. 5-7), then each brace's κ_j u_j; they act through T_c
    F_P = np.zeros((ncol, n), dtype)
    F_D = np.zeros((ncol, ncol), dtype)
    for j, a in enumerate(problem.actuators if nu else (), start=int(has_amd)):
        F_D[j, j] = a.force_per_command if a.dynamics is None else 0.0
    for k, j in enumerate(pumps, start=if0 + int(hydraulic)):   # eq. (7) along T_c's column
        Af, Bf, Bfu = hydraulic_coefficients(problem.actuators[j - int(has_amd)].dynamics,
                                             values)
        A[k, k] = Af
        A[k, iv:iv + nd] += Bf * Tc[:, j]             # ẋ_a: the velocity along its location
        Bc[k, j] = Bfu
        F_P[j, k] = 1.0
    if has_amd:
        if hydraulic:
            Af, Bf, Bfu = hydraulic_coefficients(problem.actuator, values)
            A[if0, if0] = Af
            A[if0, iv + nd - 1] += Bf      # ẋ_a = ẋ_AMD - ẋ_roof
            if psi is None:
                A[if0, iv + problem.amd_dof] -= Bf
            else:
                A[if0, iv:iv + nd] -= Bf * psi[problem.amd_dof]
            Bc[if0, 0] = Bfu
            F_P[0, if0] = 1.0
        else:
            F_D[0, 0] = problem.actuator.force_per_command
    if nu:
        A[iv:iv + nd] += Minv @ Tc @ F_P
        Bc[iv:iv + nd] += Minv @ Tc @ F_D
    plant = Plant(A, B, Bc, nd, nwf, has_amd)

    # a physical DOF's row of a coordinate matrix: the row itself, or ψ_dof times it
    of = (lambda X, dof: X[dof]) if psi is None else (lambda X, dof: psi[dof] @ X)  # noqa: E731

    def abs_accel(dof):
        """Absolute acceleration of a DOF: (M⁻¹(-K x - C ẋ + T_c f_c))_dof, no w term (a
        reduced model's: that of its retained modes)."""
        P = np.zeros((1, n), dtype)
        P[0, ix:ix + nd] = -of(Minv @ K, dof)
        P[0, iv:iv + nd] = -of(Minv @ C, dof)
        D = np.zeros((1, ncol), dtype)
        if nu:
            t = of(Minv @ Tc, dof)
            P, D = P + t @ F_P, D + t @ F_D
        return P, D

    forces = {name: (F_P[[j]], F_D[[j]]) for j, name in
              enumerate(problem.actuator_names if nu else [])}
    static = _static_correction(problem, values, sm, Cwf, F_P, F_D, n, ix, iv, has_amd)
    rows = Rows(n, n_phys, ix, iv, dtype, abs_accel, ncol,
                amd_mass(problem, values) if has_amd else None, problem.amd_dof, psi,
                forces, static)
    # sensors (eq. 4 for the filtered ones: H_i or H_d, a FilterStage on the reading)
    k = if0 + int(hydraulic) + len(pumps)
    for s in problem.sensors:
        dof = s.floor - 1
        if dof >= n_phys or not keep(s):
            continue  # not asked for, or the AMD's sensor on a structure built without it
        P, D = rows.state(measured_state(s), dof)
        if s.cutoff is not None:
            P, D = append_stage(A, Bc, P, D, k, sensor_filter(s, resolve(s.cutoff, values)))
            k += 2
        plant.rows[s.name] = (P, D)
    for q in problem.quantities:
        kind = QUANTITY_KINDS[q.kind]
        if (has_amd or not kind.needs_amd) and (nu or not kind.needs_actuator):
            plant.rows[q.name] = kind.row(rows, q)
    return plant


def _static_correction(problem: Problem, values: ParameterValues, sm: StructureModel, Cwf,
                       F_P, F_D, n: int, ix: int, iv: int, has_amd: bool):
    """(S_v, S_u): the static correction of every physical DOF's displacement, x = ψq +
    S_v v + S_u u, where a reduced linear structure asks for one (else None). The load on
    the structure's DOFs, f = −M R ẍ_g + Σ_j t_j f_j + (the AMD's spring, dashpot and
    force at its DOF), is a row of v and u per DOF (ẍ_g = C_wf w_f: a filtered ground
    motion, refused at load otherwise); S = (K⁻¹ − Φ(ΦᵀKΦ)⁻¹Φᵀ) times it (the AMD's own
    DOF needs none)."""
    st = problem.structure
    if not (isinstance(st, LinearStructure) and sm.psi is not None
            and st.reduction is not None and st.reduction.static):
        return None
    m = st.model
    nk = len(m.kept)
    dtype = np.result_type(F_P, F_D, Cwf, float)
    Lv = np.zeros((nk, n), dtype)
    Lu = np.zeros((nk, F_D.shape[1]), dtype)
    Lv[:, :Cwf.shape[1]] = -(m.M @ m.R) @ Cwf           # the ground, each direction's row
    T = _brace_columns(problem, nk, None)               # each brace on the physical DOFs
    first = int(has_amd)
    Lv += T @ F_P[first:first + T.shape[1]]
    Lu += T @ F_D[first:first + T.shape[1]]
    if has_amd:                 # on the attachment DOF: k_s(x_a − x) + c_s(ẋ_a − ẋ) − f_c
        a, q = problem.amd_dof, sm.psi.shape[1] - 1       # the AMD's coordinate is the last
        _, ks, cs = amd_properties(problem, values)
        t = sm.psi[a, :q]
        Lv[a, ix + q] += ks
        Lv[a, ix:ix + q] -= ks * t
        Lv[a, iv + q] += cs
        Lv[a, iv:iv + q] -= cs * t
        Lv[a] -= F_P[0]
        Lu[a] -= F_D[0]
    S = st.residual(np.hstack([Lv, Lu]))
    extra = sm.psi.shape[0] - nk                        # the AMD's DOF: no correction
    S = np.vstack([S, np.zeros((extra, S.shape[1]), S.dtype)])
    return S[:, :n], S[:, n:]


def hydraulic_coefficients(act: HydraulicActuator, values: ParameterValues):
    """Eq. (7)'s A_f, B_f, B_fu: ḟ = A_f f + B_f ẋ_a + B_fu u."""
    beta, V = resolve(act.bulk_modulus, values), resolve(act.volume, values)
    ka, kq, area = resolve(act.k_a, values), resolve(act.k_q, values), resolve(act.area, values)
    return -2 * beta * ka / V, -2 * beta * area**2 / V, 2 * beta * area * kq / V


def append_stage(A: np.ndarray, Bc: np.ndarray, P: np.ndarray, D: np.ndarray, k: int,
                 stage: FilterStage) -> tuple[np.ndarray, np.ndarray]:
    """Put ``stage`` on the reading P v + D u, its two states at k, k+1 of A (in place):
    returns the filtered reading's row."""
    As, bs, cs = stage.matrices()
    A[k:k + 2, k:k + 2] = As
    A[k:k + 2] += np.outer(bs, P[0])              # the stage's input: P v + D u
    Bc[k:k + 2] += np.outer(bs, D[0])
    P = np.zeros((1, A.shape[-1]), dtype=np.result_type(A.dtype, As.dtype))
    P[0, k:k + 2] = cs
    return P, np.zeros_like(D)


def modal_properties(M, C, K):
    """Natural frequencies (Hz) and damping ratios of M ẍ + C ẋ + K x = 0, sorted."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[np.imag(lam) > 0]
    lam = lam[np.argsort(np.abs(lam))]
    wn = np.abs(lam)
    return wn / (2 * math.pi), -np.real(lam) / wn


def optimal_passive_amd(omega_1: float, mu: float) -> tuple[float, float]:
    """Eq. (29): the AMD tuning that is optimal for the first mode under white noise.

    Returns (k_s/M_s, c_s/M_s) = (ω_s², 2ζ_s ω_s).
    """
    ws = omega_1 * math.sqrt((2 - mu) / (2 * (mu + 1) ** 2))
    zs = math.sqrt(mu * (3 * mu + 4) / (2 * (mu + 1) * (mu + 2)))
    return ws**2, 2 * zs * ws
