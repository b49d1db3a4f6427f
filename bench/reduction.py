"""Modal reduction of a large linear structure (issue 23): a 33-storey, two-bay plane
moment frame (297 DOFs, 99 with mass, columns in 6 substructures θ_1..θ_6 with 10 %
priors; `tests/frames.py`) designed on its first 12 modes, then checked on the whole model.

Prints, each from the command line as a user runs it (wall clock, this machine):
- `rbrc evaluate` of one gain vector on the reduced and on the whole model: the baseline
  is the whole model, in the same run, and the ratio is printed;
- `rbrc design` of C3 (roof displacement at lags 0, 1, 2) on the reduced model (target
  ≤ 60 s);
- that design's P(F|Θ) by eq. (28) on the reduced and on the whole model;
- with --samples N, `rbrc validate` of the design: N co-simulations of the *whole* model
  with θ from the prior, whose Monte Carlo P(F) (± s.e.) is the judge of both.

    python bench/reduction.py [--modes 12] [--samples 400] [--workers 2]
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.frames import frame, problem_text  # noqa: E402


def rbrc(*args):
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", *map(str, args), "--json"],
                       capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"rbrc {' '.join(map(str, args))} failed: {p.stderr.strip()}")
    return time.perf_counter() - t, json.loads(p.stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", type=int, default=12)
    ap.add_argument("--samples", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--s0", type=float, default=5e-4)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        fr = frame(33, 2, groups=6)
        fr.save(d / "frame.npz")
        c3 = '\n[controllers.C3]\nsensors = ["roof"]\nlags = [0, 1, 2]\n'
        # a command of 1 is 100 kN (the AMD is 1 % of the frame's 2000 t)
        unit = ("force_per_command = 1000.0", "force_per_command = 1.0e5")
        (d / "full.toml").write_text(problem_text(fr, s0=a.s0, extra=c3).replace(*unit))
        (d / "red.toml").write_text(problem_text(fr, s0=a.s0, extra=c3,
                                                 reduction=f"{{modes = {a.modes}}}"
                                                 ).replace(*unit))
        print(f"frame: {len(fr.labels)} DOFs, {int((fr.M.diagonal() > 0).sum())} with mass, "
              f"6 uncertain θ; reduced to {a.modes} modes")
        g0 = "20,-10,-10"
        t_red, e_red = rbrc("evaluate", d / "red.toml", "-c", "C3", "--gains", g0)
        t_full, e_full = rbrc("evaluate", d / "full.toml", "-c", "C3", "--gains", g0)
        print(f"evaluate (gains {g0}):  reduced {t_red:6.1f} s  P(F|Θ) = {e_red['pf_robust']:.4g}"
              f"   whole {t_full:6.1f} s  P(F|Θ) = {e_full['pf_robust']:.4g}"
              f"   ratio {t_full / t_red:.1f}x")
        t_des, des = rbrc("design", d / "red.toml", "-c", "C3", "--out", d / "c3.nc")
        gains = [g for row in des["gains"] for g in row]
        print(f"design C3 on the reduced model: {t_des:.1f} s (target ≤ 60 s), gains "
              f"{[round(g, 2) for g in gains]}, P(F|Θ) = {des['pf_robust']:.4g}")
        _, on_full = rbrc("evaluate", d / "full.toml", "-c", "C3", "--gains",
                          ",".join(repr(g) for g in gains))
        print(f"the design on the whole model (eq. 28): P(F|Θ) = {on_full['pf_robust']:.4g}, "
              f"P(F|θ nominal) = {on_full['pf_conditional']:.4g}")
        if a.samples:
            t_val, val = rbrc("validate", d / "red.toml", "--design", d / "c3.nc", "--samples",
                              a.samples, "--workers", a.workers, "--out", d / "val.nc")
            keys = {k: val[k] for k in val if k.startswith("pf")}
            print(f"validate ({a.samples} co-simulations of the whole model, {t_val:.0f} s): "
                  + ", ".join(f"{k} = {v:.4g}" for k, v in keys.items()
                              if isinstance(v, (int, float))))


if __name__ == "__main__":
    main()
