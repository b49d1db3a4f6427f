"""Long memories of eq. (12) (issue 41): Example 1's roof displacement with lags 0..N-1,
designed by each route of P(F|Θ) with continuation in the number of lags, every design
checked on 4000 fresh prior draws (plain Monte Carlo of eq. 25, unstable loops counted as
failures). The baseline in the same run: the 16-lag layout designed as the designer did
before continuation (three starts, eq. 28), and C3.

    python bench/long_memory.py [--lags 8,16,32] [--routes laplace,sampling] [--json]

Times are wall-clock seconds of one design in this process (BLAS on one thread), on a
quiet machine; the figures are the design's claim, the check's estimate ± s.e. and its
unstable draws.
"""

import argparse
import json
import time

import rbrc_cosim as r
from rbrc_cosim.designer.integral import routed
from rbrc_cosim.designer.optimiser import optimise_gains
from rbrc_cosim.designer.sampling_check import checked
from rbrc_cosim.parallel import computing


def row(name, route, d, seconds):
    c = d.check
    return {"controller": name, "route": route, "lags": len(d.layout.lags),
            "claimed": d.pf, "sampled": c.pf, "se": c.se, "unstable": c.unstable,
            "z": c.z, "seconds": seconds}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lags", default="8,16,32")
    ap.add_argument("--routes", default="laplace,sampling")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    p = r.load_problem("four-storey")
    rows = []
    with computing():
        t = time.perf_counter()
        d = r.design(p, "C3")
        rows.append(row("C3", "laplace", d, time.perf_counter() - t))
        t = time.perf_counter()
        d = checked(optimise_gains(p, "L16"), routed(p, "prior"), 4000, 0)
        rows.append(row("L16", "laplace, no continuation", d, time.perf_counter() - t))
        for n in a.lags.split(","):
            for route in a.routes.split(","):
                t = time.perf_counter()
                d = r.design(p, f"L{n}", integral=route, starts=3)
                rows.append(row(f"L{n}", route, d, time.perf_counter() - t))
                if not a.json:
                    print(f"  {rows[-1]['controller']} {route}: {rows[-1]['seconds']:.1f} s",
                          flush=True)
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    base = rows[0]
    print(f"{'controller':10s} {'route':26s} {'claimed':>9s} {'sampled ± s.e.':>20s} "
          f"{'unstable':>8s} {'z':>6s} {'s':>7s} {'P/P_C3':>7s} {'t/t_C3':>7s}")
    for x in rows:
        print(f"{x['controller']:10s} {x['route']:26s} {x['claimed']:9.3g} "
              f"{x['sampled']:10.3g} ± {x['se']:7.2g} {x['unstable']:8d} {x['z']:6.1f} "
              f"{x['seconds']:7.1f} {x['sampled'] / base['sampled']:7.3g} "
              f"{x['seconds'] / base['seconds']:7.1f}")


if __name__ == "__main__":
    main()
