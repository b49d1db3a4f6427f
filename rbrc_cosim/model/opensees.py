"""``rbrc import opensees``: an engineer's openseespy model as a linear structure
(:mod:`rbrc_cosim.model.linear`).

The user's script runs in a process of its own (:mod:`rbrc_cosim.model.opensees_child`),
with a timeout: OpenSees assembles M and K, and the K_j of the element groups that the
user maps to parameter names (``--group k_1=1-3``: elements 1 to 3 are substructure k_1).
The importer writes the matrices (``PREFIX-HASH.npz``, named by their content so that
the pair is replaced as one: :func:`publish`) and a commented problem file
(``PREFIX.toml``) whose priors, thresholds and excitation are the user's to fill in, then
reads the problem back as the package will and prints its frequencies beside OpenSees'
own ``eigen``.

openseespy is an optional extra (``pip install 'rbrc-cosim[opensees]'``); its licence
allows research, education and internal use, and it is never redistributed here.
"""

from __future__ import annotations

import glob
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rbrc_cosim.errors import ParameterError, ProblemError

PREFIX = "rbrc-import: "
HANDLERS = ("transformation", "penalty", "plain", "lagrange")
SIGMAS = 4.0     # the written thresholds, in σ of the uncontrolled (passive AMD) response


@dataclass
class Imported:
    npz: Path
    toml: Path
    dofs: int
    kept: int
    groups: list[str]
    ours_hz: list[float]
    opensees_hz: list[float]
    amd: str

    @property
    def worst(self) -> float:
        return max((abs(a - b) / b for a, b in zip(self.ours_hz, self.opensees_hz)),
                   default=0.0)

    def to_dict(self) -> dict:
        return {"matrices": str(self.npz), "problem": str(self.toml), "dofs": self.dofs,
                "dofs_with_mass": self.kept, "groups": self.groups, "amd": self.amd,
                "frequencies_hz": self.ours_hz, "opensees_frequencies_hz": self.opensees_hz,
                "largest_relative_difference": self.worst}


def parse_tags(text: str, where: str) -> list[int]:
    """``"1-3,7"`` → [1, 2, 3, 7]."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, part)
                lo, hi = int(a), int(b)
                if hi < lo or hi - lo > 1_000_000:
                    raise ValueError
                out += list(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ParameterError("group", f"{where}: element tags are numbers and ranges "
                                 f"like 1-3,7; got '{part}'") from None
    return out


def run_script(script: Path, groups: dict[str, list[int]], modes: int, timeout: float,
               folder: Path, constraints: str = "transformation") -> dict:
    """The arrays of the child (see :mod:`~rbrc_cosim.model.opensees_child`), run with
    ``folder`` as its working folder. Its stderr goes to a file there, not a pipe, so that a
    process the script forked and left running cannot hold the import open; the whole
    process group is killed once the child has ended."""
    request = folder / "request.json"
    request.write_text(json.dumps({"groups": groups, "modes": modes,
                                   "constraints": constraints}))
    target = folder / "model.npz"
    cmd = [sys.executable, "-m", "rbrc_cosim.model.opensees_child", str(script.resolve()),
           str(target), str(request)]
    log = folder / "stderr.txt"
    with open(log, "w") as err_file:
        p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=err_file, start_new_session=True, cwd=folder)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(p)
            raise ProblemError(f"the OpenSees script '{script}' did not finish in "
                               f"{timeout:g} s (see --timeout)") from None
        except BaseException:
            _kill_group(p)
            raise
        _kill_group(p)
    err = log.read_text(errors="replace")
    ours = [line[len(PREFIX):] for line in err.splitlines() if line.startswith(PREFIX)]
    if p.returncode != 0 or not target.exists():
        why = ours[-1] if ours else (f"its process ended with code {p.returncode}"
                                     if p.returncode >= 0 else
                                     f"its process was killed by signal {-p.returncode}")
        raise ProblemError(f"OpenSees script '{script}': {why}")
    from rbrc_cosim.io.matrices import load_npz
    try:
        return load_npz(target, "the OpenSees import's matrices")
    except ValueError as e:
        raise ProblemError(str(e)) from None


def _kill_group(p: subprocess.Popen) -> None:
    """The child's process group killed (what the script left running dies with it)."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()


def _rayleigh(omega: list[float], zeta: float = 0.05) -> tuple[float, float]:
    """a₀, a₁ giving ζ at the first and third modes (the second with two)."""
    wi, wj = omega[0], omega[min(2, len(omega) - 1)]
    if wj <= wi * (1 + 1e-9):
        return 2 * zeta * wi, 0.0
    return 2 * zeta * wi * wj / (wi + wj), 2 * zeta / (wi + wj)


def _default_drifts(dofs, heights, kept, ground) -> list[tuple[str, str | None]]:
    """Interstorey drifts up the first line of nodes: at each height with mass, the lowest
    tagged node's DOF in the shaking direction, relative to the one below (the first to
    the ground)."""
    levels: dict[float, str] = {}
    for i in kept:
        lab = dofs[i]
        if lab.rsplit(".", 1)[-1] != ground:
            continue
        h = round(float(heights[i]), 9)
        node = int(lab.split(".")[0])
        if h not in levels or node < int(levels[h].split(".")[0]):
            levels[h] = lab
    order = [levels[h] for h in sorted(levels)]
    return [(top, order[k - 1] if k else None) for k, top in enumerate(order)]


def parse_actuator(text: str) -> tuple[str, dict[str, float]]:
    """``NAME=LABEL[*COEF]+LABEL[*COEF]…`` (a brace between floors 2 and 1:
    ``b=2.ux+1.ux*-1``) as (name, location)."""
    name, sep, terms = text.partition("=")
    name = name.strip()
    if not sep or not name.isidentifier() or not terms.strip():
        raise ParameterError("actuator", f"write an actuator as NAME=LABEL[*COEF]+… "
                             f"(b=2.ux+1.ux*-1), got '{text}'")
    loc: dict[str, float] = {}
    for term in terms.split("+"):
        label, _, coef = term.strip().partition("*")
        try:
            c = float(coef) if coef else 1.0
        except ValueError:
            c = float("nan")
        if not label or not math.isfinite(c) or c == 0 or label in loc:
            raise ParameterError("actuator", f"'{term}' in '{text}': a DOF label once, with "
                                 "a finite nonzero coefficient after *")
        loc[label.strip()] = c
    return name, loc


def problem_toml(name: str, script: Path, npz_name: str, groups: list[str], amd: str,
                 omega1: float, rayleigh: tuple[float, float], sensors: list[str],
                 drifts: list[tuple[str, str | None]], ground: str | list[str],
                 actuators: list[tuple[str, dict[str, float]]] = (),
                 sigma: dict[str, float] | None = None) -> str:
    """The problem file's text. ``sigma``: each quantity's σ with the passive AMD at the
    nominal θ under the placeholder excitation, where the thresholds are put at
    ``SIGMAS`` times it (else at placeholders, for the first reading)."""
    from rbrc_cosim.model.plant import optimal_passive_amd
    mu = 0.01
    ks, cs = optimal_passive_amd(omega1, mu)
    terms = ['{ matrix = "K_0" }'] + [f'{{ matrix = "K_{g}", scale = "{g}" }}' for g in groups]
    lines = [
        f"# written by `rbrc import opensees {script.name}`: the model's M and K as OpenSees",
        "# assembled them (matrices in " + npz_name + "). Every value marked ASSUMED is a",
        "# placeholder: set it to your problem's before you design.",
        f'title = "{name} (imported from OpenSees)"',
        "dt = 0.01        # ASSUMED: the controller's sampling interval (s)",
        "duration = 20.0  # ASSUMED: T, the duration of the failure event (s)",
        "",
        "[structure]",
        'kind = "linear"',
        f'file = "{npz_name}"',
        "# K = K_0 (the elements in no group) + Σ scale · K_group",
        "stiffness = [" + ", ".join(terms) + "]",
        "# ASSUMED: Rayleigh damping, 5 % at the first and third modes",
        f'damping = {{ kind = "rayleigh", mass = {rayleigh[0]:.6g}, stiffness = '
        f'{rayleigh[1]:.6g} }}',
        (f'ground = "{ground}"   # the shaking direction: r = 1 on every DOF labelled *.{ground}'
         if isinstance(ground, str) else "ground = [" + ", ".join(f'"{g}"' for g in ground)
         + "]   # the shaking directions, each with its own excitation"),
        "",
        "[amd]",
        f'dof = "{amd}"',
        f"mass_ratio = {mu}            # ASSUMED: μ = M_s / rᵀMr",
        f"stiffness_per_mass = {ks:.6g}   # eq. (29)'s optimum for μ at the first mode",
        f"damping_per_mass = {cs:.6g}",
        "",
        "[actuator]",
        'kind = "ideal"',
        "force_per_command = 1000.0   # ASSUMED: N per unit command",
        "",
        "[excitation]",
        'kind = "white-noise"',
        "S0 = 0.01                    # ASSUMED: m^2 s^-3",
    ]
    for g in ([] if isinstance(ground, str) else ground[1:]):
        lines += ["", f"[excitations.{g}]   # ASSUMED: independent of the first direction's",
                  'kind = "white-noise"', "S0 = 0.01                    # ASSUMED: m^2 s^-3"]
    for a, loc in actuators:
        where = ", ".join(f'"{k}" = {v!r}' for k, v in loc.items())
        lines += ["", "[[actuators]]   # a force f = κ u on its location's DOFs",
                  f'name = "{a}"', f"location = {{ {where} }}",
                  "force_per_command = 1000.0   # ASSUMED: κ, N per unit command"]
    for g in groups:
        lines += ["", f"[parameters.{g}]   # the scale of group {g}'s stiffness",
                  "nominal = 1.0", "actual = 1.0",
                  'prior = { kind = "truncated-normal", cov = 0.10, lower = 0.0 }   # ASSUMED']
    for s in sensors:
        lines += ["", "[[sensors]]", f'name = "{_name(s)}"', 'kind = "displacement"',
                  f'dof = "{s}"', "noise_std = 1.0e-4          # ASSUMED (m)"]
    def threshold(name: str, guess: str, unit: str) -> str:
        s = (sigma or {}).get(name, 0.0)
        if not s > 0:
            return f"threshold = {guess}            # ASSUMED ({unit})"
        return (f"threshold = {SIGMAS * s:.4g}   # ASSUMED: {SIGMAS:g} × its σ with the "
                f"passive AMD at the nominal θ under the excitation above ({s:.4g} {unit})")

    for k, (top, below) in enumerate(drifts, start=1):
        lines += ["", "[[quantities]]", f'name = "drift_{k}"', 'kind = "drift"',
                  f'dof = "{top}"'] + ([f'below = "{below}"'] if below else []) + [
                  threshold(f"drift_{k}", "0.02", "m")]
    for a, _ in actuators:
        lines += ["", "[[quantities]]", f'name = "force_{a}"', 'kind = "actuator-force"',
                  f'actuator = "{a}"', "threshold = 1.0e6            # ASSUMED (N)"]
    lines += ["", "[[quantities]]", 'name = "stroke"', 'kind = "stroke"',
              threshold("stroke", "1.0", "m"), "",
              "[controllers.passive]", "sensors = []", "lags = []"]
    if sensors:
        lines += ["", "[controllers.C1]",
                  "sensors = [" + ", ".join(f'"{_name(s)}"' for s in sensors) + "]",
                  "lags = [0]"]
    return "\n".join(lines) + "\n"


def _not_tied(labels: list[str], ties: dict[str, str]) -> None:
    """A ProblemError for a label that names a node direction a constraint ties to other
    DOFs (a slaved column node's ux under a rigid diaphragm), saying what it is tied to."""
    for lab in labels:
        if lab in ties:
            how = ("fixed" if ties[lab] == "fixed" else f"a constraint makes it "
                   f"{ties[lab]}")
            raise ProblemError(f"'{lab}' is not a DOF of its own: {how}; name the DOFs it "
                               "moves with (an --actuator can combine them)")


def _digest(arrays: dict) -> str:
    """12 hex digits of the arrays' names, kinds, shapes and values (not of the .npz file,
    whose zip entries carry the time they were written)."""
    import hashlib
    import numpy as np
    h = hashlib.sha256()
    for name in sorted(arrays):
        x = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{x.dtype.str}:{x.shape};".encode())
        h.update(x.tobytes())
    return h.hexdigest()[:12]


def publish(npz: Path, npz_target: Path, toml: Path, toml_target: Path) -> None:
    """The pair put in place so that a kill at any moment leaves the old pair or the new
    one: the matrices are named by their content (PREFIX-HASH.npz), written first, then
    the problem file that names them replaces the old one in one rename; only then are
    earlier matrices of this prefix removed, those the new problem file does not name
    (a kill before that leaves them, unreferenced, and the next import removes them)."""
    import re
    from rbrc_cosim.io.atomic import atomic_path
    for src, target in ((npz, npz_target), (toml, toml_target)):
        with atomic_path(target) as final:
            shutil.copyfile(src, final)
    own = re.compile(re.escape(toml_target.stem) + r"-[0-9a-f]{12}\.npz")
    for old in toml_target.parent.glob(f"{glob.escape(toml_target.stem)}-*.npz"):
        if own.fullmatch(old.name) and old.name != npz_target.name:
            old.unlink(missing_ok=True)


def _staged(path: Path, text: str):
    from rbrc_cosim.model.loading import load_problem
    path.write_text(text)
    try:
        return load_problem(path, quiet=True)
    except ProblemError as e:
        raise ProblemError(f"the imported problem does not load (check --amd, --sensor, "
                           f"--drift, --ground, --actuator): {e}") from None


def _name(label: str) -> str:
    return "x_" + label.replace(".", "_")


def import_opensees(script: str | Path, out: str | Path, groups: dict[str, str], *,
                    amd: str | None = None, sensors: tuple[str, ...] = (),
                    drifts: tuple[str, ...] = (), ground: str | list[str] = "ux",
                    modes: int = 6, timeout: float = 60.0,
                    actuators: tuple[str, ...] = (),
                    constraints: str = "transformation", sigma_of=None) -> Imported:
    """Run the script, write OUT-HASH.npz and OUT.toml, read them back and compare the
    frequencies (see the module's documentation).

    Parameters
    ----------
    script : path
        An openseespy script that builds the model (run in a process of its own).
    out : path
        The prefix of the files written: OUT-HASH.npz (the matrices, HASH their content's)
        and OUT.toml (the problem).
    groups : dict of str to str
        Parameter name to element tags ("1-3,7") whose stiffness it scales.
    amd : str, optional
        The DOF label the AMD acts on (default: the top floor's, in the first direction).
    sensors : tuple of str
        DOF labels of displacement sensors.
    drifts : tuple of str
        Drift quantities, "TOP" or "TOP:BELOW" DOF labels (default: up the first line).
    ground : str or list of str
        The shaking direction(s), the end of a DOF label ("ux", or ["ux", "uy"]).
    modes : int
        Frequencies to compare with OpenSees' ``eigen``.
    timeout : float
        Seconds the script may take.
    actuators : tuple of str
        Active braces, "NAME=LABEL[*COEF]+…" (a brace between floors 2 and 1:
        "b=2.ux+1.ux*-1").
    sigma_of : callable, optional
        ``sigma_of(problem)``: each quantity's σ uncontrolled, by name; the thresholds are
        then written at ``SIGMAS`` times it (the verb ``rbrc_cosim.import_opensees`` passes
        the σ with the passive AMD at the nominal θ, eq. 20; this layer cannot compute it).
    constraints : {"transformation", "penalty", "plain", "lagrange"}
        OpenSees' constraint handler that assembles M and K. The DOF labels are OpenSees'
        own under each (see :mod:`~rbrc_cosim.model.opensees_child`).

    Returns
    -------
    Imported
        The files written, the DOF counts, and our frequencies beside OpenSees'.

    Raises
    ------
    ProblemError
        A script that fails, hangs, calls sys.exit or defines no mass; a group that adds no
        stiffness; a label that names no DOF (no file is then written).
    ParameterError
        A bad group, actuator or direction.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> imp = r.import_opensees("frame.py", "frame", {"k_1": "1-3"})   # doctest: +SKIP
    >>> p = r.load_problem(imp.toml)                                    # doctest: +SKIP
    """
    import numpy as np
    from rbrc_cosim.model.linear import linear_mck
    script = Path(script)
    if script.exists() and not script.is_dir():
        from rbrc_cosim.io.text import regular_input
        try:
            regular_input(script, "an OpenSees script")
        except ProblemError as e:
            raise ParameterError("script", str(e)) from None
    if not script.is_file():
        raise ParameterError("script", f"no OpenSees script '{script}'")
    out = Path(out)
    if not out.name or out.name in (".", ".."):
        raise ParameterError("out", f"a file prefix (frame: frame.toml and its matrices), "
                             f"got '{out}'")
    toml_path = out.with_name(out.name + ".toml")
    for name in groups:
        if not name.isidentifier():
            raise ParameterError("group", f"a group's name is a parameter name (letters, "
                                 f"digits, _), got '{name}'")
    tags = {g: parse_tags(t, f"--group {g}") for g, t in groups.items()}
    if constraints not in HANDLERS:
        raise ParameterError("constraints", f"one of {', '.join(HANDLERS)}, got "
                             f"'{constraints}'")
    with tempfile.TemporaryDirectory(prefix="rbrc-opensees-") as tmp:
        arrays = run_script(script, tags, modes, timeout, Path(tmp), constraints)
    dofs = [str(x) for x in arrays["dofs"]]
    ties = dict(zip((str(x) for x in arrays.pop("tied", [])),
                    (str(x) for x in arrays.pop("tied_to", []))))
    for g in groups:
        if not np.any(arrays[f"K_{g}"]):
            raise ProblemError(f"group '{g}' adds no stiffness (its elements: {groups[g]})")
    kept = [i for i in range(len(dofs)) if np.any(arrays["M"][i])]
    directions = [ground] if isinstance(ground, str) else list(ground)
    braces = [parse_actuator(a) for a in actuators]
    up = _default_drifts(dofs, arrays["heights"], kept, directions[0])
    if amd is None:
        if not up:
            raise ProblemError(f"no DOF with mass in the shaking direction '{ground}' "
                               "(see --ground)")
        amd = up[-1][0]
    drift_pairs = [(d.split(":", 1)[0], d.split(":", 1)[1] or None) if ":" in d else (d, None)
                   for d in drifts] or up
    _not_tied([amd, *sensors, *(x for pair in drift_pairs for x in pair if x),
               *(lab for _, loc in braces for lab in loc)], ties)
    omega_os = np.sqrt(np.maximum(arrays["omega2"], 0.0))
    def text(sigma=None) -> str:
        return problem_toml(out.name, script, npz_path.name, list(groups), amd,
                            float(omega_os[0]), _rayleigh(list(omega_os)), list(sensors),
                            drift_pairs, ground if len(directions) > 1 else directions[0],
                            braces, sigma)

    # the problem is read back from a folder of its own before either file is put in
    # place: a label that names no DOF leaves nothing behind. It is read twice: with
    # placeholder thresholds, then with thresholds at SIGMAS × its uncontrolled σ
    with tempfile.TemporaryDirectory(prefix="rbrc-opensees-") as tmp:
        staged = Path(tmp)
        npz_path = out.with_name(f"{out.name}-{_digest(arrays)}.npz")
        np.savez(staged / npz_path.name, **arrays)
        problem = _staged(staged / toml_path.name, text())
        if sigma_of is not None:
            problem = _staged(staged / toml_path.name, text(sigma_of(problem)))
        publish(staged / npz_path.name, npz_path, staged / toml_path.name, toml_path)
    M, _, K, _ = linear_mck(problem.structure, lambda v: 1.0 if isinstance(v, str) else v)
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    ours = [math.sqrt(max(x, 0.0)) / (2 * math.pi) for x in lam[:len(omega_os)]]
    return Imported(npz_path, toml_path, len(dofs), len(kept), list(groups), ours,
                    [float(w) / (2 * math.pi) for w in omega_os], amd)
