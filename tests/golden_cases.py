"""The CLI invocations whose ``--json`` output is pinned (tests/golden/*.json), and how an
output is compared with its golden.

Recorded before the package was reorganised into layers; re-recorded since only on purpose
(the commits say why). Each case is (name, argv); ``{tmp}`` is replaced by a scratch folder
(a case may use the files an earlier case wrote there) and ``{golden}`` by tests/golden.
Volatile fields (wall-clock seconds, the paths of written files) are dropped.

Two kinds of number, two kinds of tolerance:

- **Deterministic numbers** (designs, evaluations, co-simulation records, validation, the
  prior half of the demo, the MAP point): relative 1e-6. They move only with the rounding
  of another summation order (another BLAS kernel, 1e-12 and below; an optimiser that
  stops at its tolerance amplifies that to about 1e-8). The redesign case reads a fixed
  posterior, ``golden/posterior.nc`` (what the identify case wrote when it was recorded),
  so that the redesign is pinned deterministically too and not through the sampler.
- **Sampled numbers** (:data:`SAMPLED`: posterior means, sds, quantiles, τ, ESS, the
  acceptance fraction, and what is computed from the draws: the demo's posterior design
  and its evaluation). An MCMC chain amplifies last-bit differences of its log-posterior:
  on another CPU's BLAS kernels an accept/reject decision can flip, and from there the
  chain is another realisation. So each is compared at its own Monte Carlo error, measured:
  ``golden/spread.json`` holds the standard deviation ``s`` of each sampled number over
  :data:`SPREAD_SEEDS` chains of other seeds on the same record (``python -m
  tests.golden.record --spread``). Two independent chains differ by N(0, 2σ²); the
  tolerance is ``Z·√2·s`` with ``Z`` = :data:`Z`, which a fully decorrelated chain on
  another machine exceeds with probability about 1e-4 per number (``s`` from 12 chains is
  itself uncertain by about 20 %: that is why 5 and not 4). The spread is measured rather
  than taken from the chain's own τ because the identify case's chain (30 steps) is far
  too short for its τ (3 steps, against about 20 on long chains) to mean anything.
  Numbers inside sampled strings (the warnings' "τ up to 3 steps") are masked.
- **Numbers that follow a design along a flat valley** (:data:`KERNEL`: the quick demo's
  prior design, C3's three gains, and what is evaluated at them; not its P(F|Θ)). Its
  objective is flat along a valley to 1e-9 over 1e-5 of the gains; the optimiser stops
  where its gradient is below its tolerance, and with another BLAS kernel's rounding its
  path ends elsewhere in the valley (Haswell's kernels against those the golden was
  recorded with, an AMD EPYC, 2026-12-24: 1.4e-5 of the gains). Each is compared at its
  spread over OpenBLAS's own kernels for other CPUs, measured on one machine
  (``OPENBLAS_CORETYPE``; ``golden/kernels.json``, ``python -m tests.golden.record
  --kernels``): the tolerance is
  ``Z·√2·s`` with the standard deviation ``s`` over the kernels, at least the relative
  1e-6 of the deterministic numbers.
- **What the likelihood is** stays pinned: identify's MAP point θ* is deterministic (the
  L-BFGS-B search stops at |∇| < 1e-3 in standard coordinates, within 1e-3 posterior sd of
  the optimum), compared within :data:`MAP_SD` = 0.01 of each parameter's posterior sd; the
  log posterior there within :data:`MAP_NATS` (½ Σ (0.01)² over eight parameters is 4e-4
  nats). A 5 % change of one sensor's noise in the record moves them far outside that
  while its sampled summaries stay within their Monte Carlo error
  (``test_json_contract.py`` shows both).
"""

from __future__ import annotations

import fnmatch
import json
import re
from pathlib import Path

GOLDEN = Path(__file__).parent / "golden"
# predictive_check and frequencies: functions of the posterior draws, checked by their own
# tests (tests/test_error_models.py, tests/test_real_record.py), not pinned here
VOLATILE = {"seconds", "out", "rrd", "files", "predictive_check", "frequencies"}
Z = 5.0
SPREAD_SEEDS = 12
MAP_SD = 0.01
MAP_NATS = 1e-3
REL = 1e-6

CASES = [
    ("evaluate_c3", ["evaluate", "four-storey", "-c", "C3", "--json"]),
    ("evaluate_actual_given", ["evaluate", "four-storey", "-c", "C3", "--gains",
                               "1300,-2480,1240", "--theta", "actual", "--json"]),
    ("evaluate_amd_c2", ["evaluate", "amd-benchmark", "-c", "C2", "--json"]),
    ("design_c2", ["design", "four-storey", "-c", "C2", "--json", "--out", "{tmp}/c2.nc"]),
    ("evaluate_design", ["evaluate", "four-storey", "--design", "{tmp}/c2.nc", "--json"]),
    ("simulate_white", ["simulate", "four-storey", "--design", "{tmp}/c2.nc", "-e", "white",
                        "--duration", "3", "--seed", "4", "--out", "{tmp}/run.nc", "--json"]),
    ("simulate_amd", ["simulate", "amd-benchmark", "-c", "C2", "-e", "elcentro",
                      "--duration", "0.5", "--structure", "nominal", "--out", "{tmp}/amd.nc",
                      "--json"]),
    ("identify", ["identify", "{tmp}/run.nc", "--problem", "four-storey", "--walkers", "16",
                  "--steps", "40", "--seed", "1", "--out", "{tmp}/post.nc", "--json"]),
    ("redesign", ["redesign", "four-storey", "--posterior", "{golden}/posterior.nc", "-c",
                  "C2", "--draws", "8", "--out", "{tmp}/c2-post.nc", "--json"]),
    ("validate", ["validate", "four-storey", "-c", "C2", "--gains", "60", "--samples", "6",
                  "--duration", "2", "--warmup", "1", "--workers", "0",
                  "--lyapunov-samples", "50", "--out", "{tmp}/val.nc", "--json"]),
]

# the numbers that come from the sampler, per case (dotted paths, fnmatch patterns)
SAMPLED = {
    "identify": ["parameters.*", "acceptance_fraction", "warnings*"],
    "demo_quick": ["parameters.*.mean", "parameters.*.sd", "parameters.*.q0*",
                   "parameters.*.q9*", "parameters.*.tau", "parameters.*.ess",
                   "designs.posterior.*", "acceptance_fraction", "warnings*"],
}

# the numbers that follow a design's gains along a flat valley of its objective, per case
KERNEL = {
    "demo_quick": ["designs.prior.gains*", "designs.prior.pf_actual",
                   "designs.prior.sigma.*", "designs.prior.elcentro_peak.*"],
}


def argv_of(argv: list[str], tmp: str) -> list[str]:
    return [a.replace("{tmp}", tmp).replace("{golden}", str(GOLDEN)) for a in argv]


def normalise(obj, tmp: str = ""):
    """Drop the volatile fields, recursively; the scratch folder becomes ``{tmp}``."""
    if isinstance(obj, dict):
        return {k: normalise(v, tmp) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [normalise(v, tmp) for v in obj]
    if isinstance(obj, str) and tmp:
        return obj.replace(tmp, "{tmp}")
    return obj


def leaves(obj, path: str = ""):
    """(dotted path, value) of every number, string and bool in a parsed JSON object."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from leaves(v, f"{path}[{i}]")
    else:
        yield path, obj


def is_sampled(case: str, path: str) -> bool:
    return any(fnmatch.fnmatchcase(path, p) for p in SAMPLED.get(case, []))


def sampled_numbers(case: str, obj) -> dict:
    """{dotted path: value} of the sampled numbers in a case's output."""
    return {p: v for p, v in leaves(obj) if is_sampled(case, p) and isinstance(v, float)}


def follows_kernel(case: str, path: str) -> bool:
    return any(fnmatch.fnmatchcase(path, p) for p in KERNEL.get(case, []))


def kernel_numbers(case: str, obj) -> dict:
    """{dotted path: value} of the numbers that follow a design along a flat valley."""
    return {p: v for p, v in leaves(obj) if follows_kernel(case, p) and isinstance(v, float)}


def _mask(s: str) -> str:
    return re.sub(r"[0-9]+(\.[0-9]+)?", "#", s)


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def tolerance(case: str, path: str, golden: dict, spread: dict) -> tuple[float, float]:
    """(absolute, relative) tolerance of the number at ``path`` (see the module's text)."""
    if case == "identify" and path.startswith("map.theta."):
        name = path.rsplit(".", 1)[1]
        return MAP_SD * golden["parameters"][name]["sd"], REL
    if case == "identify" and path == "map.log_posterior":
        return MAP_NATS, REL
    if is_sampled(case, path):
        s = spread.get(case, {}).get(path)
        if s is None:
            raise KeyError(f"{case}: no measured spread for the sampled number {path}: "
                           "record it with python -m tests.golden.record --spread")
        return Z * 2 ** 0.5 * s, REL
    if follows_kernel(case, path):
        s = load_kernel_spread().get(case, {}).get(path)
        if s is None:
            raise KeyError(f"{case}: no measured kernel spread for {path}: record it with "
                           "python -m tests.golden.record --kernels")
        return Z * 2 ** 0.5 * s, REL
    return 0.0, REL


def _close(case, a, b, path, golden, spread) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        diffs = [f"{path}: keys {sorted(set(a) ^ set(b))} differ"] if set(a) != set(b) else []
        return diffs + [d for k in a if k in b
                        for d in _close(case, a[k], b[k], f"{path}.{k}" if path else k,
                                        golden, spread)]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b))
                for d in _close(case, x, y, f"{path}[{i}]", golden, spread)]
    if _number(a) and _number(b) and (isinstance(a, float) or isinstance(b, float)):
        atol, rel = tolerance(case, path, golden, spread)
        if abs(a - b) <= atol + rel * max(abs(a), abs(b)) + 1e-300:
            return []
        return [f"{case}.{path}: {a!r} != {b!r} (tolerance {atol + rel * abs(b):.3g})"]
    if isinstance(a, str) and isinstance(b, str) and is_sampled(case, path):
        if _mask(a) == _mask(b):
            return []
    elif a == b:
        return []
    return [f"{case}.{path}: {a!r} != {b!r}"]


def load_golden(name: str) -> dict:
    return json.loads((GOLDEN / f"{name}.json").read_text())


def load_spread() -> dict:
    path = GOLDEN / "spread.json"
    return json.loads(path.read_text())["spread"] if path.exists() else {}


def load_kernel_spread() -> dict:
    path = GOLDEN / "kernels.json"
    return json.loads(path.read_text())["spread"] if path.exists() else {}


def differences(name: str, obj, tmp: str = "") -> list[str]:
    """Where ``obj`` (a command's parsed --json output) departs from golden/NAME.json: the
    same keys and strings, numbers within their tolerance (:func:`tolerance`)."""
    golden = load_golden(name)
    got = json.loads(json.dumps(normalise(obj, tmp), sort_keys=True))
    return _close(name, got, golden, "", golden, load_spread())
