"""Cost against the size of the structure: `rbrc evaluate` and `rbrc design` (controller
C3, roof feedback at lags 0-2) on uniform shear buildings written by `rbrc example new
shear-building`, 2 Hz, 5 % / 20 % priors on every storey's stiffness and damping
(N_θ = 2N). Prints wall-clock seconds and peak memory (the command's maximum resident set
plus that of its largest worker process) per size and the log-log slope of the cost against N; and, with --check, P(F|Θ) of the
designed gains against Monte Carlo over the prior (P(F|θ) averaged over draws).

The baseline, run in the same session up to --baseline-max storeys: the package with the
design gradient's Hessian on separate points (4 N_θ + 1 gradients per step instead of
2 N_θ + 1), BLAS threads as OpenBLAS chooses them (instead of one) and no worker processes
(instead of one per core).

Targets (issue 15): evaluate at 40 storeys ≤ 5 s and ≤ 2 GB; design at 20 storeys ≤ 30 s,
at 40 storeys ≤ 120 s and ≤ 2 GB.

    python bench/scaling.py [--storeys 4,10,20,40] [--timeout 600] [--check]
                            [--baseline-max 20]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


BASELINE = ("import contextlib, rbrc_cosim.reliability.robust as R, rbrc_cosim.cli.app as A; "
            "R.SHARED_POINTS = 10**9; A.computing = contextlib.nullcontext; ")
# (the second-difference step of the design gradient stays the corrected 1e-2: with the
# old 1e-3 the 20-storey gradient was wrong and that design stopped elsewhere)


def run(args, timeout, baseline=False):
    """(seconds, peak MB, parsed --json or None) of one rbrc command in a child process,
    which reports its own peak resident set size when it exits."""
    code = ("import atexit, resource, sys; atexit.register(lambda: sys.stderr.write("
            "'\\nMAXRSS %d %d\\n' % (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))); "
            + (BASELINE if baseline else "") +
            f"from rbrc_cosim.cli import main; sys.argv = ['rbrc'] + {args!r}; main()")
    t = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return math.inf, math.nan, None
    seconds = time.perf_counter() - t
    marks = [line for line in r.stderr.splitlines() if line.startswith("MAXRSS ")]
    # the command's own peak plus its largest child's (the worker processes of
    # rbrc_cosim.parallel): an upper bound, since a child forked before it execs counts
    # the parent's pages (the `uname -p` that the records' provenance runs shows ~200 MB)
    peak = sum(int(x) for x in marks[-1].split()[1:]) / 1024 if marks else math.nan
    if r.returncode != 0:
        print(r.stderr.strip().splitlines()[0], file=sys.stderr)
        return math.inf, peak, None
    return seconds, peak, json.loads(r.stdout)


def slope(ns, ts):
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, ts) if math.isfinite(t)]
    if len(pts) < 2:
        return math.nan
    (x0, y0), (x1, y1) = pts[-2], pts[-1]
    return (y1 - y0) / (x1 - x0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--storeys", default="4,10,20,40")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--check", action="store_true",
                    help="also Monte Carlo over the prior for the designed gains")
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--baseline-max", type=int, default=20,
                    help="run the baseline up to this many storeys (0: never)")
    a = ap.parse_args()
    sizes = [int(x) for x in a.storeys.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="rbrc-scaling-"))
    rows = []
    for n in sizes:
        path = tmp / f"b{n}.toml"
        gen = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", "example", "new",
                              "shear-building", "--storeys", str(n)], capture_output=True,
                             text=True, check=True)
        path.write_text(gen.stdout)
        te, me, _ = run(["evaluate", str(path), "-c", "C3", "--json"], a.timeout)
        td, md, d = run(["design", str(path), "-c", "C3", "--json", "--out",
                         str(tmp / f"d{n}.nc")], a.timeout)
        rows.append((n, te, me, td, md, d))
        print(f"N = {n:3d} (N_θ = {2 * n:3d}): evaluate {te:7.2f} s {me:7.0f} MB   "
              f"design {td:7.2f} s {md:7.0f} MB   P(F|Θ) "
              f"{d['pf_robust'] if d else float('nan'):.4g}", flush=True)
        if n <= a.baseline_max:
            be, _, _ = run(["evaluate", str(path), "-c", "C3", "--json"], a.timeout, True)
            bd, _, b = run(["design", str(path), "-c", "C3", "--json", "--out",
                            str(tmp / f"b{n}.nc")], a.timeout, True)
            print(f"      baseline: evaluate {be:7.2f} s (x{be / te:.1f})   design {bd:7.2f} s "
                  f"(x{bd / td:.1f})   P(F|Θ) {b['pf_robust'] if b else float('nan'):.4g}",
                  flush=True)
        if a.check and d is not None:
            check(path, tmp / f"d{n}.nc", a.draws)
    ns = [r[0] for r in rows]
    print(f"log-log slope of the cost in N (last two sizes): evaluate "
          f"{slope(ns, [r[1] for r in rows]):.2f}, design {slope(ns, [r[3] for r in rows]):.2f}")


def check(problem_path, design_path, draws):
    """P(F|Θ) (eq. 28) of the designed gains against the mean of P(F|θ) over prior draws."""
    import numpy as np

    from rbrc_cosim.designer.optimiser import robust_model
    from rbrc_cosim.designer.record import read_controller
    from rbrc_cosim.model.loading import load_problem
    from rbrc_cosim.reliability.robust import monte_carlo
    from rbrc_cosim.parallel import computing
    p = load_problem(problem_path)
    c = read_controller(design_path, p)
    rm = robust_model(p, c.layout)
    t = time.perf_counter()
    with computing():
        lap = rm.laplace(c.gains)
        mc = monte_carlo(rm, c.gains, draws, np.random.default_rng(0))
    se = mc.cov * mc.pf
    print(f"      P(F|Θ) asymptotic {lap.pf:.4g}, Monte Carlo over {draws} prior draws "
          f"{mc.pf:.4g} ± {se:.2g}: ratio {lap.pf / mc.pf:.3f}, "
          f"{abs(lap.pf - mc.pf) / se:.1f} s.e. ({time.perf_counter() - t:.0f} s)", flush=True)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
