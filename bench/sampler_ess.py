"""emcee against transitional MCMC on the same record: effective sample size per second.

The ESS of each parameter is measured the same way for both samplers, by repetition: R runs
of different seeds on one record, ESS = (posterior variance) / (variance of the R posterior
means), the pooled posterior variance over the runs. (emcee's own τ-based ESS is printed
beside it.) Run on a quiet machine:

    python bench/sampler_ess.py [--storeys 4] [--runs 5] [--steps 2000] [--samples 1000]

``--storeys 4``: Example 1 (C3's record, 8 parameters); N > 4: a generated N-storey bare
building with floor accelerometers (2N parameters).
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from identification.settings import sampler_named
from identification import identify
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.io.records import save_dataset
from rbrc_cosim.model.generate import ShearBuildingSpec, shear_building_toml
from rbrc_cosim.model.loading import load_problem, parse_problem
from rbrc_cosim.reliability.discrete import Layout


def record(storeys: int, folder: Path):
    if storeys == 4:
        p = load_problem("four-storey")
        ctl, case = Controller.of(p, "C3"), "controlled"
    else:
        p = parse_problem(shear_building_toml(ShearBuildingSpec(
            storeys, amd=False, sensor_kind="acceleration",
            sensor_floors=tuple(range(1, storeys + 1)))), f"bare{storeys}")
        ctl, case = Controller("none", Layout((), ()), np.zeros(0)), "uncontrolled"
    ds = simulate(p, ctl, "white", duration=20.0, seed=7, cases=(case,))
    return p, save_dataset(ds, folder / "run.nc"), case


def ess_by_repetition(runs) -> np.ndarray:
    means = np.array([r.posterior.to_array().values.reshape(len(r.posterior.data_vars), -1)
                      .mean(1) for r in runs])
    var = np.mean([r.posterior.to_array().values.reshape(len(r.posterior.data_vars), -1)
                   .var(1) for r in runs], 0)
    return var / means.var(0, ddof=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--storeys", type=int, default=4)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--walkers", type=int, default=None)
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        p, path, case = record(args.storeys, Path(tmp))
        walkers = args.walkers or max(32, 4 * len(p.uncertain))
        rows = {}
        for sampler in ("emcee", "tmcmc"):
            runs, secs = [], []
            for seed in range(args.runs):
                t = time.perf_counter()
                settings = sampler_named(sampler, walkers=walkers, steps=args.steps,
                                         samples=args.samples)
                runs.append(identify(p, path, case=case, sampler=settings, seed=seed))
                secs.append(time.perf_counter() - t)
            ess = ess_by_repetition(runs)
            rows[sampler] = (ess, float(np.mean(secs)), runs[0])
    print(f"{p.name}: {len(p.uncertain)} parameters, {args.runs} runs per sampler; emcee "
          f"{walkers} walkers × {args.steps} steps, TMCMC {args.samples} samples per stage")
    print(f"{'sampler':8s} {'s per run':>9s} {'median ESS':>10s} {'min ESS':>8s} "
          f"{'ESS/s (median)':>14s}   draws kept")
    for name, (ess, secs, r) in rows.items():
        n = r.posterior[p.uncertain[0]].size
        print(f"{name:8s} {secs:9.1f} {np.median(ess):10.0f} {ess.min():8.0f} "
              f"{np.median(ess) / secs:14.2f}   {n}")
    e_tau = [v["ess"] for v in rows["emcee"][2].to_dict()["parameters"].values()]
    print(f"emcee's own τ-based ESS (first run): median {np.median(e_tau):.0f}")
    r = rows["tmcmc"][2].chains
    print(f"TMCMC: {r.stages} stages, ln p(D) = {r.log_evidence:.3f} ± {r.log_evidence_se:.2g}")
    ratio = (np.median(rows["tmcmc"][0]) / rows["tmcmc"][1]) / (
        np.median(rows["emcee"][0]) / rows["emcee"][1])
    print(f"ESS/s ratio TMCMC / emcee: {ratio:.2f}")


if __name__ == "__main__":
    main()
