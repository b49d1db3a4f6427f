"""The process that runs a user's openseespy script for ``rbrc import opensees`` (see
:mod:`rbrc_cosim.model.opensees`): ``python -m rbrc_cosim.model.opensees_child SCRIPT
OUT.npz REQUEST.json``.

After the script has built its model, the child asks OpenSees itself for:

- the DOF labels: each free DOF's equation number (``nodeDOFs``) named node.direction;
- M and K, assembled by OpenSees (the ``GimmeMCK`` integrator and ``printA``);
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


def _assemble(ops, m: float, k: float):
    import numpy as np
    ops.wipeAnalysis()
    ops.system("FullGeneral")
    ops.numberer("Plain")
    ops.constraints("Transformation")
    ops.integrator("GimmeMCK", m, 0.0, k)
    ops.algorithm("Linear")
    ops.analysis("Transient")
    ops.analyze(1, 0.0)               # forms A = m M + k K (the solve may fail: M is singular)
    n = ops.systemSize()
    return np.array(ops.printA("-ret"), dtype=float).reshape(n, n)


def _labels(ops) -> list[str]:
    labels: dict[int, str] = {}
    for node in ops.getNodeTags():
        eqs = ops.nodeDOFs(node)
        ndm = len(ops.nodeCoord(node))
        names = DIRECTIONS.get((ndm, len(eqs)), tuple(f"d{i + 1}" for i in range(len(eqs))))
        for eq, name in zip(eqs, names):
            if eq >= 0:
                labels[eq] = f"{node}.{name}"
    n = ops.systemSize()
    if sorted(labels) != list(range(n)):
        raise ModelError(f"the model's {n} equations do not map one to one onto free node "
                         "DOFs (a constraint this importer does not follow?)")
    return [labels[i] for i in range(n)]


def extract(ops, groups: dict[str, list[int]], modes: int) -> dict:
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
    M = _assemble(ops, 1.0, 0.0)
    K = _assemble(ops, 0.0, 1.0)
    labels = _labels(ops)
    ndof = len(labels)
    if not np.any(M):
        raise ModelError("the script defines no mass (ops.mass or element masses)")
    heights = []
    for lab in labels:
        xyz = ops.nodeCoord(int(lab.split(".")[0]))
        heights.append(xyz[-1])           # y of a plane model, z of a spatial one
    out = {"M": M, "dofs": np.array(labels), "omega2": np.array(omega2, dtype=float),
           "heights": np.array(heights, dtype=float)}
    before = K
    for name, members in groups.items():
        for t in members:
            ops.remove("element", t)
        after = _assemble(ops, 0.0, 1.0)
        if after.shape != (ndof, ndof):
            raise ModelError(f"removing group '{name}' changed the model's equations")
        out[f"K_{name}"] = before - after
        before = after
    out["K_0"] = before
    return out


def _fail(message: str) -> None:
    print(f"rbrc-import: {' '.join(message.split())}", file=sys.__stderr__, flush=True)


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
    os.chdir(os.path.dirname(os.path.abspath(script)))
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
        arrays = extract(ops, {k: list(v) for k, v in req["groups"].items()}, req["modes"])
    except ModelError as e:
        _fail(str(e))
        return 3
    import numpy as np
    np.savez(target, **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
