"""The process that runs a user's openseespy script for ``rbrc import opensees`` (see
:mod:`rbrc_cosim.model.opensees`): ``python -m rbrc_cosim.model.opensees_child SCRIPT
OUT.npz REQUEST.json``.

After the script has built its model, the child asks OpenSees itself for:

- the DOF labels, from OpenSees' own constraint transformation (not from the order of
  ``nodeDOFs``, which under the Transformation handler lists a slaved node's free DOFs
  first): a unit load at each node direction, and the load vector B it makes; the DOF
  whose load lands on equation e alone, by exactly 1, moves as u_e and names it;
- M and K, assembled by OpenSees (the ``GimmeMCK`` integrator and ``printA``) under the
  constraint handler asked for (Transformation by default, Penalty, Plain, Lagrange);
- each element group's K_j: the groups' elements are removed one group at a time and K is
  assembled again, K_j the difference (so K₀ + Σ K_j is K exactly, whatever the elements);
- the first modes' ω² by OpenSees' own ``eigen``, before anything is removed.

Everything goes to OUT.npz; a fault is one line on stderr, after ``rbrc-import: ``, and
exit code 3 (OpenSees prints lines of its own there).
"""

from __future__ import annotations

import json
import os
import runpy
import sys

DIRECTIONS = {(2, 2): ("ux", "uy"), (2, 3): ("ux", "uy", "rz"), (3, 3): ("ux", "uy", "uz"),
              (3, 6): ("ux", "uy", "uz", "rx", "ry", "rz")}


class ModelError(Exception):
    """The script's model cannot be imported (said in one line)."""


HANDLERS = ("transformation", "penalty", "plain", "lagrange")
PENALTY = 1e4           # the penalty handler's α, times the largest diagonal entry of K
#                         (1e4: its error and the condensation's rounding both near 1e-7)
TOL = 1e-12             # a probe's load on an equation: exactly 1 or 0, to rounding


def _analysis(ops, handler: str, alpha: float, m: float, c: float, k: float) -> None:
    """A one-step transient analysis whose system is A = m M + c C + k K under the
    constraint handler, with the load vector B kept after the step (``GimmeMCK``)."""
    ops.wipeAnalysis()
    ops.system("FullGeneral")
    ops.numberer("Plain")
    if handler == "penalty":
        ops.constraints("Penalty", alpha, alpha)
    else:
        ops.constraints(handler.capitalize())
    ops.integrator("GimmeMCK", m, c, k)
    ops.algorithm("Linear")
    ops.analysis("Transient")


def _assemble(ops, handler: str, alpha: float, m: float, k: float):
    import numpy as np
    _analysis(ops, handler, alpha, m, 0.0, k)
    ops.analyze(1, 0.0)               # forms A = m M + k K (the solve may fail: M is singular)
    ops.reset()
    n = ops.systemSize()
    return np.array(ops.printA("-ret"), dtype=float).reshape(n, n)


def _loads(ops, loads: list[tuple[int, int]], ndf: dict[int, int]):
    """B, the equations' load vector, for a unit load at each (node, direction): the rows
    of the constraint transformation u_node = T u_eq, since B = Tᵀ p."""
    import numpy as np
    ops.timeSeries("Constant", 990_001)
    ops.pattern("Plain", 990_001, 990_001)
    for node, d in loads:
        ops.load(node, *[1.0 if i == d else 0.0 for i in range(ndf[node])])
    ops.analyze(1, 0.0)
    b = np.array(ops.printB("-ret"), dtype=float)
    ops.remove("loadPattern", 990_001)
    ops.remove("timeSeries", 990_001)
    ops.reset()
    return b


def _name(ndm: int, ndf: int, d: int) -> str:
    return DIRECTIONS.get((ndm, ndf), tuple(f"d{i + 1}" for i in range(ndf)))[d]


def _labels(ops, handler: str, alpha: float, slaved: set[int]
            ) -> tuple[list[str], dict[str, str]]:
    """Each equation's node and direction, asked of OpenSees: a unit load at (node,
    direction) that loads equation e alone, by exactly 1, is a DOF whose displacement is
    u_e (its row of T is e_eᵀ). Nodes whose equations do not overlap are probed together.
    Where two DOFs move as one (equalDOF, a slave on its master's line), the node that no
    constraint slaves is named. Returns the labels and, for every other free node DOF,
    what it is tied to (for messages)."""
    import numpy as np
    _analysis(ops, handler, alpha, 0.0, 0.0, 1.0)
    ops.analyze(1, 0.0)               # numbers the equations
    ops.reset()
    n = ops.systemSize()
    nodes = sorted(ops.getNodeTags())
    ndm = {t: len(ops.nodeCoord(t)) for t in nodes}
    ndf = {t: len(ops.nodeDisp(t)) for t in nodes}
    eqs = {t: sorted({e for e in ops.nodeDOFs(t) if e >= 0}) for t in nodes}
    rows: dict[tuple[int, int], np.ndarray] = {}
    for d in range(max(ndf.values(), default=0)):
        todo = [t for t in nodes if d < ndf[t] and eqs[t]]
        while todo:
            batch, used, later = [], set(), []
            for t in todo:
                if used & set(eqs[t]):
                    later.append(t)
                else:
                    batch.append(t)
                    used |= set(eqs[t])
            b = _loads(ops, [(t, d) for t in batch], ndf)
            stray = np.flatnonzero(np.abs(np.delete(b, sorted(used))) > TOL) if used else []
            if len(stray):
                raise ModelError("a nodal load reached equations outside its node's own "
                                 "(a constraint this importer does not follow)")
            for t in batch:
                row = np.zeros(n)
                row[eqs[t]] = b[eqs[t]]
                rows[(t, d)] = row
            todo = later
    owner: dict[int, tuple[int, int]] = {}
    for (t, d), row in rows.items():
        nz = np.flatnonzero(np.abs(row) > TOL)
        if len(nz) == 1 and abs(row[nz[0]] - 1.0) <= TOL:
            e = int(nz[0])
            key = (t in slaved, t, d)
            if e not in owner or key < (owner[e][0] in slaved, *owner[e]):
                owner[e] = (t, d)
    missing = sorted(set(range(n)) - set(owner))
    untouched = [e for e in missing if not any(abs(row[e]) > TOL for row in rows.values())]
    if handler == "lagrange":         # a multiplier's equation: no node DOF loads it
        missing = [e for e in missing if e not in untouched]
    if missing:
        e = missing[0]
        touch = sorted({t for (t, _), row in rows.items() if abs(row[e]) > TOL})
        raise ModelError(f"{len(missing)} of the model's {n} equations (the first touches "
                         f"nodes {touch[:4]}) move with no single node direction alone, so "
                         f"they cannot be named one to one (the {handler} handler; try "
                         "--constraints transformation)")
    labels = [f"{owner[e][0]}.{_name(ndm[owner[e][0]], ndf[owner[e][0]], owner[e][1])}"
              if e in owner else f"lagrange.{e}" for e in range(n)]
    ties: dict[str, str] = {}
    for (t, d), row in rows.items():
        if (t, d) in owner.values():
            continue
        nz = np.flatnonzero(np.abs(row) > TOL)
        ties[f"{t}.{_name(ndm[t], ndf[t], d)}"] = (
            " + ".join(f"{row[e]:.6g}·{labels[e]}" for e in nz) if len(nz) else "fixed")
    return labels, ties


def extract(ops, groups: dict[str, list[int]], modes: int,
            handler: str = "transformation") -> dict:
    import numpy as np
    tags = set(ops.getEleTags())
    if not tags:
        raise ModelError("the script defines no element")
    seen: dict[int, str] = {}
    for name, members in groups.items():
        missing = sorted(set(members) - tags)
        if missing:
            raise ModelError(f"group '{name}': no element with tag {missing[:5]} in the model")
        for t in members:
            if t in seen:
                raise ModelError(f"element {t} is in two groups, '{seen[t]}' and '{name}'")
            seen[t] = name
    try:
        omega2 = ops.eigen("-fullGenLapack", modes)
    except Exception as e:       # noqa: BLE001 (OpenSees raises its own error type)
        raise ModelError(f"OpenSees' eigen failed: {e}") from None
    slaved = ops.getConstrainedNodes()
    if slaved and handler in ("plain", "lagrange"):
        why = ("it ignores them" if handler == "plain" else
               "this OpenSees stops the process on them")
        raise ModelError(f"the {handler} handler cannot take the script's multi-point "
                         f"constraints (equalDOF, rigidDiaphragm or rigidLink on node "
                         f"{slaved[0]}): {why}; use --constraints transformation or penalty")
    alpha = 0.0
    if handler == "penalty":
        alpha = PENALTY * float(np.max(np.abs(np.diag(
            _assemble(ops, "transformation", 0.0, 0.0, 1.0)))))
    K = _assemble(ops, handler, alpha, 0.0, 1.0)
    if handler in ("penalty", "lagrange"):
        # their constraint terms enter A = m M + k K whatever m and k: M is the difference
        M = _assemble(ops, handler, alpha, 1.0, 1.0) - K
    else:
        M = _assemble(ops, handler, alpha, 1.0, 0.0)
    labels, ties = _labels(ops, handler, alpha, set(slaved))
    ndof = len(labels)
    if not np.any(M):
        raise ModelError("the script defines no mass (ops.mass or element masses)")
    heights = []
    for lab in labels:                    # y of a plane model, z of a spatial one
        node = lab.split(".")[0]
        heights.append(ops.nodeCoord(int(node))[-1] if node != "lagrange" else float("nan"))
    out = {"M": M, "dofs": np.array(labels), "omega2": np.array(omega2, dtype=float),
           "heights": np.array(heights, dtype=float), "tied": np.array(list(ties), dtype=str),
           "tied_to": np.array(list(ties.values()), dtype=str)}
    before = K
    for name, members in groups.items():
        for t in members:
            ops.remove("element", t)
        after = _assemble(ops, handler, alpha, 0.0, 1.0)
        if after.shape != (ndof, ndof):
            raise ModelError(f"removing group '{name}' changed the model's equations")
        out[f"K_{name}"] = before - after
        before = after
    out["K_0"] = before
    return out


def _fail(message: str) -> None:
    # on a line of its own: OpenSees may have left one of its messages unended
    print(f"\nrbrc-import: {' '.join(message.split())}", file=sys.__stderr__, flush=True)


def main(argv: list[str]) -> int:
    script, target, request = argv
    with open(request) as f:
        req = json.load(f)
    sys.stdout = sys.stderr          # the script's prints are not our output
    try:
        import openseespy.opensees as ops
    except Exception as e:           # noqa: BLE001 (its import raises RuntimeError)
        _fail(f"openseespy cannot be imported here: {e}")
        return 3
    # the script runs in the import's scratch folder, so that what it writes by a relative
    # path lands there; its own folder is first on sys.path, for its own modules
    os.chdir(os.path.dirname(os.path.abspath(target)))
    sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as e:
        if e.code not in (None, 0):
            _fail(f"the script exited with {e.code!r}")
            return 3
    except Exception as e:           # noqa: BLE001 (the user's script: anything)
        _fail(f"the script failed: {type(e).__name__}: {e}")
        return 3
    try:
        arrays = extract(ops, {k: list(v) for k, v in req["groups"].items()}, req["modes"],
                         req.get("constraints", "transformation"))
    except ModelError as e:
        _fail(str(e))
        return 3
    import numpy as np
    np.savez(target, **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
