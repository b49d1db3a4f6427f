"""How far the pinned --json outputs (tests/golden) move under other BLAS kernels, as a
fraction of their tolerance (tests/golden_cases.py).

    python bench/golden_portability.py Prescott Nehalem Sandybridge Haswell

Each OpenBLAS kernel runs the golden cases in a process of its own (OPENBLAS_CORETYPE set
for that process alone; a kernel the CPU cannot run, SkylakeX on a CPU without AVX-512,
is reported and skipped). Per case it prints the largest |difference| / tolerance among
the deterministic numbers and among the sampled ones: below 1 passes; a sampled number
near 0 means the chain did not flip an accept/reject decision under that kernel.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = r"""
import json, sys, tempfile
from click.testing import CliRunner
from rbrc_cosim.cli import cli
from tests.golden_cases import (CASES, argv_of, is_sampled, leaves, load_golden, load_spread,
                                normalise, tolerance)
out = {}
with tempfile.TemporaryDirectory() as tmp:
    for name, argv in CASES:
        r = CliRunner().invoke(cli, argv_of(argv, tmp))
        assert r.exit_code == 0, r.output
        got = dict(leaves(normalise(json.loads(r.stdout), tmp)))
        gold, spread = load_golden(name), load_spread()
        worst = {"deterministic": 0.0, "sampled": 0.0}
        for path, g in leaves(gold):
            a = got.get(path)
            if not isinstance(g, float) or not isinstance(a, (int, float)):
                continue
            atol, rel = tolerance(name, path, gold, spread)
            t = atol + rel * abs(g)
            kind = "sampled" if is_sampled(name, path) else "deterministic"
            worst[kind] = max(worst[kind], abs(a - g) / t if t else float(a != g))
        out[name] = worst
print(json.dumps(out))
"""


def main(kernels):
    rows = {}
    for k in kernels:
        env = dict(os.environ, OPENBLAS_CORETYPE=k)
        r = subprocess.run([sys.executable, "-c", CHILD], cwd=ROOT, env=env,
                           capture_output=True, text=True)
        if r.returncode != 0:
            print(f"{k}: cannot run here (exit {r.returncode})")
            continue
        rows[k] = json.loads(r.stdout.strip().splitlines()[-1])
    if not rows:
        return
    cases = list(next(iter(rows.values())))
    print(f"{'case':24s}" + "".join(f"{k:>26s}" for k in rows))
    print(f"{'':24s}" + "".join(f"{'determ.':>13s}{'sampled':>13s}" for _ in rows))
    for c in cases:
        print(f"{c:24s}" + "".join(f"{rows[k][c]['deterministic']:13.2g}"
                                   f"{rows[k][c]['sampled']:13.2g}" for k in rows))
    print("(largest |difference| / tolerance; below 1 passes)")


if __name__ == "__main__":
    main(sys.argv[1:] or ["Prescott", "Nehalem", "Sandybridge", "Haswell", "SkylakeX"])
