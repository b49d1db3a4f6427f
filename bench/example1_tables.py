"""Example 1 (paper Tables I-III) in our model: the paper's gains and our optimal gains.

Prints, per controller, P(F|θ_nominal), P(F|θ_actual) and the robust P(F|Θ) (eq. 28) for
the paper's Table I gains and for our own design, beside Table II, and the stationary σ
of every quantity (to compare with Table III, which reports one 20 s record).
"""

import sys

import numpy as np

from rbrc_cosim import load_problem
from rbrc_cosim.designer.optimiser import design, robust_model
from rbrc_cosim.reliability.discrete import Layout

noise = float(sys.argv[1]) if len(sys.argv) > 1 else None
problem = load_problem("four-storey").with_noise_std(noise)
print(f"measurement noise std: {problem.sensors[0].noise_std:g} m on every displacement sensor")
paper = problem.paper["pf_robust"]
print(f"{'controller':10s} {'gains':8s} {'P(F|θnom)':>10s} {'P(F|θact)':>10s} {'P(F|Θ)':>9s} "
      f"{'Table II':>9s}   gains")
sig = {}
for c in ["passive", "C1", "C2", "C3", "C4"]:
    rm = robust_model(problem, Layout.of(problem, c))
    cond = rm.cond
    rows = []
    if c == "passive":
        rows.append(("-", np.zeros(0)))
    else:
        rows.append(("paper", np.array(problem.controller_config(c).paper_gains)))
        rows.append(("ours", design(problem, c).gains))
    for label, g in rows:
        ev = cond.evaluate(cond.family.nominal_theta(), g)
        act = cond.evaluate(cond.family.actual_theta(), g)
        rob = rm.laplace(g)
        sig[(c, label)] = ev.sigma
        print(f"{c:10s} {label:8s} {ev.pf:10.4g} {act.pf:10.4g} {rob.pf:9.4g} {paper[c]:9.4g}   "
              f"{np.round(g, 2).tolist()}")
print()
names = [q.name for q in problem.quantities]
print("stationary σ at the nominal θ (fcn in g):")
print(f"{'':18s}" + "".join(f"{n:>9s}" for n in names))
for (c, label), s in sig.items():
    s = s.copy()
    s[-1] /= 9.80665
    print(f"{c + ' ' + label:18s}" + "".join(f"{x:9.4f}" for x in s))
