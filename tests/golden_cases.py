"""The CLI invocations whose ``--json`` output is pinned (tests/golden/*.json): recorded
before the package was reorganised into layers, compared by test_json_contract.py.

Re-recorded once since, when the θ gradient became one reverse pass (2026-12-15): the
routes agree to 1e-11, the designed gains moved by 1e-7 and what depends on them by at
most 3e-5, except the MCMC chains, which amplify any change in the last digits of their
data (the demo's effective sample sizes moved by up to 25 %).

Each case is (name, argv); ``{tmp}`` is replaced by a scratch folder, and a case may use
the files an earlier case wrote there. Volatile fields (wall-clock seconds, the paths of
written files) are dropped before comparing.
"""

VOLATILE = {"seconds", "out", "rrd", "files"}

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
    ("redesign", ["redesign", "four-storey", "--posterior", "{tmp}/post.nc", "-c", "C2",
                  "--draws", "8", "--out", "{tmp}/c2-post.nc", "--json"]),
    ("validate", ["validate", "four-storey", "-c", "C2", "--gains", "60", "--samples", "6",
                  "--duration", "2", "--warmup", "1", "--workers", "0",
                  "--lyapunov-samples", "50", "--out", "{tmp}/val.nc", "--json"]),
]


def normalise(obj, tmp: str = ""):
    """Drop the volatile fields, recursively; the scratch folder becomes ``{tmp}``."""
    if isinstance(obj, dict):
        return {k: normalise(v, tmp) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [normalise(v, tmp) for v in obj]
    if isinstance(obj, str) and tmp:
        return obj.replace(tmp, "{tmp}")
    return obj


def _close(a, b, path: str, rel: float) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        diffs = [f"{path}: keys {sorted(set(a) ^ set(b))} differ"] if set(a) != set(b) else []
        return diffs + [d for k in a if k in b for d in _close(a[k], b[k], f"{path}.{k}", rel)]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _close(x, y, f"{path}[{i}]", rel)]
    if isinstance(a, float) or isinstance(b, float):
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(
                a, bool) and abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-300:
            return []
    elif a == b:
        return []
    return [f"{path}: {a!r} != {b!r}"]


def differences(name: str, obj, tmp: str = "", rel: float = 1e-6) -> list[str]:
    """Where ``obj`` (a command's parsed --json output) departs from golden/NAME.json:
    the same keys and strings, numbers within ``rel`` (floating-point reordering only)."""
    import json
    from pathlib import Path
    golden = json.loads((Path(__file__).parent / "golden" / f"{name}.json").read_text())
    return _close(json.loads(json.dumps(normalise(obj, tmp), sort_keys=True)), golden, name, rel)
