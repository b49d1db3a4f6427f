"""The real record of issue 24: the Great Western Savings building, Berkeley (USGS NSMP
station 1103), in the M4.4 of 2018-01-04 (``tests/data/nsmp1103/README.md``).

Identifies the 12-storey shear model (``building.toml``: one stiffness scale s, modal
damping ζ₁, ζ₂, ζ₃) from the basement, 4th-floor and roof accelerations, at the record's
own 200 Hz and resampled to 100 Hz (the same CSV, a problem with Δt = 0.01 s: the package's
polyphase filter), under each prediction-error model. Prints:

- s and ζ at both rates, and their difference over the combined sd (the issue asks for
  one combined sd at most);
- the identified frequencies (the undamped modes of K(θ) over posterior draws) beside the
  record's response peaks (H₁ = roof-over-base cross-spectrum, Welch, 4096-sample
  segments: 0.049 Hz apart);
- the posterior predictive check of each.

    python bench/real_record.py [--walkers 32] [--steps 600] [--seed 0]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import signal

import rbrc_cosim as r
from identification.identify import identify
from identification.posterior import draws, modal_frequencies

HERE = Path(__file__).resolve().parents[1] / "tests" / "data" / "nsmp1103"
RECORD = HERE / "berkeley-2018.csv"
MODELS = ("white", "ar:2", "fft:0.5-8")
PEAK_BAND = (0.5, 8.0)


def record_peaks(nperseg: int = 4096) -> list[tuple[float, float, float]]:
    """(frequency, |H₁|, coherence) of the roof-over-base transfer function's peaks."""
    head = RECORD.read_text().splitlines()[1].split(",")
    t = np.loadtxt(RECORD, delimiter=",", skiprows=2)
    base, roof = t[:, head.index("base_171")], t[:, head.index("roof_171")]
    fs = 1 / (t[1, 0] - t[0, 0])
    f, pxy = signal.csd(base, roof, fs=fs, nperseg=nperseg)
    _, pxx = signal.welch(base, fs=fs, nperseg=nperseg)
    _, pyy = signal.welch(roof, fs=fs, nperseg=nperseg)
    H, coh = np.abs(pxy / pxx), np.abs(pxy) ** 2 / (pxx * pyy)
    sel = np.flatnonzero((f >= PEAK_BAND[0]) & (f <= PEAK_BAND[1]))
    pk, _ = signal.find_peaks(H[sel], prominence=0.5)
    return [(float(f[sel][i]), float(H[sel][i]), float(coh[sel][i])) for i in pk]


def run(problem, model: str, args) -> dict:
    t0 = time.perf_counter()
    ident = identify(problem, RECORD, error_model=model, walkers=args.walkers,
                     steps=args.steps, seed=args.seed)
    post = ident.posterior
    names = list(problem.uncertain)
    theta = draws(post, names)
    f = modal_frequencies(problem, post)
    check = ident.predictive[0]
    return {"mean": theta.mean(0), "sd": theta.std(0), "names": names,
            "f_mean": f.mean(0), "f_sd": f.std(0), "check": check,
            "seconds": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--models", default=",".join(MODELS))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        text = (HERE / "building.toml").read_text()
        resampled = Path(tmp) / "building-100hz.toml"
        resampled.write_text(text.replace("dt = 0.005", "dt = 0.01", 1))
        problems = {"200 Hz": r.load_problem(HERE / "building.toml"),
                    "100 Hz": r.load_problem(resampled)}
        results = {(m, rate): run(p, m, args) for m in args.models.split(",")
                   for rate, p in problems.items()}
    peaks = record_peaks()
    print("the record's roof/base response peaks (Hz, |H1|, coherence), 0.5-8 Hz:")
    print("  " + "; ".join(f"{f:.3f} ({h:.1f}, {c:.2f})" for f, h, c in peaks))
    print(f"\nidentified ({args.walkers} walkers x {args.steps} steps, seed {args.seed}):")
    head = (f"{'error model':<11} {'rate':<6} " + " ".join(f"{n:>17}" for n in
            results[next(iter(results))]["names"]) + "   f1, f2, f3 (Hz)")
    print(head)
    for (m, rate), x in results.items():
        cells = " ".join(f"{mu:>8.4g} ± {sd:<6.2g}" for mu, sd in zip(x["mean"], x["sd"]))
        fs = ", ".join(f"{mu:.3f} ± {sd:.2g}" for mu, sd in zip(x["f_mean"], x["f_sd"]))
        print(f"{m:<11} {rate:<6} {cells}   {fs}   ({x['seconds']:.0f} s)")
    print("\n200 Hz against 100 Hz, (difference) / (combined sd):")
    for m in args.models.split(","):
        a, b = results[(m, "200 Hz")], results[(m, "100 Hz")]
        z = (a["mean"] - b["mean"]) / np.hypot(a["sd"], b["sd"])
        print(f"  {m:<11} " + ", ".join(f"{n} {v:+.2f}" for n, v in zip(a["names"], z)))
    print("\nposterior predictive check:")
    for (m, rate), x in results.items():
        c = x["check"]
        extra = (f", in-band power explained {', '.join(f'{v:.2f}' for v in c['band_power_explained'])}"
                 if "band_power_explained" in c else "")
        print(f"  {m:<11} {rate:<6} {'passed' if c['passed'] else 'FAILED'}: ρ(1) "
              f"{', '.join(f'{v:.2f}' for v in c['autocorrelation_lag1'])}; 95 % coverage "
              f"{', '.join(f'{v:.2f}' for v in c['coverage_95'])}{extra}")
        for w in c["warnings"]:
            print(f"      {w}")


if __name__ == "__main__":
    main()
