"""The Python verbs against the same CLI command, in the same run (issue 40): `r.design`
of Example 1's C3 and `r.identify` of a 20 s white-noise record, each timed in a fresh
Python process (`python -c "import rbrc_cosim as r; ..."`) and as `rbrc design` /
`rbrc identify`, alternated, best of three. Target: Python / CLI ≤ 1.2.

Before issue 40 the verbs ran with numpy's BLAS threads (one per core) and competed with
the worker processes: 6× the CLI's time on 2 cores. They now run inside `computing()`, as
the CLI's commands do.

    python bench/python_vs_cli.py [--rounds N]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    rounds = ap.parse_args().rounds
    tmp = Path(tempfile.mkdtemp(prefix="rbrc-bench-"))
    rbrc = str(Path(sys.executable).with_name("rbrc"))
    subprocess.run([rbrc, "simulate", "four-storey", "-c", "C3", "-e", "white", "--duration",
                    "20", "--seed", "0", "--out", str(tmp / "run.nc")], check=True,
                   stdout=subprocess.DEVNULL)
    jobs = {
        "design C3": (
            [sys.executable, "-c", "import rbrc_cosim as r; "
             "r.design(r.load_problem('four-storey'), 'C3')"],
            [rbrc, "design", "four-storey", "-c", "C3", "--json"],
            [sys.executable, "-c", "from rbrc_cosim import load_problem; "
             "from rbrc_cosim.designer.optimiser import design; "
             "design(load_problem('four-storey'), 'C3')"]),
        "identify": (
            [sys.executable, "-c", "import rbrc_cosim as r; "
             f"r.identify(r.load_problem('four-storey'), r'{tmp / 'run.nc'}', seed=1)"],
            [rbrc, "identify", str(tmp / "run.nc"), "--problem", "four-storey", "--seed", "1",
             "--out", str(tmp / "post.nc"), "--json"],
            [sys.executable, "-c", "from rbrc_cosim import load_problem; "
             "from identification.identify import identify; "
             f"identify(load_problem('four-storey'), r'{tmp / 'run.nc'}', seed=1)"]),
    }
    print(f"best of {rounds}, alternated, each a fresh process (s):")
    print("(baseline: the function itself, outside computing(), as the verbs ran before)")
    print(f"{'job':10s} {'Python':>8s} {'CLI':>8s} {'ratio':>6s} {'baseline':>9s} {'ratio':>6s}")
    for name, (py, cli, base) in jobs.items():
        a, b, c = [], [], []
        for _ in range(rounds):
            a.append(timed(py))
            b.append(timed(cli))
            c.append(timed(base))
        print(f"{name:10s} {min(a):8.2f} {min(b):8.2f} {min(a) / min(b):6.2f} "
              f"{min(c):9.2f} {min(c) / min(b):6.2f}")


if __name__ == "__main__":
    main()
