"""Robust design speed: our analytic-gradient BFGS against the paper's own procedure.

Ours: BFGS on ln P(F|Θ) (eq. 28) with the exact gain gradient, warm-started Newton design
point searches, 3 starts. Baseline (the paper's procedure, §3.2): Nelder–Mead ("fmins")
over the gains; for every trial gain set a fresh Nelder–Mead search for the design point
from the prior mean, and the Hessian by finite differences of l(u) values.

One BLAS thread, as the ``rbrc`` command runs (two threads on these small matrices cost
twice the CPU for no gain).

Usage: python bench/design_speed.py [--baseline C2,C4] [--repeat 3]
"""

import argparse
import time

from rbrc_cosim.parallel import pin_blas_threads

pin_blas_threads()    # before numpy loads its BLAS

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from rbrc_cosim import load_problem  # noqa: E402
from rbrc_cosim.designer.optimiser import design, gain_scale, robust_model  # noqa: E402
from rbrc_cosim.reliability.conditional import Gradient  # noqa: E402
from rbrc_cosim.reliability.discrete import Layout  # noqa: E402


def baseline_design(problem, controller):
    rm = robust_model(problem, Layout.of(problem, controller))
    n = rm.n
    scale = gain_scale(problem, rm.cond)
    evals = {"pf": 0}

    def l_value(u, g):
        evals["pf"] += 1
        return rm.integrand(u, g, Gradient.NONE)[0]

    def robust_log_pf(x):
        g = x * scale
        res = minimize(lambda u: -l_value(u, g), np.zeros(n), method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 20000,
                                "maxfev": 20000})
        u, l0 = res.x, -res.fun
        h = 1e-2
        L = np.zeros((n, n))
        for i in range(n):
            for j in range(i, n):
                ei, ej = np.eye(n)[i] * h, np.eye(n)[j] * h
                d = (l_value(u + ei + ej, g) - l_value(u + ei - ej, g)
                     - l_value(u - ei + ej, g) + l_value(u - ei - ej, g)) / (4 * h * h)
                L[i, j] = L[j, i] = -d
        sign, logdet = np.linalg.slogdet(L)
        return 0.0 if sign <= 0 else min(l0 - 0.5 * logdet, 0.0)

    # fmins' default simplex around a zero start has steps of 0.00025, where it stalls;
    # give the baseline a simplex of 0.25 gain scales instead
    k = rm.cond.layout.n_free
    simplex = np.vstack([np.zeros(k), 0.25 * np.eye(k)])
    t = time.perf_counter()
    res = minimize(robust_log_pf, np.zeros(k), method="Nelder-Mead",
                   options={"xatol": 1e-3, "fatol": 1e-5, "initial_simplex": simplex})
    return time.perf_counter() - t, np.exp(res.fun), res.x * scale, evals["pf"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default="C2", help="configurations for the baseline")
    ap.add_argument("--repeat", type=int, default=3,
                    help="rounds of the four designs (this machine's speed varies by a "
                         "fifth from one minute to the next: the first and the best are "
                         "printed, and every round's total)")
    args = ap.parse_args()
    problem = load_problem("four-storey")
    print("robust designs, four-storey (ours: exact-gradient BFGS, 3 starts)")
    print(f"{'controller':10s} {'seconds':>8s} {'best':>8s} {'evals':>6s} {'P(F|Θ)':>10s}  gains")
    rounds = [{c: design(problem, c) for c in ["C1", "C2", "C3", "C4"]}
              for _ in range(max(1, args.repeat))]
    ours = rounds[0]
    for c, d in ours.items():
        best = min(r[c].seconds for r in rounds)
        print(f"{c:10s} {d.seconds:8.2f} {best:8.2f} {len(d.history):6d} {d.pf:10.5f}  "
              f"{np.round(d.gains, 2).tolist()}")
    totals = [sum(d.seconds for d in r.values()) for r in rounds]
    print(f"{'all four':10s} {totals[0]:8.2f} {min(totals):8.2f}   (target ≤ 2 s; rounds: "
          f"{', '.join(f'{t:.2f}' for t in totals)} s)")
    print()
    print("baseline: the paper's procedure (Nelder–Mead outer, nested Nelder–Mead design "
          "point, finite-difference Hessian)")
    for c in [c for c in args.baseline.split(",") if c.strip()]:
        secs, pf, gains, n_pf = baseline_design(problem, c)
        d = ours[c]
        print(f"{c:10s} baseline {secs:8.2f} s  P(F|Θ) = {pf:.5f}  gains {np.round(gains, 2).tolist()}"
              f"  ({n_pf} P(F|θ) evaluations)")
        exact = robust_model(problem, Layout.of(problem, c)).laplace(gains).pf
        print(f"{'':10s} baseline gains by the exact route (our design point and Hessian): "
              f"P(F|Θ) = {exact:.5f}")
        print(f"{'':10s} ours     {d.seconds:8.2f} s  P(F|Θ) = {d.pf:.5f}   speed-up {secs / d.seconds:.1f}×"
              "  (target ≥ 10×)")


if __name__ == "__main__":
    main()
