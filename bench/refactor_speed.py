"""A refactor's cost against the commit before it, in the same run (issue 43): design of
Example 1's C1–C4, identify of a 20 s white-noise record and a 60 s co-simulation, each
timed inside a fresh Python process (after its imports) of this checkout and of a git
worktree of the baseline commit, alternated, best of N. Target: no slower (ratio ≤ 1 at
the run-to-run noise, a few %).

    python bench/refactor_speed.py [--base REV] [--rounds N]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

JOB = r"""
import json, sys, time
import rbrc_cosim as r
from rbrc_cosim.parallel import computing
job, run = sys.argv[1], sys.argv[2]
p = r.load_problem("four-storey")
with computing():
    t = time.perf_counter()
    if job == "design":
        for c in ("C1", "C2", "C3", "C4"):
            r.design(p, c)
    elif job == "identify":
        import inspect
        if "steps" in inspect.signature(r.identify).parameters:   # a baseline before
            r.identify(p, run, seed=1, steps=600)                  # the settings objects
        else:
            from identification.settings import Emcee
            r.identify(p, run, seed=1, sampler=Emcee(steps=600))
    else:
        r.simulate(p, r.Controller.of(p, "C3"), "white", duration=60.0, seed=2)
    print(json.dumps(time.perf_counter() - t))
"""


def timed(source: Path, job: str, run: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(source))
    out = subprocess.run([sys.executable, "-c", JOB, job, str(run)], env=env, check=True,
                         capture_output=True, text=True, cwd=source).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", default="HEAD~1", help="the baseline commit")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rbrc-refactor-"))
    base = tmp / "base"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), a.base],
                   check=True, capture_output=True)
    try:
        rev = subprocess.run(["git", "-C", str(base), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip()
        run = tmp / "run.nc"
        subprocess.run([sys.executable, "-c", "import rbrc_cosim as r; from rbrc_cosim.io."
                        "records import save_dataset; p = r.load_problem('four-storey'); "
                        "save_dataset(r.simulate(p, r.Controller.of(p, 'C3'), 'white', "
                        f"duration=20.0, seed=0), r'{run}')"], check=True, cwd=ROOT)
        for source in (ROOT, base):            # the FMUs and kernels built, not timed
            timed(source, "cosim", run)
        print(f"best of {a.rounds}, alternated, each a fresh process, timed after its "
              f"imports (s); baseline {rev}")
        print(f"{'job':10s} {'this':>8s} {'base':>8s} {'ratio':>6s}")
        for job in ("design", "identify", "cosim"):
            ours, theirs = [], []
            for _ in range(a.rounds):
                ours.append(timed(ROOT, job, run))
                theirs.append(timed(base, job, run))
            print(f"{job:10s} {min(ours):8.2f} {min(theirs):8.2f} "
                  f"{min(ours) / min(theirs):6.2f}")
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                       capture_output=True)


if __name__ == "__main__":
    main()
