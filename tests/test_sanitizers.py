"""The sanitizer run of ``.ci/run`` can fail: an out-of-bounds write and a signed overflow
in C compiled as our C is compiled there end the process with the sanitizer's report.
Skipped outside that run (``RBRC_SANITIZE=1`` with the runtimes preloaded)."""

import os
import subprocess
import sys

import pytest

SANITIZED = os.environ.get("RBRC_SANITIZE", "") not in ("", "0") and \
    "libasan" in os.environ.get("LD_PRELOAD", "")

CANARY = r'''
#include <stdlib.h>
#include <limits.h>
__attribute__((visibility("default"))) int rbrc_canary(int which, int x) {
    if (which == 0) { int *p = malloc(4 * sizeof(int)); p[x] = 1; int r = p[0]; free(p); return r; }
    return x + INT_MAX;
}
'''


@pytest.mark.skipif(not SANITIZED, reason="only in .ci/run's sanitizer run")
@pytest.mark.parametrize("which, report", [(0, "AddressSanitizer: heap-buffer-overflow"),
                                           (1, "runtime error: signed integer overflow")])
def test_a_sanitizer_report_ends_the_process(which, report):
    code = ("import sys\nfrom rbrc_cosim.fmu.kernels import compiled_source\n"
            f"lib = compiled_source({CANARY!r}.encode(), 'canary.c', "
            "('-std=c99', '-O0', '-shared', '-fPIC'), 'the canary')\n"
            f"print(lib.rbrc_canary({which}, 4 if {which} == 0 else 1))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode != 0 and report in r.stderr, (r.returncode, r.stderr[-2000:])
