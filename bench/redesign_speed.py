"""The redesign from a posterior two ways, in the same run: `rbrc redesign --method average`
(P(F|θ) averaged over thinned posterior draws, the baseline) and `--method asymptotic`
(eq. 28 over a Gaussian fitted to the draws in the prior's standard coordinates). Prints
each command's wall time and their ratio, and each design's P(F|D) both ways (the draw
average over all the posterior's draws, and eq. 28 over the Gaussian), so that the two
routes' answers can be compared at the same gains.

The posterior is that of `rbrc demo` (Example 1, C3; --quick for a shorter chain).

    python bench/redesign_speed.py [--quick] [--draws 200] [--controller C3]
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def rbrc(*args):
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", *args], capture_output=True,
                       text=True)
    if r.returncode != 0:
        sys.exit(f"rbrc {' '.join(args)}: {r.stderr.strip()}")
    return time.perf_counter() - t, json.loads(r.stdout) if "--json" in args else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--controller", default="C3")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rbrc-redesign-"))
    t, _ = rbrc("demo", "--out", str(tmp), "--seed", "0", "--json",
                *(["--quick"] if a.quick else []))
    post = tmp / "demo.nc"
    print(f"posterior: rbrc demo{' --quick' if a.quick else ''} ({t:.0f} s)")
    ta, da = rbrc("redesign", "four-storey", "--posterior", str(post), "-c", a.controller,
                  "--draws", str(a.draws), "--out", str(tmp / "avg.nc"), "--json")
    tg, dg = rbrc("redesign", "four-storey", "--posterior", str(post), "-c", a.controller,
                  "--method", "asymptotic", "--out", str(tmp / "asy.nc"), "--json")
    print(f"redesign {a.controller}: average over {a.draws} draws {ta:6.1f} s   "
          f"asymptotic {tg:6.1f} s   ratio {ta / tg:.1f}x")

    from identification import load_posterior
    from identification.posterior import posterior_draws
    from rbrc_cosim import load_problem
    from rbrc_cosim.designer.optimiser import robust_model
    from rbrc_cosim.designer.record import read_controller
    from rbrc_cosim.model.priors import FittedGaussian, PriorSet
    from rbrc_cosim.parallel import computing
    from rbrc_cosim.reliability.robust import average
    p = load_problem("four-storey")
    D = posterior_draws(load_posterior(post, p), p.uncertain)
    density = FittedGaussian.fit(PriorSet(p), D)
    print(f"{'design':>22}  {'P(F|D) draw average (all ' + str(len(D)) + ')':>34}  "
          f"{'eq. 28, fitted Gaussian':>24}  ratio")
    with computing():
        for name, path in (("average", tmp / "avg.nc"), ("asymptotic", tmp / "asy.nc")):
            c = read_controller(path, p)
            m = robust_model(p, c.layout, density=density)
            avg = average(m.cond, c.gains, D)
            lap = m.laplace(c.gains)
            print(f"{name:>22}  {avg.pf:>22.5g} ± {avg.cov * avg.pf:<9.2g}  {lap.pf:>24.5g}  "
                  f"{lap.pf / avg.pf:.3f}")
    print("(the draws are correlated MCMC draws: the ± treats them as independent)")
    print("gains:", {"average": np.round(da["gains"], 2).tolist(),
                     "asymptotic": np.round(dg["gains"], 2).tolist()})


if __name__ == "__main__":
    main()
