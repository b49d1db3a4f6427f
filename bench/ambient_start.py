"""The ambient likelihood's start (issue 24): does the Kalman filter's initial covariance
bias what is identified?

Example 1 at its nominal θ, the C3 loop running, white-noise shaking; N records of T = 20 s
that start at rest (as every co-simulated record, and the SBC's), and N that are
stationary (the first 30 s of a 50 s run dropped: an ambient record). Each record's MAP
estimate of the eight parameters, in standard coordinates, by two likelihoods in the same
run:

- the filter started from the steady-state covariance (the likelihood before
  2026-12-18);
- the filter started from the record's own state (P0 = 0 at rest, the stationary
  covariance for stationary motion; `identification.likelihood.transient_filter`).

Prints, per parameter, the MAP's mean error over the records in units of the posterior sd
(from a central-difference Hessian of the first record), its standard error, and the RMS:
a calibrated likelihood gives means within about 2 standard errors of 0 and RMS near 1.

With ``--prior``, each record's θ is drawn from the prior instead (as the SBC draws it),
the records start at rest, only the record's start is used, and each error is in that
record's own posterior sd (the Hessian at its MAP): the SBC's k₂ lean, by MAP estimates.

    python bench/ambient_start.py [--records 40] [--prior]
"""
import argparse
import dataclasses
import time

import numpy as np
from scipy.optimize import minimize

import identification.likelihood as lk
from identification.identify import read_record
from rbrc_cosim import load_problem
from rbrc_cosim.analysis.calibration import with_actual
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.model.priors import PriorSet

ROUTES = ("steady-state start", "the record's start")


def steady_start(A, *args, **kwargs):
    """transient_filter replaced by nothing: the steady-state filter from x̂ = 0."""
    return 0, np.zeros(len(A)), np.zeros(len(A)), np.zeros(A.shape[:2])


def map_estimate(problem, prior, data, route, u0=None):
    """u* maximising ln p(D|θ(u)) − |u|²/2, BFGS with forward differences (the points of a
    gradient evaluated together, as a batch of walkers)."""
    own = lk.transient_filter
    if route == ROUTES[0]:
        lk.transient_filter = steady_start
    try:
        lik = lk.Ambient(problem, data)

        def f(us):                   # beyond |u| = 8 the prior has nothing: flat there
            us = np.clip(us, -8.0, 8.0)
            return -(lik(prior.from_standard(us)) - 0.5 * np.sum(us**2, -1))

        def fg(u, h=1e-6):
            v = f(np.vstack([u] + [u + h * e for e in np.eye(len(u))]))
            return v[0], (v[1:] - v[0]) / h

        u = minimize(fg, np.zeros(len(prior)) if u0 is None else u0, jac=True, method="BFGS",
                     options={"gtol": 1e-4}).x
        return u, f
    finally:
        lk.transient_filter = own


def posterior_sd(f, u, h=1e-3):
    n = len(u)
    E = np.eye(n) * h
    H = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            pts = np.vstack([u + E[i] + E[j], u + E[i] - E[j], u - E[i] + E[j], u - E[i] - E[j]])
            a, b, c, d = f(pts)
            H[i, j] = H[j, i] = (a - b - c + d) / (4 * h * h)
    return np.sqrt(np.diag(np.linalg.inv(H)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--records", type=int, default=40)
    ap.add_argument("--prior", action="store_true")
    args = ap.parse_args()
    if args.prior:
        return over_the_prior(args.records)
    p = load_problem("four-storey")
    c = Controller.of(p, "C3")
    prior = PriorSet(p)
    actual = with_actual(c.applied_to(p), prior.from_standard(np.zeros(len(prior))))
    skip = int(round(30.0 / p.dt))
    errors = {(kind, route): [] for kind in ("at rest", "stationary") for route in ROUTES}
    sd = None
    t0 = time.perf_counter()
    for i in range(args.records):
        rest = simulate(actual, c, "white", duration=p.duration, seed=10 + i,
                        cases=("controlled",))
        long = simulate(actual, c, "white", duration=p.duration + 30.0, seed=5000 + i,
                        cases=("controlled",))
        records = {"at rest": read_record(rest, p, likelihood="ambient"),
                   "stationary": dataclasses.replace(
                       read_record(long.isel(time=slice(skip, None)), p,
                                   likelihood="ambient"), at_rest=False)}
        for kind, data in records.items():
            for route in ROUTES:
                u, f = map_estimate(p, prior, data, route)
                if sd is None:
                    sd = posterior_sd(f, u)
                errors[(kind, route)].append(u)
    print(f"{args.records} records of each kind, {time.perf_counter() - t0:.0f} s; "
          f"posterior sd in standard units: {np.round(sd, 4).tolist()}")
    print(f"{'record':12s} {'filter':20s} " + " ".join(f"{n:>12s}" for n in p.uncertain))
    for (kind, route), us in errors.items():
        z = np.array(us) / sd
        mean, se = z.mean(0), z.std(0, ddof=1) / np.sqrt(len(z))
        rms = np.sqrt((z**2).mean(0))
        print(f"{kind:12s} {route:20s} " + " ".join(f"{m:+6.2f}±{s:4.2f}" for m, s in
                                                     zip(mean, se)))
        print(f"{'':12s} {'  RMS':20s} " + " ".join(f"{r:12.2f}" for r in rms))


def over_the_prior(records: int):
    p = load_problem("four-storey")
    c = Controller.of(p, "C3")
    prior = PriorSet(p)
    z, failed = [], 0
    t0 = time.perf_counter()
    for i in range(records):
        rng = np.random.default_rng([7, i])
        u_true = rng.standard_normal(len(prior))
        actual = with_actual(c.applied_to(p), prior.from_standard(u_true))
        rec = simulate(actual, c, "white", duration=p.duration, seed=100 + i,
                       cases=("controlled",))
        u, f = map_estimate(p, prior, read_record(rec, p, likelihood="ambient"), ROUTES[1],
                            u0=u_true)                   # the MAP nearest the truth
        try:
            z.append((u - u_true) / posterior_sd(f, u))
        except np.linalg.LinAlgError:                    # a flat direction: left out
            failed += 1
    z = np.array(z)
    print(f"{records} records at rest, θ from the prior, the record's start, "
          f"{time.perf_counter() - t0:.0f} s ({failed} left out: a singular Hessian): MAP "
          "error in each record's posterior sd")
    print(" ".join(f"{n:>12s}" for n in p.uncertain))
    print(" ".join(f"{m:+6.2f}±{s:4.2f}" for m, s in zip(z.mean(0),
                                                        z.std(0, ddof=1) / np.sqrt(len(z)))))
    print(" ".join(f"{r:12.2f}" for r in np.sqrt((z**2).mean(0))) + "   (RMS)")


if __name__ == "__main__":
    main()
