"""The reliability-optimal output feedback against what a controls engineer would pick
instead (issue 27), all measured the same way.

For Example 1 (``four-storey``) and a generated 10-storey building: the designed C1–C4 (eq.
12, gains that minimise P(F|Θ)), and on the same sensors the LQG and H2 controllers of
python-control (unit weights on every (q_i/β_i)²) and the LQG whose weights minimise
P(F|Θ). Columns:

- P(F|Θ) by eq. (28), and P(F|θ actual) by eq. (24), both the designer's;
- P(F|Θ) by the sampling estimator of eq. (25) over 20 000 prior draws, and the fraction
  of those draws whose loop is unstable (what eq. 28 cannot see);
- Monte Carlo co-simulation over the prior (white noise, a 20 s warm-up, then T): its
  P(F) ± s.e.; where it sees fewer than 10 failures, subset simulation of the same
  co-simulation (P(F) and its c.o.v.) instead;
- the co-simulation's RMS command, its mean peak |u|, and the mean peak stroke.

    python bench/controller_comparison.py [--samples 1000] [--per-level 500] [--workers 2]
        [--quick] [--only four-storey|ten-storey] [--static C1,...] [--classical-on C1,C2]
        [--criterion rice|vanmarcke]

Example 1's static controllers include eq. (12) on the roof displacement with 8, 16 and 32
lags (L8, L16, L32: designed by continuation, issue 41).

``--quick``: 200 samples and no subset simulation (a smoke run). The figures go into
``docs/findings/controller-comparison.md`` and the README.
"""

import argparse
import time

import numpy as np

from rbrc_cosim.analysis.subset_validation import validate_subset
from rbrc_cosim.analysis.validation import validate
from rbrc_cosim.designer.evaluation import evaluate
from rbrc_cosim.designer.lqg import Sampled, Weights, design_classical, prior_draws
from rbrc_cosim.designer.optimiser import design
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.loading import load_problem, parse_problem


def rows_for(problem, static, sensors_of, args):
    """(label, controller, P(F|Θ), design seconds) for every controller compared."""
    out = []
    for c in static:
        t = time.perf_counter()
        d = design(problem, c, criterion=args.criterion)
        how = "" if args.criterion == "rice" else f", {args.criterion}"
        out.append((f"{c} (eq. 12, designed{how})", d.controller, d.pf,
                    time.perf_counter() - t))
    for c in sensors_of:
        sensors = ", ".join(problem.controller_config(c).sensors)
        for method, tune in (("lqg", False), ("h2", False), ("lqg", True)):
            t = time.perf_counter()
            w = Weights.of(problem, command=1e-6 if method == "h2" else 0.0)
            d = design_classical(problem, c, method, w, tune=tune,
                                 iterations=args.iterations)
            label = f"{'P(F)-tuned LQG' if tune else method.upper()} on {sensors}"
            out.append((label, d.controller, d.pf, time.perf_counter() - t))
    return out


def measure(problem, ctl, args):
    """Monte Carlo over the prior (subset simulation where it sees < 10 failures)."""
    t = time.perf_counter()
    ds = validate(problem, ctl, samples=args.samples, theta="prior", seed=args.seed,
                  workers=args.workers, poisson_check=False)
    names = [q.name for q in problem.quantities]
    stroke = names.index("stroke") if "stroke" in names else None
    out = {"mc": float(ds["pf_monte_carlo"]), "se": float(ds["pf_monte_carlo_se"]),
           "failures": int(ds["failed"].sum()),
           "u_rms": float(ds["command_rms"].mean()), "u_peak": float(ds["command_peak"].mean()),
           "stroke_peak": float(ds["peak"].isel(quantity=stroke).mean()) if stroke is not None
           else float("nan"), "seconds": time.perf_counter() - t, "subset": None}
    if out["failures"] < 10 and not args.quick:
        t = time.perf_counter()
        ss = validate_subset(problem, ctl, per_level=args.per_level, seed=args.seed,
                             workers=args.workers)
        out["subset"] = (float(ss.attrs["pf"]), float(ss.attrs["cov"]),
                         int(ss.attrs["evaluations"]), time.perf_counter() - t)
    return out


def table(problem, rows, args):
    print(f"\n## {problem.name}: {args.samples} co-simulations over the prior per controller\n")
    print("| controller | P(F\\|Θ) eq. 28 | P(F\\|Θ) eq. 25, 20 000 draws | unstable draws "
          "| P(F\\|θ actual) | co-simulation over the prior | RMS u | peak u | peak stroke "
          "| design s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    thetas = prior_draws(problem, 20000, args.seed + 1000)
    for label, ctl, pf, secs in rows:
        # a design's own criterion for its P(F|θ) columns (the classical: Rice's)
        crit = args.criterion if "designed" in label else "rice"
        act = evaluate(problem, ctl, "actual", criterion=crit).pf_conditional
        smp = Sampled.of(problem, ctl, thetas, crit)
        m = measure(problem, ctl, args)
        if m["subset"] is not None:
            p, cov, n, s = m["subset"]
            mc = f"{p:.3g} (c.o.v. {cov:.2f}; subset, {n} runs, {s:.0f} s)"
        elif m["failures"] == 0:
            mc = f"0 / {args.samples} (< {3 / args.samples:.1g} at 95 %)"
        else:
            mc = f"{m['mc']:.3g} ± {m['se']:.2g}"
        print(f"| {label} | {pf:.3g} | {smp.pf:.3g} ± {smp.se:.1g} | "
              f"{100 * smp.unstable:.3g} % | {act:.3g} | {mc} | {m['u_rms']:.3g} | "
              f"{m['u_peak']:.3g} | {m['stroke_peak']:.3g} | {secs:.1f} |", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--per-level", type=int, default=500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=["four-storey", "ten-storey"])
    ap.add_argument("--static", default="C1,C2,C3,C4,L8,L16,L32",
                    help="Example 1's eq. (12) controllers")
    ap.add_argument("--criterion", choices=["rice", "vanmarcke"], default="rice",
                    help="the first passage the eq. (12) designs minimise (issue 41)")
    ap.add_argument("--classical-on", default="C1,C2",
                    help="Example 1's configurations whose sensors the LQG and H2 use")
    args = ap.parse_args()
    if args.quick:
        args.samples = min(args.samples, 200)
    if args.only in (None, "four-storey"):
        p = load_problem("four-storey")
        classical = [c for c in args.classical_on.split(",") if c]
        table(p, rows_for(p, args.static.split(","), classical, args), args)
    if args.only in (None, "ten-storey"):
        p = parse_problem(shear_building_toml(ShearBuildingSpec(storeys=10)), "ten-storey")
        table(p, rows_for(p, ["C0", "C3", "C4"], ["C0"], args), args)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
