"""How the commands show their results: plain tables for a person, JSON for machines.
Every command's text is formatted here, from the result object its library call
returns."""

from __future__ import annotations

import json
import math

import click

from rbrc_cosim.model.units import G


def table(headers: list[str], rows: list[list], floatfmt: str = "{:.4g}") -> str:
    cells = [[h for h in headers]] + [
        [floatfmt.format(x) if isinstance(x, float) else str(x) for x in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                       enumerate(zip(r, widths))) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def finite(obj):
    """JSON has no inf/nan: they become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def emit(obj: dict, as_json: bool, text: str) -> None:
    if as_json:
        click.echo(json.dumps(finite(obj), indent=2))
    else:
        click.echo(text)


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def written(*paths) -> str:
    return "written: " + ", ".join(str(p) for p in paths if p)


# -- the designer -------------------------------------------------------------------------

def evaluation_text(r) -> str:
    """``rbrc evaluate`` (a ControllerEvaluation)."""
    c, ev = r.controller, r.conditional
    rows = [[k, v["sigma"], v["sigma_rate"], v["threshold"], v["crossing_rate"]]
            for k, v in r.quantities().items()]
    what = (f"state-space controller, {c.layout.n_state} state(s) of its own"
            if c.layout.dynamic else f"gains ({c.describes}): "
            f"{', '.join(f'{x:.4g}' for x in c.gains) or 'none'}")
    return (f"{r.problem.name} / {c.name}   {what}\n\n"
            + table(["quantity", "σ", "σ of rate", "threshold", "ν (1/s)"], rows)
            + f"\n\nstable: {'yes' if ev.stable else 'NO'} (spectral radius "
              f"{ev.spectral_radius:.6f})"
            + f"\nP(F|θ {r.theta.label}) = {r.pf_conditional:.4g}" + criterion_words(r.criterion)
            + (f"\nP(F|Θ) robust = {r.robust.pf:.4g}  (asymptotic, eq. 28)" if r.robust else "")
            + check_line(r.check) + _first_passage_lines(r))


def _first_passage_lines(r) -> str:
    """P(F|θ) by each first-passage route asked for."""
    says = {"rice": "Rice, Poisson out-crossings (eq. 24)",
            "vanmarcke": "Vanmarcke's clumping correction",
            "discrete": "exact first passage of the discrete loop"}
    out = ""
    for route, v in (r.first_passage or {}).items():
        if "se" not in v:
            value = f"{v['pf']:.4g}"
        elif v["pf"] > 0:
            value = f"{v['pf']:.4g} ± {v['se']:.2g} ({v['chains']} chains)"
        else:
            value = f"0 in {v['chains']} chains (< {3 / v['chains']:.2g} at 95 %)"
        out += f"\nP(F|θ {r.theta.label}) = {value}  ({says[route]})"
    return out


def classical_text(d, out: str | None) -> str:
    """``rbrc design --method lqg|h2`` (a ClassicalDesign)."""
    import numpy as np
    m = d.controller.layout.matrices
    rows = [[q.name, w] for q, w in zip(d.problem.quantities, d.weights.quantity)]
    rows.append(["ρ (command)", d.weights.command])
    rho = float(np.max(np.abs(np.linalg.eigvals(m.A)))) if m.order else 0.0
    return (f"{d.method.upper()} controller on {', '.join(d.controller.sensors)}: "
            f"{m.order} states (spectral radius {rho:.4f} on its own)\n\n"
            + table(["weight", "value"], rows)
            + f"\n\nP(F|Θ) = {d.pf:.4g}   (eq. 28; {d.seconds:.1f} s"
            + (f", {d.evaluations} designs tried" if d.tuned else "") + ")"
            + (f"\nP(F|Θ) = {d.sampled.pf:.4g} ± {d.sampled.se:.2g} by eq. (25) over the "
               f"tuning's prior draws, {100 * d.sampled.unstable:.3g} % of them unstable "
               "(what the weights minimise)" if d.sampled else "")
            + (f"\n{written(out)}" if out else ""))


def _gain_rows(d) -> list[list]:
    return [[lab, float(v)] for lab, v in zip(d.layout.labels(), d.gains)]


def design_text(d, out: str | None) -> str:
    """``rbrc design`` (a Design from the prior)."""
    rows = _gain_rows(d) + [[k, float(v)] for k, v in d.design_values.items()]
    point = d.to_dict()["design_point"]
    none = ("a state-space controller: no free gains (its matrices are given)"
            if d.layout.dynamic else "no free gains (passive)")
    route = (f"P(F|Θ) = {d.pf:.4g} (eq. 25 over {d.robust.n} {d.over}, c.o.v. "
             f"{d.robust.cov:.2g})" if d.robust.method == "average" else
             f"P(F|Θ) = {d.pf:.4g}") + criterion_words(d.criterion)
    where = ("\ndesign point θ*: " + ", ".join(f"{k} = {v:.4g}" for k, v in point.items())
             if point else "")
    return ((table(["gain", "value"], rows) if rows else none)
            + f"\n\n{route}   ({d.seconds:.1f} s, {len(d.history)} evaluations, "
              f"{d.starts} starts){where}" + sso_line(d.sso) + support_line(d.support)
            + check_line(d.check)
            + (f"\n{written(out)}" if out else ""))


def criterion_words(criterion: str) -> str:
    """The first passage a P(F) was taken by, where it is not the paper's (eq. 24)."""
    return "" if criterion == "rice" else " by Vanmarcke's first passage"


def sso_line(sso) -> str:
    """The stochastic subset search a design started from (empty when none)."""
    if not sso:
        return ""
    last = sso["stages"][-1]
    return (f"\nsubset search: {len(sso['stages'])} stages from |g| ≤ {sso['box']:g} s, "
            f"ended at " + ", ".join(f"{g:.4g}" for g in sso["centre"])
            + f" (Ĥ {last['H']:.2f}, box mean P {last['pf_box']:.3g}); then the sampling "
              "route")


def support_line(s) -> str:
    """The loop's stability over the support points the designer watched (empty when
    none were)."""
    if s is None:
        return ""
    if s.unstable:
        return (f"\nstability: UNSTABLE at {s.unstable} of {s.points} support points "
                f"(slowest decay {s.slowest_decay:.3g} /s)")
    return (f"\nstability: stable at all {s.points} support points (slowest decay "
            f"{s.slowest_decay:.3g} /s)")


def check_line(c) -> str:
    """The sampling check of a design's gains, one line (empty when none was made)."""
    if c is None:
        return ""
    verdict = ("agrees" if c.agrees else "DISAGREES" + (f" ({c.unstable} unstable)"
                                                         if c.unstable else ""))
    return (f"\nsampling check: {c.pf:.4g} ± {c.se:.2g} over {c.n} fresh {c.over} draws, "
            f"{c.unstable} unstable: {verdict}")


def redesign_text(d, out: str) -> str:
    """``rbrc redesign`` (a Design from posterior draws, or from a Gaussian fitted to
    them)."""
    if d.over == "posterior gaussian":
        point = d.to_dict()["design_point"]
        return (table(["gain", "value"], _gain_rows(d)) + f"\n\nP(F|D) = {d.pf:.4g}"
                f"{criterion_words(d.criterion)} (eq. 28 "
                f"over a Gaussian fitted to the posterior), {d.seconds:.1f} s, "
                f"{len(d.history)} evaluations\ndesign point θ*: "
                + ", ".join(f"{k} = {v:.4g}" for k, v in point.items())
                + support_line(d.support) + check_line(d.check)
                + "\n" + written(out))
    return (table(["gain", "value"], _gain_rows(d)) + f"\n\nP(F|D) = {d.pf:.4g}"
            f"{criterion_words(d.criterion)} (c.o.v. "
            f"{d.robust.cov:.2g}, {d.robust.n} posterior draws), {d.seconds:.1f} s"
            + support_line(d.support) + check_line(d.check) + "\n" + written(out))


# -- co-simulation ------------------------------------------------------------------------

def loop_line(loop, at_limit: float, plant_system: bool = False) -> str:
    """The verdict on the evaluation model's loop, and what a bounded unstable run means.
    With a ``[plant]`` system the linear loop is the problem's model, not the user's FMUs."""
    verdict = ("stable" if loop.stable else
               f"UNSTABLE, growing at {loop.frequency:.1f} Hz (a run that stays bounded is "
               "the command limit holding it in a limit cycle)")
    which = ("the problem's linear model in the loop (not the [plant] system's FMUs)"
             if plant_system else "the linear loop")
    return (f"{which} with the delay of {loop.delay:g} Δt: spectral radius "
            f"{loop.spectral_radius:.6f}, {verdict}; the command at its limit "
            f"{100 * at_limit:.1f} % of the time")


def run_text(r, out: str, rrd: str | None) -> str:
    """``rbrc simulate`` (a RunReport)."""
    rows = []
    for q in (q.name for q in r.problem.quantities):
        row = [q]
        for c in r.cases:
            v = r.cases[c][q]
            row += [v["sigma"] if v["sigma"] is not None else "-",
                    v["peak"] if v["peak"] is not None else "-"]
        rows.append(row)
    head = ["quantity"] + [f"{h} {c}" for c in r.cases for h in ("σ", "peak")]
    loop = (f"\n{loop_line(r.loop, r.at_limit, r.problem.plant is not None)}"
            if r.loop is not None else "")
    yielding = ""
    if r.hysteresis:
        hrows = [[f"storey {i + 1}"] + [r.hysteresis[c][k][i] for c in r.hysteresis
                                         for k in ("ductility", "residual_drift")]
                 for i in range(len(next(iter(r.hysteresis.values()))["ductility"]))]
        yielding = "\n\n" + table(["Bouc–Wen"] + [f"{h} {c}" for c in r.hysteresis for h in
                                                 ("ductility", "residual drift")], hrows)
    notes = "".join(f"\nnote: {n}" for n in r.notes)
    return (f"{r.problem.name} / {r.controller.name} ({r.controller.describes} gains), "
            f"{r.excitation}, {r.structure} structure, {r.duration:g} s{loop}{notes}\n\n"
            + table(head, rows) + yielding + "\n\n" + written(out, rrd))


# -- identification -----------------------------------------------------------------------

def posterior_table(summ: dict, actual: dict | None = None) -> str:
    heads = ["parameter", "mean", "sd", "2.5 %", "97.5 %", "τ", "ESS"] + (
        ["actual"] if actual else [])
    rows = [[n, v["mean"], v["sd"], v["q025"], v["q975"], v["tau"], v["ess"]]
            + ([actual[n]] if actual else []) for n, v in summ.items()]
    return table(heads, rows, floatfmt="{:.6g}")


def _with_sd(mean: float, sd: float) -> str:
    """``mean ± sd``, the mean to the sd's second significant digit."""
    digits = 4 if not sd > 0 else max(0, 1 - math.floor(math.log10(sd)))
    return f"{mean:.{digits}f} ± {sd:.2g}"


def identification_text(r, walkers: int, steps: int, out: str) -> str:
    """``rbrc identify`` (an Identification)."""
    d = r.to_dict()
    if d["sampler"] == "tmcmc":
        how = (f"TMCMC, {d['stages']} stages, last acceptance "
               f"{d['acceptance_fraction']:.2f}, {r.seconds:.1f} s\nlog evidence ln p(D) = "
               f"{d['log_evidence']:.4f} ± {d['log_evidence_se']:.2g}")
    else:
        how = (f"acceptance fraction {d['acceptance_fraction']:.2f}, {walkers} walkers × "
               f"{steps} steps, {r.seconds:.1f} s")
    f = d["frequencies"]
    hz = ""
    if f:
        hz = (f"identified frequencies (undamped, over {f['draws']} posterior draws): "
              + ", ".join(map(_with_sd, f["hz_mean"], f["hz_sd"])) + " Hz\n")
    return posterior_table(d["parameters"]) + f"\n\n{hz}{how}\n" + written(out)


def demo_text(r) -> str:
    """``rbrc demo`` (a DemoResult)."""
    names = list(next(iter(r.designs.values()))["sigma"])
    rows = [[f"{k} design", d["pf_actual"], d["pf_robust"]] + [d["sigma"][n] for n in names]
            + [d["elcentro_peak"]["drift_1"], d["elcentro_peak"]["fcn"] / G]
            for k, d in r.designs.items()]
    t1 = table(["", "P(F|θ act)", "P(F|Θ or D)"] + [f"σ {n}" for n in names]
               + ["El Centro peak drift_1", "peak fcn (g)"], rows)
    gains = "\n".join(f"  {k}: " + ", ".join(f"{g:.4g}" for g in d["gains"])
                      for k, d in r.designs.items())
    t2 = posterior_table(r.parameters, {n: v["actual"] for n, v in r.parameters.items()})
    return (f"Example 1, controller C3{' (quick)' if r.quick else ''}, seed {r.seed}\n\n"
            f"{t1}\n\ngains G_0, G_1, G_2 (x_4):\n{gains}\n\nposterior:\n{t2}\n\n"
            f"written: {r.files['nc']}, {r.files['rrd']}   ({r.seconds:.0f} s)")


# -- analyses -----------------------------------------------------------------------------

def validation_text(r, source: str, out: str) -> str:
    """``rbrc validate`` (a ValidationReport)."""
    f = r.figures
    rows = [["Monte Carlo first passage (co-simulation)", _num(f["pf_monte_carlo"]),
             _num(f["pf_monte_carlo_se"]), "1"],
            ["Rice, Poisson (eq. 24), mean over the θ draws", _num(f["pf_rice"]),
             _num(f["pf_rice_se"]), _num(f["ratio_rice"])],
            ["Vanmarcke's clumping correction", _num(f["pf_vanmarcke"]), "",
             _num(r.ratio("pf_vanmarcke"))],
            ["exact first passage of the discrete model", _num(f["pf_discrete"]),
             _num(f["pf_discrete_se"]), _num(r.ratio("pf_discrete"))],
            ["asymptotic robust P(F|Θ) (eq. 28)", _num(f["pf_asymptotic"]), "",
             _num(f["ratio_asymptotic"])]]
    if f["pf_sampling"] is not None:
        rows.append(["sampling estimator of P(F|Θ) (Lyapunov)", _num(f["pf_sampling"]),
                     f"c.o.v. {f['pf_sampling_cov']:.2g}", ""])
    qrows = [[q, v["pf_monte_carlo"], v["se"]] for q, v in f["quantities"].items()]
    return (f"{r.problem} / {r.controller.name} ({source} gains), {f['samples']} samples, "
            f"θ: {r.theta}, {f['diverged']} diverged\n\n"
            + table(["estimate", "P(F)", "s.e.", "ratio to MC"], rows)
            + "\n\nper quantity (Monte Carlo):\n" + table(["quantity", "P(F_i)", "s.e."], qrows)
            + "\n\n" + written(out))


def benchmark_text(r, segments: int) -> str:
    """``rbrc benchmark`` (a BenchmarkResult)."""
    J, st = r.criteria, r.stationary
    se = J["standard_errors"]
    rows = [[f"J{i}", J[f"J{i}"], f"± {se[f'J{i}']:.2g}" if f"J{i}" in se else "",
             st.get(f"J{i}", "")] + ([r.paper[i - 1]] if r.paper else []) for i in range(1, 11)]
    return (f"{r.problem} / {r.controller.name} ({r.controller.describes} gains), "
            f"{J['stochastic_duration']:g} s stochastic, stable: "
            f"{'yes' if J['stable'] else 'NO'}\n{loop_line(r.loop, J['command_at_limit'])}\n\n"
            + table(["criterion", "ours", "s.e.", "design model, stationary"]
                    + (["paper (Table V)"] if r.paper else []), rows)
            + f"\n\ns.e.: J1–J5's sampling error (jackknife over {segments} stretches of the "
            "record); J6–J10 are deterministic.\nstationary: J1–J5 from the design model's "
            "stationary covariance (eq. 20), without the evaluation model's extra dynamics.")


def calibration_text(r: dict, out: str, png: str | None) -> str:
    """``rbrc calibrate`` (its report)."""
    rows = [[n, v["chi2"], v["p_value"], v["coverage50"], v["coverage95"],
             f"{v['z_mean']:+.3f} ± {v['z_mean_se']:.3f}", v["z_rms"]]
            for n, v in r["parameters"].items()]
    return (table(["parameter", "χ² of ranks", "p-value", "in 50 % interval",
                   "in 95 % interval", "mean z", "RMS z"], rows)
            + f"\n\n{r['replications']} replications, ranks among {r['rank_draws']} thinned "
              f"draws on {r['bins']} bins (calibrated: p not small, coverages 0.50 and 0.95)"
              "\nz = (posterior mean − θ_r) / posterior sd (calibrated: mean z within ±2 s.e. "
              "of 0, RMS z near 1)"
            + f"\n{written(out, png)}")


def fragility_text(r: dict, out: str, png: str | None, rrd: str | None = None) -> str:
    """``rbrc fragility``: P(any quantity fails) per PGA and curve, and the lognormal fits."""
    curves = list(r["curves"])
    rows = [[a] + [r["curves"][c]["p_failure"][i] for c in curves]
            for i, a in enumerate(r["intensity"])]
    fits = [[c, v["median"], v["beta"], v["se_ln_median"], v["se_ln_beta"]]
            for c, v in r["curves"].items()]
    why = "".join(f"\n{c}: no fit, {v['no_fit']}" for c, v in r["curves"].items()
                  if v["no_fit"])
    return (f"{r['problem']}: {', '.join(r['records'])} scaled to each PGA, {r['samples']} "
            "θ draws each\n\n" + table(["PGA (g)"] + curves, rows) + "\n\n"
            + table(["curve", "median (g)", "β", "s.e. ln median", "s.e. ln β"], fits)
            + why + "\n\nlognormal P(F|a) = Φ(ln(a/median)/β), maximum likelihood on the "
            "runs' failures\n" + written(out, png, rrd))


def subset_text(r: dict, out: str) -> str:
    """``rbrc validate --method subset``."""
    rows = [[j, b, (r["acceptance"][j - 1] if 0 < j <= len(r["acceptance"]) else "-")]
            for j, b in enumerate(r["thresholds"])]
    return (f"{r['problem']} / {r['controller']}, θ {r['theta']}: subset simulation, "
            f"{r['per_level']} samples per level, {r['evaluations']} co-simulations, "
            f"{r['dimension']} standard normal inputs\n\n"
            + table(["level", "threshold of Y", "acceptance"], rows) + "\n\n"
            + f"P(F) = {r['pf']:.4g} (c.o.v. {r['cov']:.2f}); the designer's {r['designer_pf']:.4g}\n"
            + written(out))
