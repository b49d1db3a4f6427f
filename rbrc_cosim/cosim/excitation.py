"""Ground-acceleration samples for the co-simulation, in the designer's conventions.

- ``white``: the design excitation, piecewise constant over Δt with variance 2πS₀/Δt
  (eq. 10 with Σ_w = (2π/Δt)S₀).
- ``kanai-tajimi``: the filter of eq. (30) driven by that white noise, discretised exactly
  (ZOH), ω_g, ζ_g and S₀ from the problem (eq. 31 where asked).
- ``elcentro``, ``hachinohe``: the recorded NS components shipped with the package (or a
  user's CSV), with amplitude and time scaling, held over each Δt at their mean over it
  (:func:`resample`).
- :func:`enveloped_kanai_tajimi`: an artificial earthquake for fragility studies, a
  Kanai–Tajimi sample under the Shinozuka–Sato envelope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.io.text import read_text
from rbrc_cosim.model.parameters import ParameterValues
from rbrc_cosim.model.plant import excitation_filter
from rbrc_cosim.model.problem import MAX_STEPS, KanaiTajimi, Problem, WhiteNoise
from rbrc_cosim.model.units import G
from rbrc_cosim.reliability.discrete import hold

EXCITATIONS = ("white", "kanai-tajimi", "elcentro", "hachinohe")
RECORDS = {"elcentro": "elcentro_1940_ns.csv", "hachinohe": "hachinohe_1968_ns.csv"}


@dataclass
class GroundMotion:
    name: str
    dt: float
    values: np.ndarray      # m/s², one value per control step, held over Δt
    provenance: str = ""
    resampling: str = ""    # how a record was brought to Δt
    others: np.ndarray | None = None   # (steps, directions − 1): the further shaking
    note: str = ""                     # directions' samples; how they were made

    @property
    def all_directions(self) -> np.ndarray:
        """(steps, directions): the first direction's values, then the others'."""
        return (self.values[:, None] if self.others is None
                else np.column_stack([self.values, self.others]))


def read_record(name: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(time, acceleration m/s², provenance lines) of a shipped record."""
    text = resources.files("rbrc_cosim.data").joinpath(RECORDS[name]).read_text()
    return parse_record(text, RECORDS[name])


def parse_record(text: str, label: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(time, acceleration m/s², provenance) of a CSV record: ``#`` lines are provenance,
    then an optional header (``time_s,acceleration_g`` gives g, anything else m/s²) and
    rows of two numbers."""
    lines = text.splitlines()
    prov = "\n".join(line[1:].strip() for line in lines if line.startswith("#"))
    numbered = [(i + 1, line) for i, line in enumerate(lines)
                if line.strip() and not line.startswith("#")]
    if not numbered:
        raise ProblemError(f"ground motion '{label}': no samples (need rows of time, "
                           "acceleration)")
    header = None
    if not _numeric(numbered[0][1]):
        header, numbered = numbered[0][1], numbered[1:]
    rows = []
    for n, line in numbered:
        cells = line.split(",")
        if len(cells) != 2:
            raise ProblemError(f"ground motion '{label}', line {n}: need two columns time, "
                               f"acceleration, got {len(cells)}")
        try:
            rows.append([float(x) for x in cells])
        except ValueError:
            raise ProblemError(f"ground motion '{label}', line {n}: not two numbers: "
                               f"{line.strip()[:60]!r}") from None
    if len(rows) < 2:
        raise ProblemError(f"ground motion '{label}': need at least two samples, got "
                           f"{len(rows)}")
    data = np.array(rows)
    t, a = data[:, 0], data[:, 1]
    bad = ~np.isfinite(data).all(1)
    if bad.any():
        raise ProblemError(f"ground motion '{label}': {bad.sum()} non-finite sample(s), first "
                           f"at line {numbered[int(np.argmax(bad))][0]}")
    if np.any(np.diff(t) <= 0):
        first = int(np.argmax(np.diff(t) <= 0)) + 1
        raise ProblemError(f"ground motion '{label}', line {numbered[first][0]}: times must "
                           "increase")
    if header is not None and header.split(",")[-1].strip().split("_")[-1] == "g":
        a = a * G
    return t, a, prov


def _numeric(line: str) -> bool:
    try:
        [float(x) for x in line.split(",")]
    except ValueError:
        return False
    return True


def resample(t: np.ndarray, a: np.ndarray, dt: float, n: int, time_scale: float = 1.0):
    """The value held over each control step [kΔt, (k+1)Δt), k < n: the mean over that step
    of the record's linear interpolant (zero before its first and after its last sample),
    the record's time axis multiplied by ``time_scale`` (a scale model's records are
    compressed in time).

    Held values equal to the step's mean give each step the record's own velocity
    increment, with no lag: point samples at kΔt, held, lag the record by Δt/2 (6 %
    pointwise at Example 1's roof), and where the record's step does not divide Δt they
    alias (the samples between are skipped). The mean is exact for the interpolant: the
    difference of its integral F at the step's ends, F piecewise quadratic between the
    record's samples.
    """
    ts = np.asarray(t, dtype=float) * time_scale
    a = np.asarray(a, dtype=float)
    h = np.diff(ts)
    knots = np.concatenate([[0.0], np.cumsum(0.5 * h * (a[1:] + a[:-1]))])  # F at ts

    def integral(x):
        i = np.clip(np.searchsorted(ts, x, side="right") - 1, 0, len(ts) - 2)
        s = np.clip(x, ts[0], ts[-1]) - ts[i]
        slope = (a[i + 1] - a[i]) / h[i]
        return knots[i] + a[i] * s + 0.5 * slope * s**2

    edges = integral(np.arange(n + 1) * dt)
    return np.diff(edges) / dt


def resampling_note(t: np.ndarray, dt: float, time_scale: float) -> str:
    """What :func:`resample` did, for the run record."""
    step = float(np.median(np.diff(t))) * time_scale
    return (f"record step {step:.6g} s (time scale {time_scale:g}) to Δt = {dt:g} s: the "
            "value held over each Δt is the mean over it of the record's linear interpolant")


def ground_motion(problem: Problem, values: ParameterValues, kind: str, n_steps: int | None,
                  rng: np.random.Generator, amplitude: float = 1.0,
                  time_scale: float = 1.0) -> GroundMotion:
    """A sample of the excitation ``kind`` for ``n_steps`` control steps of Δt."""
    if kind.endswith(".csv") and Path(kind).exists() and not Path(kind).is_dir():
        from rbrc_cosim.io.text import regular_input
        try:
            regular_input(kind, "a ground-motion CSV")
        except ProblemError as e:
            raise ParameterError("excitation", str(e)) from None
    is_file = kind.endswith(".csv") and Path(kind).is_file()
    if kind not in EXCITATIONS and not is_file:
        raise ParameterError("excitation", f"unknown excitation '{kind}'; allowed: "
                             f"{', '.join(EXCITATIONS)}, or a CSV file of time_s,acceleration "
                             "(m/s²)")
    if not math.isfinite(amplitude):
        raise ParameterError("amplitude", f"the amplitude must be finite, got {amplitude}")
    if not (math.isfinite(time_scale) and time_scale > 0):
        raise ParameterError("time_scale", f"the time scale must be finite and > 0, got "
                             f"{time_scale}")
    dt = problem.dt
    if kind in RECORDS or is_file:
        t, a, prov = read_record(kind) if not is_file else parse_record(
            read_text(kind, "a ground-motion CSV"), Path(kind).name)
        n = n_steps if n_steps is not None else int(round(t[-1] * time_scale / dt)) + 1
        if n > MAX_STEPS:
            raise ParameterError("time_scale", f"the record would last {n:.3g} steps of Δt "
                                 f"at this time scale; at most {MAX_STEPS:.0e} are supported")
        still = problem.directions[1:]
        return GroundMotion(kind, dt, amplitude * resample(t, a, dt, n, time_scale), prov,
                            resampling_note(t, dt, time_scale),
                            np.zeros((n, len(still))) if still else None,
                            f"the record shakes direction {problem.directions[0]} only; "
                            f"{', '.join(still)} stay still" if still else "")
    n = n_steps if n_steps is not None else int(round(problem.duration / dt))
    directions = problem.directions
    first = amplitude * shaped(problem, values, kind, rng.standard_normal(n), directions[0])
    others = None
    if len(directions) > 1:      # each further direction: its own, independent sample
        others = np.column_stack([amplitude * shaped(problem, values, kind,
                                                     rng.standard_normal(n), d)
                                  for d in directions[1:]])
    return GroundMotion(kind, dt, first, others=others)


def shaped(problem: Problem, values: ParameterValues, kind: str, e: np.ndarray,
           direction: str | None = None) -> np.ndarray:
    """The stochastic excitation ``kind`` (white or kanai-tajimi) driven by the standard
    normal sequence e (one value per Δt): w = e·√(2π/Δt) is white noise of unit spectral
    intensity, held over each Δt, through the excitation filter of the problem (of its
    shaking ``direction``, if given)."""
    dt = problem.dt
    w = np.asarray(e, dtype=float) * math.sqrt(2 * math.pi / dt)
    ex = problem.excitation_for(direction) if direction is not None else problem.excitation
    if kind == "white":
        _, _, _, Dwf = excitation_filter(_as_white(problem, ex), values, ex)
        return float(Dwf[0, 0]) * w
    Awf, Bwf, Cwf, _ = excitation_filter(_as_kanai_tajimi(problem, ex), values, ex)
    Ad, (Bd,) = hold(Awf, (Bwf,), dt)
    Bd = Bd[:, 0]
    x = np.zeros(Awf.shape[0])
    out = np.empty(len(w))
    for k in range(len(w)):
        out[k] = Cwf[0] @ x
        x = Ad @ x + Bd * w[k]
    return out


def _as_white(problem: Problem, ex=None) -> Problem:
    if isinstance(problem.excitation if ex is None else ex, WhiteNoise):
        return problem
    raise ParameterError("excitation", "the white excitation needs a white-noise excitation "
                         "model in the problem ([excitation] kind = \"white-noise\")")


def _as_kanai_tajimi(problem: Problem, ex=None) -> Problem:
    if isinstance(problem.excitation if ex is None else ex, KanaiTajimi):
        return problem
    raise ParameterError("excitation", "the kanai-tajimi excitation needs a Kanai–Tajimi "
                         "excitation model in the problem ([excitation] kind = "
                         "\"kanai-tajimi\")")


# An artificial earthquake (fragility --stochastic). ASSUMED values, stated: the usual
# firm-soil Kanai–Tajimi filter (ω_g = 15.6 rad/s, ζ_g = 0.6, Kanai 1957 / Tajimi 1960 as
# quoted in Clough & Penzien) unless the problem's own excitation is Kanai–Tajimi, and a
# Shinozuka–Sato envelope e(t) ∝ exp(−b₁t) − exp(−b₂t) with b₁ = 0.25 s⁻¹, b₂ = 0.5 s⁻¹
# (peak at 2.8 s; down to 10 % of it at 14.5 s). The sample's scale does not matter: a
# fragility study scales every motion to its PGA.
KT_FIRM_SOIL = (15.6, 0.6)
ENVELOPE_RATES = (0.25, 0.5)


def shinozuka_sato(t: np.ndarray, b1: float = ENVELOPE_RATES[0],
                   b2: float = ENVELOPE_RATES[1]) -> np.ndarray:
    """The envelope exp(−b₁t) − exp(−b₂t), scaled to a peak of 1."""
    e = np.exp(-b1 * t) - np.exp(-b2 * t)
    t_peak = math.log(b2 / b1) / (b2 - b1)
    return e / (math.exp(-b1 * t_peak) - math.exp(-b2 * t_peak))


def enveloped_kanai_tajimi(problem: Problem, values: ParameterValues, n_steps: int,
                           rng: np.random.Generator, name: str = "stochastic") -> GroundMotion:
    """A Kanai–Tajimi sample (the problem's filter if its excitation is Kanai–Tajimi, the
    firm-soil one otherwise) times the Shinozuka–Sato envelope, held over each Δt."""
    if isinstance(problem.excitation, KanaiTajimi):
        kt = problem
        how = "the problem's Kanai–Tajimi filter"
    else:
        wg, zg = KT_FIRM_SOIL
        kt = problem.model_copy(update={"excitation": KanaiTajimi(
            kind="kanai-tajimi", S0=1.0, omega_g=wg, zeta_g=zg)})
        how = f"the firm-soil Kanai–Tajimi filter (ω_g = {wg} rad/s, ζ_g = {zg}; ASSUMED)"
    a = shaped(kt, values, "kanai-tajimi", rng.standard_normal(n_steps))
    t = np.arange(n_steps) * problem.dt
    b1, b2 = ENVELOPE_RATES
    return GroundMotion(name, problem.dt, a * shinozuka_sato(t),
                        f"artificial: {how} under the Shinozuka–Sato envelope "
                        f"exp(-{b1}t) - exp(-{b2}t) (ASSUMED rates)")
