"""The CLI's start: ``rbrc --version`` and ``rbrc example list`` against ``python -c
"import numpy"``, each the best of 7 runs in a fresh process (what every command and every
worker process pays). Target: within 3× of importing numpy."""

import shutil
import subprocess
import sys
import time


def best(argv, n=7):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    rbrc = shutil.which("rbrc") or sys.exit("rbrc is not on PATH (pip install .)")
    base = best([sys.executable, "-c", "import numpy"])
    print(f"python -c 'import numpy':  {base:6.3f} s")
    for args in (["--version"], ["example", "list"]):
        t = best([rbrc, *args])
        print(f"rbrc {' '.join(args):20s} {t:6.3f} s   {t / base:4.2f}× numpy   (target ≤ 3×)")


if __name__ == "__main__":
    main()
