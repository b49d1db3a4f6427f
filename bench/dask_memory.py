"""Dask workers and glibc's allocator: a small ambient-likelihood SBC (Example 1, C3) on a
2-worker LocalCluster, once with the workers started as Dask starts them by default
(MALLOC_TRIM_THRESHOLD_=65536, the baseline) and once as ``Executor`` starts them (the
variable unset), in the same run; prints wall time, the workers' CPU time in user and
kernel mode, their minor page faults, and the speed-up. The two results must be equal.

The baseline is made by exporting the variable in this process before the cluster starts:
spawned workers inherit it. CPU times and faults are the children's (``RUSAGE_CHILDREN``,
counted when the workers exit at the cluster's close).

    python bench/dask_memory.py [--replications 4] [--steps 300]
"""

import argparse
import os
import resource
import time

import numpy as np

from rbrc_cosim import load_problem
from rbrc_cosim.analysis.calibration import calibrate
from rbrc_cosim.designer.controller import Controller
from identification.settings import Emcee


def measure(problem, controller, replications, steps):
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    ds = calibrate(problem, controller, replications=replications, likelihood="ambient",
                   sampler=Emcee(steps=steps), seed=3, workers=2)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ds, wall, r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime, \
        r1.ru_minflt - r0.ru_minflt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--replications", type=int, default=4)
    ap.add_argument("--steps", type=int, default=300)
    a = ap.parse_args()
    problem = load_problem("four-storey")
    controller = Controller.of(problem, "C3")
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        raise SystemExit("unset MALLOC_TRIM_THRESHOLD_ first: this script sets it itself")
    out = {}
    for label, env in (("Dask's default (MALLOC_TRIM_THRESHOLD_=65536)", "65536"),
                       ("Executor (unset)", None)):
        if env is None:
            os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
        else:
            os.environ["MALLOC_TRIM_THRESHOLD_"] = env
        ds, wall, user, sys_, flt = measure(problem, controller, a.replications, a.steps)
        out[label] = (ds, wall)
        print(f"{label:48s} wall {wall:6.1f} s  workers: user {user:6.1f} s, kernel "
              f"{sys_:6.1f} s, {flt / 1e6:6.2f} M minor faults")
    (base, w0), (ours, w1) = out.values()
    same = all(np.array_equal(base[v].values, ours[v].values) for v in ("rank", "theta",
                                                                       "posterior_sd"))
    print(f"speed-up {w0 / w1:.2f}×; the same ranks, θ and posterior sd: {same}")


if __name__ == "__main__":
    main()
