"""``rbrc demo``: the whole loop of the paper on Example 1, with no other input.

1. design C3 from the prior (eq. 28);
2. co-simulate the actual structure (FMUs) under white-noise ground shaking with that
   design running, recording the measured excitation, the command and noisy floor
   displacements;
3. identify θ from that record (emcee, measured-excitation likelihood);
4. redesign C3 from the posterior (P(F|D) averaged over thinned posterior draws);
5. evaluate both designs on the actual structure (P(F|θ_actual), σ of each quantity) and
   in co-simulation under El Centro.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from identification import identify, summary
from rbrc_cosim.cosim.run import simulate
from rbrc_cosim.designer.optimiser import design
from rbrc_cosim.designer.record import design_dataset, gain_units
from rbrc_cosim.io.records import common_units, provenance, save_dataset, udunits
from rbrc_cosim.io.view import write_rrd
from rbrc_cosim.model.kinds import QUANTITY_KINDS
from rbrc_cosim.model.loading import load_problem
from rbrc_cosim.model.uncertainty import Posterior
from rbrc_cosim.reliability.conditional import ConditionalModel
from identification.settings import Emcee

CONTROLLER = "C3"


def _say(msg: str, quiet: bool):
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


@dataclass
class DemoResult:
    """What ``rbrc demo`` found: per design (prior, posterior) its gains, P(F|θ_actual),
    P(F|Θ) or P(F|D), σ on the actual structure and the El Centro peaks; the posterior's
    summary beside the actual values; the files written."""

    designs: dict
    parameters: dict
    acceptance_fraction: float
    warnings: list[str]
    files: dict
    seconds: float
    quick: bool
    seed: int

    def to_dict(self) -> dict:
        """The ``--json`` contract of ``rbrc demo``."""
        return dataclasses.asdict(self)


def run_demo(out_dir: str | Path = "rbrc-demo", *, quick: bool = False, seed: int = 0,
             quiet: bool = False, sampler_seed: int | None = None) -> DemoResult:
    """The whole loop; ``seed`` seeds every step, ``sampler_seed`` (default ``seed``) the
    MCMC chain alone (the same record and prior design, another chain: how the tests
    measure the Monte Carlo spread of what the chain gives)."""
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    nc = out_dir / "demo.nc"
    problem = load_problem("four-storey")
    cfg = ({"duration": 10.0, "walkers": 16, "steps": 400, "burn": 100, "n_draws": 40}
           if quick else
           {"duration": 20.0, "walkers": 32, "steps": 2000, "burn": 500, "n_draws": 200})

    _say(f"[1/5] robust design of {CONTROLLER} from the prior …", quiet)
    prior = design(problem, CONTROLLER, seed=seed)
    save_dataset(design_dataset(prior), nc, group="prior_design")

    _say(f"[2/5] co-simulating the actual structure, {cfg['duration']:g} s of white noise …", quiet)
    run = simulate(problem, prior.controller, "white", duration=cfg["duration"],
                   structure="actual", seed=seed)
    save_dataset(run, nc, group="run", mode="a")

    _say(f"[3/5] identifying θ: {cfg['walkers']} walkers × {cfg['steps']} steps …", quiet)
    sampler = Emcee(walkers=cfg["walkers"], steps=cfg["steps"], burn=cfg["burn"])
    ident = identify(problem, nc, group="run", sampler=sampler,
                     seed=seed if sampler_seed is None else sampler_seed,
                     show_progress=not quiet and sys.stderr.isatty())
    post, stats, chains = ident.posterior, ident.sample_stats, ident.chains
    save_dataset(post, nc, group="posterior", mode="a")
    save_dataset(stats, nc, group="sample_stats", mode="a")

    _say(f"[4/5] redesign of {CONTROLLER} from {cfg['n_draws']} posterior draws …", quiet)
    D = Posterior(post, "the demo's posterior").draws(problem, cfg["n_draws"])
    redesign = design(problem, CONTROLLER, theta=D, initial=prior.gains, seed=seed)
    save_dataset(design_dataset(redesign), nc, group="posterior_design", mode="a")

    _say("[5/5] evaluating both designs on the actual structure and under El Centro …", quiet)
    layout = prior.layout
    cond = ConditionalModel(problem, layout)
    names = [q.name for q in problem.quantities]
    designs = {"prior": prior, "posterior": redesign}
    ev = {k: cond.evaluate(cond.family.actual_theta(), d.gains) for k, d in designs.items()}
    quakes = {k: simulate(problem, d.controller, "elcentro", structure="actual",
                          seed=seed, cases=("controlled",) if k == "posterior" else
                          ("uncontrolled", "passive", "controlled"))
              for k, d in designs.items()}
    peaks = {k: [float(np.nanmax(np.abs(q[n].sel(case="controlled").values))) for n in names]
             for k, q in quakes.items()}
    evaluation = _evaluation(problem, designs, ev, peaks, layout, seed, quick)
    save_dataset(evaluation, nc, group="evaluation", mode="a")

    chain_ds = xr.Dataset({n: (("chain", "draw"), post[n].values) for n in problem.uncertain})
    write_rrd(out_dir / "demo.rrd", run, names, chains=chain_ds)

    summ = summary(post)
    actual = {n: problem.parameters[n].actual for n in problem.uncertain}
    return DemoResult(
        designs={k: {"gains": d.gains.tolist(), "pf_actual": ev[k].pf, "pf_robust": d.pf,
                     "sigma": dict(zip(names, ev[k].sigma.tolist())),
                     "elcentro_peak": dict(zip(names, peaks[k]))}
                 for k, d in designs.items()},
        parameters={n: {"mean": summ[n]["mean"], "sd": summ[n]["sd"], "q025": summ[n]["q025"],
                        "q975": summ[n]["q975"], "actual": actual[n], "tau": summ[n]["tau"],
                        "ess": summ[n]["ess"]} for n in problem.uncertain},
        acceptance_fraction=float(np.mean(chains.acceptance_fraction)),
        warnings=chains.warnings,
        files={"nc": str(nc), "rrd": str(out_dir / "demo.rrd")},
        seconds=time.perf_counter() - t0, quick=quick, seed=seed)


def _evaluation(problem, designs, ev, peaks, layout, seed, quick) -> xr.Dataset:
    """The demo's evaluation group: both designs on the actual structure and under El
    Centro."""
    names = [q.name for q in problem.quantities]
    units = [udunits(QUANTITY_KINDS[q.kind].unit) for q in problem.quantities]
    each = "; each quantity's unit: quantity_units"
    evaluation = xr.Dataset(
        {"pf_actual": (("design",), [ev[k].pf for k in designs],
                       {"long_name": "P(F|θ_actual), eq. (24)", "units": "1"}),
         "pf_robust": (("design",), [designs[k].pf for k in designs],
                       {"long_name": "P(F|Θ) (prior, eq. 28) or P(F|D) (posterior average)",
                        "units": "1"}),
         "sigma": (("design", "quantity"), np.array([ev[k].sigma for k in designs]),
                   {"long_name": "stationary σ on the actual structure" + each,
                    **common_units(units)}),
         "elcentro_peak": (("design", "quantity"), np.array([peaks[k] for k in designs]),
                           {"long_name": "peak under El Centro NS (co-simulation)" + each,
                            **common_units(units)}),
         "gains": (("design", "gain"), np.array([designs[k].gains for k in designs]),
                   {"long_name": "the free gains of eq. (12)",
                    **gain_units(problem, layout.sensors)})},
        coords={"design": list(designs), "quantity": names, "gain": layout.labels(),
                "quantity_units": ("quantity", units)},
        attrs=provenance(kind="evaluation", problem=problem.name, controller=CONTROLLER,
                         seed=seed, quick=int(quick)))
    return evaluation
