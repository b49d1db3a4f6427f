"""The designs a controls engineer would make instead (issue 27): LQG and H2 through
python-control, on the problem's own design model, each a state-space controller on a
configuration's sensors, judged like every other controller by P(F|Θ) of eq. (28); and the
LQG whose weights are chosen to minimise P(F|Θ).

**LQG.** On the ZOH model at nominal θ (eq. 10), v[k+1] = Ā v + B̄ w + B̄_c u, z = L₀ v + n,
with Σ_w = 2π/Δt (unit spectral intensity: the excitation's own filter is in Ā) and Σ_n the
sensors' noise variances, and the performance quantities q = P v + D u (eq. 21):

(Both through python-control with ``method="scipy"``: slycot's Riccati solvers left a
relative residual of 2e-9 on Example 1, scipy's 2e-15.)

- the LQR gain K of ``control.dlqr`` for J = Σ_k Σ_i w_i (q_i[k]/β_i)² + ρ u[k]², i.e.
  Q = Pᵀ W P, N = Pᵀ W D, R = Dᵀ W D + ρ with W = diag(w_i/β_i²);
- the steady Kalman filter of ``control.dlqe`` (prior covariance Π, predictor gain
  L = Ā M), here in its *current* form, which uses z[k] in u[k] as G_0 of eq. (12) does:
  M = Π L₀ᵀ(L₀ Π L₀ᵀ + Σ_n)⁻¹, x̂[k|k] = x̂ + M(z[k] - L₀ x̂), u[k] = -K x̂[k|k],
  x̂[k+1] = Ā x̂[k|k] + B̄_c u[k]. As x_c = x̂:
  A_c = (Ā - B̄_c K)(I - M L₀), B_c = (Ā - B̄_c K) M, C_c = -K(I - M L₀), D_c = -K M.

**H2.** ``control.h2syn`` (slycot's SB10HD, continuous time) on the continuous model with the
performance outputs W^{1/2}(P v + D u) and √ρ u, the excitation w of unit intensity and the
sensor noise as continuous white noise of intensity σ²Δt/(2π) (the variance σ² when sampled
at Δt, by the convention Σ = 2πS/Δt of eq. 10), then the controller discretised by ZOH at
Δt as the sampler holds z (:mod:`~rbrc_cosim.model.state_space`).

**Tuned LQG.** The weights (w_i, ρ) in log coordinates by Nelder–Mead, the objective
ln P(F|Θ) for the LQG each gives: the reliability-based design carried to a dynamic
controller. P(F|Θ) is here the sampling estimator of eq. (25), the mean of P(F|θ_i) over
fixed prior draws (P = 1 where the loop is unstable), not the asymptotic eq. (28): an
observer-based controller designed at nominal θ can destabilise the loop in a small region
of θ far from the design point, which eq. (28)'s expansion about its design point never
sees. Tuned by eq. (28), Example 1's LQG reached eq. (28)'s 3.5e-5 while 0.085 % of prior
draws were unstable and the sampled P(F|Θ) was 1.3e-3.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.state_space import ControllerMatrices, held, stable_or_error
from rbrc_cosim.reliability.dynamic import StateSpaceLaw

METHODS = ("lqg", "h2")


def _control():
    try:
        import control
    except ImportError:
        raise ProblemError("LQG and H2 designs need python-control: pip install "
                           "'rbrc-cosim[controls]'") from None
    return control


MAX_WEIGHT = 1e12      # relative weights; beyond, (q/β)² terms overflow or drown the rest


@dataclass(frozen=True)
class Weights:
    """w_i on (q_i/β_i)² per performance quantity, in the problem's order, and ρ on u²."""

    quantity: tuple[float, ...]
    command: float

    @classmethod
    def of(cls, problem: Problem, given: dict[str, float] | None = None,
           command: float = 0.0) -> "Weights":
        """Every quantity 1 unless ``given`` names it; refused: an unknown name, a weight
        that is negative or not finite."""
        names = [q.name for q in problem.quantities]
        given = dict(given or {})
        for k, v in given.items():
            if k not in names:
                raise ParameterError("weight", f"'{k}' is not a performance quantity "
                                     f"(quantities: {', '.join(names)})")
            if not (np.isfinite(v) and 0 <= v <= MAX_WEIGHT):
                raise ParameterError("weight", f"the weight of '{k}' must be a number from "
                                     f"0 to {MAX_WEIGHT:g}, got {v:g} (the weights are "
                                     "relative: 1e308 overflows the cost matrices)")
        if not (np.isfinite(command) and 0 <= command <= MAX_WEIGHT):
            raise ParameterError("command-weight", f"must be a number from 0 to "
                                 f"{MAX_WEIGHT:g}, got {command:g}")
        return cls(tuple(float(given.get(k, 1.0)) for k in names), float(command))


@dataclass
class DesignModel:
    """The discrete design model at one θ for a set of sensors (module docstring)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Bcd: np.ndarray
    L0: np.ndarray
    P: np.ndarray
    D: np.ndarray
    Sw: float
    Sn: np.ndarray
    thresholds: np.ndarray
    plant: object
    dt: float
    columns: tuple[int, ...] = (0,)    # the commanded actuators' columns of u


def design_model(problem: Problem, sensors, theta=None, actuators=None) -> DesignModel:
    """The model the controller is designed on: the problem's design model (the
    controller's sensors only) at ``theta`` (default nominal), its ZOH at Δt; the commands
    of ``actuators`` (default every actuator of the problem) as its inputs."""
    from rbrc_cosim.model.family import PlantFamily
    from rbrc_cosim.reliability.discrete import zoh
    sensors = tuple(sensors)
    if not sensors:
        raise ProblemError("an LQG or H2 design needs sensors: the configuration reads none")
    family = PlantFamily(problem, sensors)
    plant = family.at(family.nominal_theta() if theta is None else np.asarray(theta, float))
    d = zoh(plant, problem.dt)
    for s in sensors:
        if np.any(plant.rows[s][1] != 0):
            raise ProblemError(f"sensor '{s}' depends directly on the command; give it a "
                               "`cutoff` for an LQG design")
    L0 = np.concatenate([plant.rows[s][0] for s in sensors], 0)
    names = [q.name for q in problem.quantities]
    every = problem.actuator_names      # a problem with controllers has an actuator
    cols = tuple(every.index(a) for a in (actuators or every))
    P = np.concatenate([plant.rows[k][0] for k in names], 0)
    D = np.concatenate([plant.rows[k][1] for k in names], 0)[:, cols]
    Sn = np.array([problem.sensor(s).noise_std ** 2 for s in sensors])
    if np.any(Sn <= 0):
        quiet = [s for s, v in zip(sensors, Sn) if v <= 0]
        raise ProblemError(f"a Kalman filter needs sensor noise: {', '.join(quiet)} has "
                           "noise_std = 0 (give it the sensor's real noise)")
    return DesignModel(d.Ad, d.Bd, d.Bcd[:, cols], L0, P, D, 2 * np.pi / problem.dt, Sn,
                       np.array([q.threshold for q in problem.quantities]), plant, problem.dt,
                       cols)


def _cost(m: DesignModel, w: Weights):
    W = np.diag(np.asarray(w.quantity) / m.thresholds**2)
    Q = m.P.T @ W @ m.P
    N = m.P.T @ W @ m.D
    R = m.D.T @ W @ m.D + w.command * np.eye(m.D.shape[1])
    if not np.linalg.eigvalsh(0.5 * (R + R.T)).min() > 0:
        raise ParameterError("command-weight", "the command carries no weight (no weighted "
                             "quantity depends on it): give --command-weight > 0")
    return 0.5 * (Q + Q.T), N, R


def lqr_gain(m: DesignModel, w: Weights) -> np.ndarray:
    """K of ``control.dlqr`` (u = -K v) for the weights (module docstring)."""
    Q, N, R = _cost(m, w)
    try:
        K, _, _ = _control().dlqr(m.Ad, m.Bcd, Q, R, N, method="scipy")
    except Exception as e:      # python-control's own errors: not stabilisable, …
        raise ProblemError(f"the LQR design failed: {e}") from None
    return np.asarray(K)


def kalman(m: DesignModel):
    """(L, Π) of ``control.dlqe``: the predictor gain and the prior error covariance."""
    try:
        L, Pi, _ = _control().dlqe(m.Ad, m.Bd, m.L0, m.Sw * np.eye(m.Bd.shape[1]),
                                   np.diag(m.Sn), method="scipy")
    except Exception as e:
        raise ProblemError(f"the Kalman filter design failed: {e}") from None
    return np.asarray(L), np.asarray(Pi)


def lqg_matrices(m: DesignModel, w: Weights) -> ControllerMatrices:
    """A_c, B_c, C_c, D_c of the LQG with the current estimator (module docstring)."""
    K = lqr_gain(m, w)
    _, Pi = kalman(m)
    S = m.L0 @ Pi @ m.L0.T + np.diag(m.Sn)
    M = np.linalg.solve(S, m.L0 @ Pi).T              # Π L₀ᵀ S⁻¹ (S symmetric)
    n = m.Ad.shape[0]
    F = m.Ad - m.Bcd @ K
    I_ML = np.eye(n) - M @ m.L0
    return _matrices(F @ I_ML, F @ M, -K @ I_ML, -K @ M, "the LQG controller")


def h2_matrices(problem: Problem, m: DesignModel, w: Weights) -> ControllerMatrices:
    """The continuous H2-optimal controller of ``control.h2syn`` for the weighted
    performance outputs, discretised by ZOH at Δt (module docstring)."""
    control = _control()
    pl = m.plant
    A, B, Bc = np.real(pl.A), np.real(pl.B), np.real(pl.Bc)[:, list(m.columns)]
    n, nw, no, nu = A.shape[0], B.shape[1], m.L0.shape[0], len(m.columns)
    Wh = np.diag(np.sqrt(np.asarray(w.quantity)) / m.thresholds)
    # H2 needs the command in the performance output (D12 of full column rank): through a
    # weighted force quantity, or ρ
    C1, D12 = Wh @ m.P, Wh @ m.D
    if w.command > 0:
        C1 = np.vstack([C1, np.zeros((nu, n))])
        D12 = np.vstack([D12, np.sqrt(w.command) * np.eye(nu)])
    if np.linalg.matrix_rank(D12) < nu:
        raise ParameterError("command-weight", "the weighted quantities do not depend on "
                             "every command: an H2 design needs --command-weight > 0")
    # continuous noise of intensity S with the sampled variance σ² = 2π S / Δt
    sn = np.sqrt(m.Sn * m.dt / (2 * np.pi))
    B1 = np.hstack([B, np.zeros((n, no))])
    D21 = np.hstack([np.zeros((no, nw)), np.diag(sn)])
    Bfull = np.hstack([B1, Bc])
    Cfull = np.vstack([C1, m.L0])
    Dfull = np.block([[np.zeros((C1.shape[0], nw + no)), D12], [D21, np.zeros((no, nu))]])
    try:
        P = control.ss(A, Bfull, Cfull, Dfull)
        K = control.h2syn(P, no, nu)
    except Exception as e:
        raise ProblemError(f"the H2 design failed: {e}") from None
    # h2syn returns u = K y with K's own state: discretise it as the sampler holds z
    Ak, Bk, Ck, Dk = (np.asarray(X, float) for X in (K.A, K.B, K.C, K.D))
    return _matrices(*held(Ak, Bk, m.dt), Ck, Dk, "the H2 controller")


def _matrices(A, B, C, D, what: str) -> ControllerMatrices:
    A, B, C, D = (np.ascontiguousarray(np.real(X), dtype=float) for X in (A, B, C, D))
    try:
        stable_or_error(A, what)
    except ValueError as e:
        raise ProblemError(str(e)) from None
    for X in (A, B, C, D):
        X.setflags(write=False)
    return ControllerMatrices(A, B, C, D)


@dataclass
class ClassicalDesign:
    """An LQG or H2 controller, its P(F|Θ) by eq. (28), and (tuned) the weights' search."""

    problem: Problem
    controller: Controller
    method: str
    weights: Weights
    robust: object
    seconds: float
    tuned: bool = False
    evaluations: int = 0
    sampled: "Sampled | None" = None     # tuned: P(F|Θ) by eq. (25) over the tuning draws

    @property
    def pf(self) -> float:
        return self.robust.pf

    def to_dict(self) -> dict:
        m = self.controller.layout.matrices
        return {"problem": self.problem.name, "controller": self.controller.name,
                "method": self.method, "tuned": self.tuned,
                "sensors": list(self.controller.sensors), "order": m.order,
                "weights": dict(zip([q.name for q in self.problem.quantities],
                                    self.weights.quantity)),
                "command_weight": self.weights.command, "pf_robust": self.pf,
                "evaluations": self.evaluations, "seconds": self.seconds,
                "pf_sampled": self.sampled.pf if self.sampled else None,
                "pf_sampled_se": self.sampled.se if self.sampled else None,
                "unstable_fraction": self.sampled.unstable if self.sampled else None,
                "A": m.A.tolist(), "B": m.B.tolist(), "C": m.C.tolist(), "D": m.D.tolist()}


def classical_controller(problem: Problem, name: str, method: str, weights: Weights,
                         model: DesignModel | None = None) -> Controller:
    """The ``method`` controller on configuration ``name``'s sensors, at nominal θ."""
    sensors = tuple(problem.controller_config(name).sensors)
    acts = problem.commanded(name)
    m = model or design_model(problem, sensors, actuators=acts)
    mats = lqg_matrices(m, weights) if method == "lqg" else h2_matrices(problem, m, weights)
    law = StateSpaceLaw(sensors, mats, tuple(acts), tuple(problem.actuator_names))
    return Controller(name, law, np.zeros(0), {}, "designed", method)


def robust_pf(problem: Problem, controller: Controller):
    from rbrc_cosim.designer.optimiser import robust_model
    return robust_model(problem, controller.layout).laplace(np.zeros(0))


@dataclass(frozen=True)
class Sampled:
    """P(F|Θ) by the sampling estimator of eq. (25) over fixed prior draws."""

    pf: float
    se: float
    unstable: float        # the fraction of draws with an unstable loop

    @classmethod
    def of(cls, problem: Problem, controller: Controller, thetas,
           criterion: str = "rice") -> "Sampled":
        from rbrc_cosim.reliability.conditional import ConditionalModel
        cm = ConditionalModel(problem, controller.layout, criterion)
        evs = cm.evaluate_many(thetas, controller.gains)
        pf = np.array([e.pf if e.stable else 1.0 for e in evs])
        return cls(float(pf.mean()), float(pf.std(ddof=1) / np.sqrt(len(pf))),
                   float(np.mean([not e.stable for e in evs])))


def prior_draws(problem: Problem, n: int, seed: int) -> np.ndarray:
    from rbrc_cosim.model.priors import PriorSet
    return PriorSet(problem).sample(n, np.random.default_rng([seed, 25]))


def design_classical(problem: Problem, name: str, method: str = "lqg",
                     weights: Weights | None = None, tune: bool = False,
                     iterations: int = 60, n_draws: int = 1000, seed: int = 0,
                     progress=None) -> ClassicalDesign:
    """An LQG or H2 design on configuration ``name``'s sensors and its P(F|Θ) (eq. 28);
    with ``tune`` (LQG), the weights that minimise P(F|Θ) by the sampling estimator of
    eq. (25) over ``n_draws`` fixed prior draws (module docstring), from ``weights``, by
    Nelder–Mead in log coordinates (at most ``iterations`` iterations).

    Parameters
    ----------
    problem : Problem
    name : str
        A configuration whose ``sensors`` the controller reads.
    method : {"lqg", "h2"}
    weights : Weights, optional
        ``Weights.of(problem, {"drift_1": 2.0}, command=1e-6)``; default 1 on every
        (q_i/β_i)² and ρ = 0.
    tune : bool
        Choose the LQG weights that minimise P(F|Θ).

    Returns
    -------
    ClassicalDesign
        The state-space Controller, P(F|Θ) by eq. (28) (and by eq. 25 where tuned).

    Raises
    ------
    ProblemError
        A configuration without sensors, a sensor without noise (no Kalman filter), or
        python-control's own failure (not stabilisable), in one line.
    ParameterError
        Weights that are negative or not finite, or no weight on any command.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> d = r.design_classical(r.load_problem("four-storey"), "C2", "lqg")   # doctest: +SKIP
    """
    if method not in METHODS:
        raise ParameterError("method", f"unknown method '{method}'; allowed: "
                             f"{', '.join(METHODS)}")
    if tune and method != "lqg":
        raise ParameterError("tune", "only the LQG weights are tuned")
    if not problem.uncertain:
        raise ProblemError("the problem has no uncertain parameters: P(F|Θ) needs at least "
                           "one parameter with a `prior`")
    t0 = time.perf_counter()
    weights = weights or Weights.of(problem)
    sensors = tuple(problem.controller_config(name).sensors)
    m = design_model(problem, sensors, actuators=problem.commanded(name))
    ctl = classical_controller(problem, name, method, weights, m)
    if progress:
        progress(1)
    if not tune:
        return ClassicalDesign(problem, ctl, method, weights, robust_pf(problem, ctl),
                               time.perf_counter() - t0, evaluations=1)
    thetas = prior_draws(problem, n_draws, seed)
    free = [i for i, v in enumerate(weights.quantity) if v > 0]
    use_rho = weights.command > 0
    x0 = np.log(np.array([weights.quantity[i] for i in free]
                         + ([weights.command] if use_rho else [])))
    first = Sampled.of(problem, ctl, thetas)
    best = {"pf": first.pf, "w": weights, "ctl": ctl, "sampled": first}
    count = [1]

    def at(x) -> Weights:
        q = list(weights.quantity)
        for j, i in enumerate(free):
            q[i] = float(np.exp(np.clip(x[j], -30, 30)))
        return Weights(tuple(q), float(np.exp(np.clip(x[-1], -30, 30))) if use_rho
                       else weights.command)

    def objective(x) -> float:
        w = at(x)
        count[0] += 1
        if progress:
            progress(1)
        try:
            c = classical_controller(problem, name, "lqg", w, m)
        except (ProblemError, ParameterError):
            return 50.0
        r = Sampled.of(problem, c, thetas)
        if r.pf < best["pf"]:
            best.update(pf=r.pf, w=w, ctl=c, sampled=r)
        return float(np.log(max(r.pf, 1e-300)))

    minimize(objective, x0, method="Nelder-Mead",
             options={"maxiter": iterations, "xatol": 1e-2, "fatol": 1e-3,
                      "initial_simplex": x0 + np.vstack([np.zeros(len(x0)),
                                                         np.eye(len(x0)) * np.log(10.0)])})
    out = ClassicalDesign(problem, best["ctl"], method, best["w"],
                          robust_pf(problem, best["ctl"]), time.perf_counter() - t0,
                          tuned=True, evaluations=count[0])
    out.sampled = best["sampled"]
    return out
