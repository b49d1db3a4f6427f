"""Co-simulation speed: µs per control step of the Example 1 closed loop (structure FMU,
actuator FMU and the controller C3) against a plain numpy loop of the exact discrete
closed-loop model, in the same run; the same plant written as a `[plant]` system of FMUs
(docs/examples/four-storey-system.toml.plant) stepped by the general master; and a 300 s
run at 1 kHz; and what isolation costs: the same run with the FMUs in a watched process
of their own (``[cosim] isolation = "always"``, the route a foreign FMU takes), per step
over a long run and per run over short ones (the fork and the result's transfer).

Targets: ≤ 1 µs per step for our own FMUs in-process (the general master's C loop),
≤ 10 µs per step through run_plant (plan included), ≤ 3× the numpy loop, 300 s at 1 kHz in under 5 s.
"""

import time

import numpy as np

from pathlib import Path

from rbrc_cosim import load_problem
from rbrc_cosim.cosim.master import run_system
from rbrc_cosim.cosim.system_plan import plan_system
from rbrc_cosim.cosim.run import run_plant
from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant
from rbrc_cosim.model.loading import builtin_text, parse_problem
from rbrc_cosim.reliability.discrete import Layout, zoh


def numpy_loop(problem, theta, layout, gains, ag, noise):
    plant = build_plant(problem, theta)
    d = zoh(plant, problem.dt)
    Ad, Bw, Bu = d.Ad, d.Bd[:, 0] / np.sqrt(problem.excitation.S0), d.Bcd[:, 0]
    L0 = np.vstack([plant.rows[s][0] for s in layout.sensors])
    G = layout.gain_matrices(gains)[:, 0, :]
    n_p = G.shape[0] - 1
    v = np.zeros(plant.n)
    hist = [np.zeros(layout.n_o)] * (n_p + 1)
    out = np.empty((len(ag), plant.n))
    zn = np.stack([noise[s] for s in layout.sensors], 1)
    for k in range(len(ag)):
        out[k] = v
        z = L0 @ v + zn[k]
        hist = [z] + hist[:-1]
        u = sum(G[p] @ hist[p] for p in range(n_p + 1))
        v = Ad @ v + Bw * ag[k] + Bu * u
    return out


def timed(problem, steps, rng):
    theta = parameter_values(problem, "actual")
    layout = Layout.of(problem, "C3")
    gains = np.array(problem.controller_config("C3").paper_gains)
    ag = rng.standard_normal(steps) * np.sqrt(2 * np.pi * problem.excitation.S0 / problem.dt)
    noise = {s.name: s.noise_std * rng.standard_normal(steps) for s in problem.sensors}
    ctl = Controller("C3", layout, gains)
    t = time.perf_counter()
    run_plant(problem, theta, "controlled", ctl, ag, noise)
    t_fmu = time.perf_counter() - t
    t = time.perf_counter()
    numpy_loop(problem, theta, layout, gains, ag, noise)
    t_np = time.perf_counter() - t
    return t_fmu, t_np, timed_system(problem, ctl, ag, noise)


SYSTEM = Path(__file__).resolve().parent.parent / "docs/examples/four-storey-system.toml.plant"


def timed_system(problem, ctl, ag, noise):
    """The general master on the same plant as a system of the same FMUs."""
    p = parse_problem(builtin_text("four-storey") + SYSTEM.read_text(), "system")
    p = p.model_copy(update={"dt": problem.dt})
    plan = plan_system(p, parameter_values(p, "actual"), p.dt)
    t = time.perf_counter()
    run_system(p, plan, ctl, ag, noise)
    return time.perf_counter() - t


def isolation_cost(problem, ctl, rng, steps=50_000, short=100, runs=20):
    """(µs/step in-process, µs/step isolated, ms/run in-process, ms/run isolated): the
    [plant] system of our FMUs run here and in a forked, watched child."""
    base = parse_problem(builtin_text("four-storey") + SYSTEM.read_text(), "system")
    out = []
    for n, repeat in ((steps, 3), (short, runs)):
        ag = rng.standard_normal(n) * np.sqrt(2 * np.pi * problem.excitation.S0 / problem.dt)
        noise = {s.name: s.noise_std * rng.standard_normal(n) for s in problem.sensors}
        row = []
        for mode in ("never", "always"):
            p = base.model_copy(update={"cosim": base.cosim.model_copy(
                update={"isolation": mode})})
            plan = plan_system(p, parameter_values(p, "actual"), p.dt)
            best = float("inf")
            for _ in range(repeat):
                t = time.perf_counter()
                run_system(p, plan, ctl, ag, noise)
                best = min(best, time.perf_counter() - t)
            row.append(best)
        out.append(row)
    (long_here, long_iso), (short_here, short_iso) = out
    return (long_here / steps * 1e6, long_iso / steps * 1e6, short_here * 1e3,
            short_iso * 1e3)


def main():
    rng = np.random.default_rng(0)
    problem = load_problem("four-storey")
    run_plant(problem, parameter_values(problem, "actual"), "controlled", None,  # build/cache
              np.zeros(10), {s.name: np.zeros(10) for s in problem.sensors})   # the FMUs
    steps = 50_000
    best = min((timed(problem, steps, rng) for _ in range(3)), key=lambda x: x[0])
    us_fmu, us_np = best[0] / steps * 1e6, best[1] / steps * 1e6
    us_sys = min(b[2] for b in (best,)) / steps * 1e6
    print(f"Example 1, controller C3, {steps} steps (best of 3):")
    print(f"  co-simulation (2 FMUs + controller): {us_fmu:6.2f} µs/step   (target ≤ 10)")
    print(f"  the same as a [plant] system:        {us_sys:6.2f} µs/step   (general master, "
          f"{us_sys / us_fmu:.2f}× the built-in loop)")
    print(f"  numpy exact discrete loop:           {us_np:6.2f} µs/step")
    print(f"  ratio:                               {us_fmu / us_np:6.2f}×        (target ≤ 3×)")
    here, iso, run_here, run_iso = isolation_cost(problem, Controller("C3", Layout.of(
        problem, "C3"), np.array(problem.controller_config("C3").paper_gains)), rng)
    print(f"  [plant] system, in-process:          {here:6.2f} µs/step   (target ≤ 1, our "
          "own FMUs)")
    print(f"  [plant] system, isolated process:    {iso:6.2f} µs/step   ({iso / here:.2f}×; "
          "a foreign FMU's route)")
    print(f"  a 100-step run, in-process/isolated: {run_here:6.2f} / {run_iso:.2f} ms/run "
          f"(isolation adds {run_iso - run_here:.2f} ms a run: fork, watch, result)")
    fast = problem.model_copy(update={"dt": 0.001})
    t_fmu, _, _ = timed(fast, 300_000, rng)
    print(f"  300 s at 1 kHz (300 000 steps):      {t_fmu:6.2f} s        (target < 5 s)")


if __name__ == "__main__":
    main()
