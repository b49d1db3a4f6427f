"""Plane moment frames for the tests, assembled here from the textbook element matrices
(Euler–Bernoulli beam-columns, 3 DOFs per node): an engineer's finite-element model that
the package did not write, with massless rotations and vertical DOFs for it to condense.

Storey j's columns are the substructure K_j (scaled by parameter k_j), the beams the fixed
K_0; masses are lumped on each floor node's ux."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

E = 2.0e11            # Pa
COLUMN = (0.02, 2.0e-4)   # A (m²), I (m⁴)
BEAM = (0.02, 3.0e-4)
HEIGHT, BAY = 3.0, 6.0
NODE_MASS = 2.0e4     # kg on each floor node's ux


@dataclass
class Frame:
    storeys: int
    bays: int
    labels: list[str]
    nodes: dict            # tag -> (x, y)
    elements: list         # (tag, i, j, A, I, group): group j ≥ 1 a storey's columns, 0 beams
    M: np.ndarray
    K: dict                # "K_0" (beams), "K_1".. (columns of each storey, or group)
    groups: int = 0        # the substructures K_1..K_groups

    def node_tag(self, floor: int, line: int) -> int:
        return 100 * floor + line + 1

    def save(self, path: Path) -> None:
        np.savez(path, M=self.M, dofs=np.array(self.labels), **self.K)


def element_stiffness(xi, yi, xj, yj, A, I):
    """The 6×6 global stiffness of a 2D elastic beam-column."""
    L = np.hypot(xj - xi, yj - yi)
    c, s = (xj - xi) / L, (yj - yi) / L
    a, b, d, e = E * A / L, 12 * E * I / L**3, 6 * E * I / L**2, E * I / L
    k = np.array([[a, 0, 0, -a, 0, 0],
                  [0, b, d, 0, -b, d],
                  [0, d, 4 * e, 0, -d, 2 * e],
                  [-a, 0, 0, a, 0, 0],
                  [0, -b, -d, 0, b, -d],
                  [0, d, 2 * e, 0, -d, 4 * e]])
    R = np.zeros((6, 6))
    for o in (0, 3):
        R[o:o + 3, o:o + 3] = [[c, s, 0], [-s, c, 0], [0, 0, 1]]
    return R.T @ k @ R


def frame(storeys: int = 4, bays: int = 2, node_mass: float = NODE_MASS,
          groups: int | None = None) -> Frame:
    """``groups``: the storeys' columns in that many substructures of consecutive storeys
    (K_1 the lowest), instead of one per storey."""
    nodes = {}
    for f in range(storeys + 1):
        for ln in range(bays + 1):
            nodes[100 * f + ln + 1] = (ln * BAY, f * HEIGHT)
    free = [t for t in nodes if t >= 100]
    labels = [f"{t}.{d}" for t in free for d in ("ux", "uy", "rz")]
    index = {lab: i for i, lab in enumerate(labels)}
    n = len(labels)
    elements = []
    tag = 1
    for f in range(1, storeys + 1):
        for ln in range(bays + 1):
            g = f if groups is None else 1 + (f - 1) * groups // storeys
            elements.append((tag, 100 * (f - 1) + ln + 1, 100 * f + ln + 1, *COLUMN, g))
            tag += 1
        for ln in range(bays):
            elements.append((tag, 100 * f + ln + 1, 100 * f + ln + 2, *BEAM, 0))
            tag += 1
    K = {f"K_{g}": np.zeros((n, n)) for g in range((groups or storeys) + 1)}
    for _, i, j, A, I, g in elements:
        k = element_stiffness(*nodes[i], *nodes[j], A, I)
        dofs = [index.get(f"{t}.{d}") for t in (i, j) for d in ("ux", "uy", "rz")]
        for a, p in enumerate(dofs):
            for b, q in enumerate(dofs):
                if p is not None and q is not None:
                    K[f"K_{g}"][p, q] += k[a, b]
    M = np.zeros((n, n))
    for t in free:
        M[index[f"{t}.ux"], index[f"{t}.ux"]] = node_mass
    return Frame(storeys, bays, labels, nodes, elements, M, K, groups or storeys)


def problem_text(fr: Frame, file: str = "frame.npz", damping: str | None = None,
                 extra: str = "", s0: float = 0.001, reduction: str | None = None) -> str:
    """A problem on the frame: k_j uncertain (10 %), an AMD (1 %) on the roof's first
    node, white-noise shaking; drifts of the first column line, the roof's ux measured."""
    roof = fr.node_tag(fr.storeys, 0)
    terms = ", ".join(['{matrix = "K_0"}'] + [f'{{matrix = "K_{j}", scale = "k_{j}"}}'
                                              for j in range(1, fr.groups + 1)])
    lines = [
        'title = "plane frame"', "dt = 0.01", "duration = 20.0", "",
        "[structure]", 'kind = "linear"', f'file = "{file}"', f"stiffness = [{terms}]",
        damping or 'damping = {kind = "rayleigh", mass = 0.3, stiffness = 0.002}',
        f"reduction = {reduction}" if reduction else "", "",
        "[amd]", "mass_ratio = 0.01", "stiffness_per_mass = 40.0", "damping_per_mass = 1.0",
        f'dof = "{roof}.ux"', "",
        "[actuator]", 'kind = "ideal"', "force_per_command = 1000.0", "",
        "[excitation]", 'kind = "white-noise"', f"S0 = {s0}", "",
    ]
    for j in range(1, fr.groups + 1):
        lines += [f"[parameters.k_{j}]", "nominal = 1.0", f"actual = {1.0 - 0.03 * j:.2f}",
                  'prior = { kind = "truncated-normal", cov = 0.10, lower = 0.0 }']
    lines += ["", "[[sensors]]", 'name = "roof"', 'kind = "displacement"', f'dof = "{roof}.ux"',
              "noise_std = 1.0e-4"]
    for j in range(1, fr.storeys + 1):
        below = f'below = "{fr.node_tag(j - 1, 0)}.ux"' if j > 1 else ""
        lines += ["", "[[quantities]]", f'name = "drift_{j}"', 'kind = "drift"',
                  f'dof = "{fr.node_tag(j, 0)}.ux"', below, "threshold = 0.02"]
    lines += ["", "[[quantities]]", 'name = "stroke"', 'kind = "stroke"', "threshold = 1.0",
              "", "[controllers.passive]", "sensors = []", "lags = []",
              "", "[controllers.C1]", 'sensors = ["roof"]', "lags = [0]", extra]
    return "\n".join(lines) + "\n"


def storey_pattern(n: int, i: int) -> np.ndarray:
    """Storey i's stiffness pattern in a chain of n floors (floor 0 is the ground)."""
    P = np.zeros((n, n))
    P[i, i] += 1
    if i > 0:
        P[i - 1, i - 1] += 1
        P[i, i - 1] -= 1
        P[i - 1, i] -= 1
    return P


def example1_linear_text(folder: Path, text: str, n: int = 4) -> str:
    """The problem ``text`` (Example 1's) with its shear building written as a linear
    structure: K₀ = 0, one K_j per storey scaled by k_j, one C_j by c_j (ex1.npz in
    ``folder``)."""
    import re
    np.savez(folder / "ex1.npz", M=np.eye(n), dofs=np.array([f"{i + 1}.ux" for i in range(n)]),
             **{f"K_{i + 1}": storey_pattern(n, i) for i in range(n)},
             **{f"C_{i + 1}": storey_pattern(n, i) for i in range(n)})
    terms = lambda m, p: ", ".join(f'{{matrix = "{m}_{i}", scale = "{p}_{i}"}}'  # noqa: E731
                                   for i in range(1, n + 1))
    section = (f'[structure]\nkind = "linear"\nfile = "ex1.npz"\nstiffness = '
               f'[{terms("K", "k")}]\ndamping = {{kind = "matrices", terms = '
               f'[{terms("C", "c")}]}}\n')
    out = re.sub(r"\[structure\]\n(.*\n)*?(?=\n\[amd\])", section, text)
    assert 'kind = "linear"' in out
    return out
