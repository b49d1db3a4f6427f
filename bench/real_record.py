"""The real records of issue 24, identified at their own rate and resampled to another:

- ``nsmp1103``: the Great Western Savings building, Berkeley (USGS NSMP station 1103), in
  the M4.4 of 2018-01-04 (``tests/data/nsmp1103/README.md``): the 12-storey shear model
  (one stiffness scale s, modal ζ₁, ζ₂, ζ₃) from the basement, 4th-floor and roof
  accelerations, at 200 and 100 Hz;
- ``shaketable3``: a three-storey steel frame on a mini shake table under the Northridge
  record (``tests/data/shaketable3/README.md``): the generated bare 3-storey model (a
  stiffness and a dashpot per storey) from the table's and the floors' accelerations, at
  the sensors' 120 Hz and 60 Hz.

The other rate is the same CSV with a problem of the other Δt (the lab reader's polyphase
filter). For each error model, prints:

- each parameter at both rates, and their difference over the combined sd (the issue asks
  for one combined sd at most);
- the identified frequencies (the undamped modes of K(θ) over posterior draws) beside the
  record's response peaks (H₁, top sensor over the base, Welch);
- the posterior predictive check of each.

``--held`` replays the excitation as held over each step instead of as sampled (the
column mapping's ``excitation = "held"``): the half-step lag that the lab reader now takes
out.

    python bench/real_record.py [--record shaketable3] [--walkers 32] [--steps 600]
        [--sampler tmcmc --samples 400] [--problem frame-modal.toml] [--held] [--seed 0]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

import rbrc_cosim as r
from identification.settings import sampler_named
from identification.identify import identify
from identification.posterior import modal_frequencies, posterior_draws

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"


@dataclass(frozen=True)
class Record:
    folder: str
    csv: str
    problem: str
    rates: tuple[tuple[str, str], ...]      # (label, the problem's dt line) per rate
    models: tuple[str, ...]
    base: str                               # the CSV's columns for the response peaks
    top: str
    peak_band: tuple[float, float]
    nperseg: int

    @property
    def path(self) -> Path:
        return DATA / self.folder / self.csv


RECORDS = {
    "nsmp1103": Record("nsmp1103", "berkeley-2018.csv", "building.toml",
                       (("200 Hz", "dt = 0.005"), ("100 Hz", "dt = 0.01")),
                       ("white", "ar:2", "fft:0.5-8"), "base_171", "roof_171", (0.5, 8.0),
                       4096),
    "shaketable3": Record("shaketable3", "flexible-northridge.csv", "frame.toml",
                          (("120 Hz", "dt = 0.008333"), ("60 Hz", "dt = 0.016666")),
                          ("white", "ar:2", "fft:1-20"), "table", "floor_3", (1.0, 20.0),
                          2048),
}


def record_peaks(rec: Record) -> list[tuple[float, float, float]]:
    """(frequency, |H₁|, coherence) of the top-over-base transfer function's peaks."""
    head = rec.path.read_text().splitlines()[1].split(",")
    t = np.loadtxt(rec.path, delimiter=",", skiprows=2)
    base, top = t[:, head.index(rec.base)], t[:, head.index(rec.top)]
    fs = (len(t) - 1) / (t[-1, 0] - t[0, 0])
    f, pxy = signal.csd(base, top, fs=fs, nperseg=rec.nperseg)
    _, pxx = signal.welch(base, fs=fs, nperseg=rec.nperseg)
    _, pyy = signal.welch(top, fs=fs, nperseg=rec.nperseg)
    H, coh = np.abs(pxy / pxx), np.abs(pxy) ** 2 / (pxx * pyy)
    sel = np.flatnonzero((f >= rec.peak_band[0]) & (f <= rec.peak_band[1]))
    pk, _ = signal.find_peaks(H[sel], prominence=0.5)
    return [(float(f[sel][i]), float(H[sel][i]), float(coh[sel][i])) for i in pk]


def run(problem, path: Path, model: str, args) -> dict:
    t0 = time.perf_counter()
    sampler = sampler_named(args.sampler, walkers=args.walkers, steps=args.steps,
                            samples=args.samples)
    ident = identify(problem, path, error_model=model, sampler=sampler, seed=args.seed)
    post = ident.posterior
    names = list(problem.uncertain)
    theta = posterior_draws(post, names)
    f = modal_frequencies(problem, post)
    return {"mean": theta.mean(0), "sd": theta.std(0), "names": names,
            "f_mean": f.mean(0), "f_sd": f.std(0), "check": ident.predictive[0],
            "log_evidence": post.attrs.get("log_evidence"),
            "seconds": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", choices=sorted(RECORDS), default="nsmp1103")
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--sampler", choices=("emcee", "tmcmc"), default="emcee")
    ap.add_argument("--samples", type=int, default=400, help="tmcmc: samples per stage")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--models", help="comma-separated error models (default: the record's)")
    ap.add_argument("--problem", help="another problem file in the record's folder "
                    "(default: the record's own; e.g. frame-modal.toml)")
    ap.add_argument("--held", action="store_true",
                    help="replay the excitation as held over each step (the old replay)")
    args = ap.parse_args()
    rec = RECORDS[args.record]
    models = args.models.split(",") if args.models else list(rec.models)
    here = DATA / rec.folder
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / rec.csv
        shutil.copy(rec.path, path)
        mapping = here / (Path(rec.csv).stem + ".columns.toml")
        (tmp / mapping.name).write_text(('excitation = "held"\n' if args.held else "")
                                        + mapping.read_text())
        text = (here / (args.problem or rec.problem)).read_text()
        own = rec.rates[0][1]
        problems = {}
        for label, line in rec.rates:
            (tmp / f"{label}.toml").write_text(text.replace(own, line, 1))
            problems[label] = r.load_problem(tmp / f"{label}.toml")
        results = {(m, rate): run(p, path, m, args) for m in models
                   for rate, p in problems.items()}
    lo, hi = rec.peak_band
    print(f"{args.record} ({args.problem or rec.problem}): the record's {rec.top}/{rec.base} response peaks (Hz, |H1|, "
          f"coherence), {lo:g}-{hi:g} Hz:")
    print("  " + "; ".join(f"{f:.3f} ({h:.1f}, {c:.2f})" for f, h, c in record_peaks(rec)))
    how = (f"TMCMC, {args.samples} per stage" if args.sampler == "tmcmc" else
           f"{args.walkers} walkers x {args.steps} steps")
    print(f"\nidentified ({how}, seed {args.seed}; excitation "
          f"{'held' if args.held else 'sampled'}):")
    first = results[next(iter(results))]
    print(f"{'error model':<11} {'rate':<6} " + " ".join(f"{n:>17}" for n in first["names"])
          + "   f1, f2, f3 (Hz)")
    for (m, rate), x in results.items():
        cells = " ".join(f"{mu:>8.4g} ± {sd:<6.2g}" for mu, sd in zip(x["mean"], x["sd"]))
        fs = ", ".join(f"{mu:.3f} ± {sd:.2g}" for mu, sd in zip(x["f_mean"], x["f_sd"]))
        z = "" if x["log_evidence"] is None else f", ln Z {x['log_evidence']:.1f}"
        print(f"{m:<11} {rate:<6} {cells}   {fs}   ({x['seconds']:.0f} s{z})")
    (a_rate, _), (b_rate, _) = rec.rates
    print(f"\n{a_rate} against {b_rate}, (difference) / (combined sd):")
    for m in models:
        a, b = results[(m, a_rate)], results[(m, b_rate)]
        z = (a["mean"] - b["mean"]) / np.hypot(a["sd"], b["sd"])
        print(f"  {m:<11} " + ", ".join(f"{n} {v:+.2f}" for n, v in zip(a["names"], z)))
    print("\nposterior predictive check:")
    for (m, rate), x in results.items():
        c = x["check"]
        extra = (f", in-band power explained "
                 f"{', '.join(f'{v:.2f}' for v in c['band_power_explained'])}"
                 if "band_power_explained" in c else "")
        print(f"  {m:<11} {rate:<6} {'passed' if c['passed'] else 'FAILED'}: ρ(1) "
              f"{', '.join(f'{v:.2f}' for v in c['autocorrelation_lag1'])}; 95 % coverage "
              f"{', '.join(f'{v:.2f}' for v in c['coverage_95'])}{extra}")
        for w in c["warnings"]:
            print(f"      {w}")


if __name__ == "__main__":
    main()
