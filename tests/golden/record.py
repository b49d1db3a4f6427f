"""Record the pinned --json outputs: ``python -m tests.golden.record [NAME ...]`` (from the
checkout), the sampled numbers' Monte Carlo spread: ``python -m tests.golden.record
--spread`` (about 3 minutes: the identify case and the quick demo, each on
SPREAD_SEEDS other chains of the same record), and the spread over BLAS kernels of the
numbers that follow a design along a flat valley: ``python -m tests.golden.record
--kernels`` (the quick demo once per OpenBLAS kernel this CPU can run, about a minute).

Run only when a change of a --json output is intended, and say so in the commit. Recording
the identify case also writes golden/posterior.nc, the redesign case's fixed input."""
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from tests.golden_cases import (CASES, SPREAD_SEEDS, argv_of, kernel_numbers, normalise,
                                 sampled_numbers)

HERE = Path(__file__).parent


def run(argv, tmp):
    r = CliRunner().invoke(cli, argv_of(argv, tmp))
    if r.exit_code != 0:
        raise SystemExit(f"{argv[0]}: exit {r.exit_code}: {r.output}")
    return normalise(json.loads(r.stdout), tmp)


def demo(out: str, sampler_seed=None):
    from rbrc_cosim.demo import run_demo
    d = run_demo(out, quick=True, seed=0, quiet=True, sampler_seed=sampler_seed)
    return normalise(json.loads(json.dumps(d.to_dict())), out)


def write(name, obj):
    (HERE / f"{name}.json").write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")
    print(name, "recorded")


def main(names=None):
    with tempfile.TemporaryDirectory() as tmp:
        for name, argv in CASES:
            if name == "redesign" and (not names or "identify" in names):
                shutil.copyfile(Path(tmp) / "post.nc", HERE / "posterior.nc")
                print("posterior.nc recorded (the redesign case's input)")
            obj = run(argv, tmp)
            if not names or name in names:
                write(name, obj)
    if not names or "demo_quick" in names:
        with tempfile.TemporaryDirectory() as out:
            write("demo_quick", demo(out))


def _sd(samples: list[dict]) -> dict:
    values: dict = {}
    for s in samples:
        for path, v in s.items():
            values.setdefault(path, []).append(v)
    return {p: float(np.std(v, ddof=1)) for p, v in sorted(values.items())}


def spread():
    """The sd of every sampled number over SPREAD_SEEDS chains of other seeds."""
    seeds = list(range(101, 101 + SPREAD_SEEDS))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = []
        for name, argv in CASES:
            if name != "identify":
                run(argv, tmp)
                continue
            i = argv.index("--seed")
            for s in seeds:
                obj = run(argv[:i + 1] + [str(s)] + argv[i + 2:], tmp)
                runs.append(sampled_numbers(name, obj))
                print(f"identify, seed {s}", flush=True)
            out["identify"] = _sd(runs)
    runs = []
    for s in seeds:
        with tempfile.TemporaryDirectory() as d:
            runs.append(sampled_numbers("demo_quick", demo(d, s)))
        print(f"demo, sampler seed {s}", flush=True)
    out["demo_quick"] = _sd(runs)
    (HERE / "spread.json").write_text(json.dumps(
        {"about": f"sd of each sampled number over {SPREAD_SEEDS} chains of seeds "
                  f"{seeds[0]}-{seeds[-1]} on the same record (tests/golden/record.py "
                  "--spread); tests/golden_cases.py says how it is used",
         "seeds": seeds, "spread": out}, indent=1, sort_keys=True) + "\n")
    print("spread.json recorded")


# OpenBLAS's kernels for other x86-64 CPUs (OPENBLAS_CORETYPE); one this CPU cannot run
# (SkylakeX's AVX-512 on an AMD EPYC) ends in SIGILL and is left out, one it maps onto
# another (Zen onto Haswell) counted once
CORETYPES = ["Haswell", "SkylakeX", "Zen", "Sandybridge", "Nehalem", "Core2", "Prescott"]


def _kernel_demo():
    """(In a process of its own, OPENBLAS_CORETYPE set.) The kernel OpenBLAS chose and the
    quick demo's numbers that follow its prior design, as JSON on stdout."""
    from threadpoolctl import threadpool_info
    arch = sorted({i.get("architecture") or "?" for i in threadpool_info()
                   if i["internal_api"] == "openblas"})
    with tempfile.TemporaryDirectory() as d:
        numbers = kernel_numbers("demo_quick", demo(d))
    print(json.dumps({"architecture": "+".join(arch), "numbers": numbers}))


def kernels():
    """The sd of every number that follows a design along a flat valley (KERNEL) over
    the OpenBLAS kernels this CPU can run."""
    import os
    import subprocess
    runs = {}
    for ct in CORETYPES:
        r = subprocess.run([sys.executable, "-m", "tests.golden.record", "--kernel-demo"],
                           env=dict(os.environ, OPENBLAS_CORETYPE=ct), capture_output=True,
                           text=True)
        if r.returncode != 0:
            print(f"{ct}: not on this CPU (exit {r.returncode})", flush=True)
            continue
        got = json.loads(r.stdout.strip().splitlines()[-1])
        if got["architecture"] in runs:
            print(f"{ct}: OpenBLAS chose {got['architecture']} again", flush=True)
            continue
        runs[got["architecture"]] = got["numbers"]
        print(f"{ct}: {got['architecture']}", flush=True)
    if len(runs) < 3:
        raise SystemExit(f"only {len(runs)} distinct kernels on this CPU; 3 at least needed")
    (HERE / "kernels.json").write_text(json.dumps(
        {"about": f"sd of each number that follows a design along a flat valley over "
                  f"{len(runs)} OpenBLAS kernels on one machine (tests/golden/record.py "
                  "--kernels); tests/golden_cases.py says how it is used",
         "kernels": sorted(runs), "spread": {"demo_quick": _sd(list(runs.values()))}},
        indent=1, sort_keys=True) + "\n")
    print("kernels.json recorded")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args == ["--spread"]:
        spread()
    elif args == ["--kernels"]:
        kernels()
    elif args == ["--kernel-demo"]:
        _kernel_demo()
    else:
        main(args)
