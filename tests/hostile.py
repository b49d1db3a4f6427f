"""Generated misbehaving inputs for the hostile-input corpus (test_hostile_input.py): a
foreign FMU that crashes, aborts, exits, hangs, prints to stdout, logs several lines or
gives NaN in a chosen call, and archives that reach outside themselves or expand into far
more than they declare.

The FMU is our 4-storey structure FMU built from our sources into a test folder (so it is
not ours by :func:`rbrc_cosim.cosim.binding.built_here`) with a fault hook at the top of
every FMI function. The fault is chosen at run time by the environment variable
``RBRC_TEST_FAULT=MODE:CALL[:T]``: MODE one of segv, forksegv (after forking a process that keeps the FMU's files open),
abort, exit, hang, stdout, log, nan, inf (outputs -inf);
CALL the FMI function (fmi2DoStep, ...); T the model time from which it acts (default 0.5
s for the loop's calls, 0 for the others). ``RBRC_TEST_TRAP=CALL`` makes the FMU exit(9)
if CALL comes at all (a call FMI does not allow there)."""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

HOOK = r'''
#include <signal.h>
#include <stdio.h>
#include <unistd.h>
static int fault_mode(const char *call, double now) {
    const char *trap = getenv("RBRC_TEST_TRAP");      /* a call that must not come */
    if (trap && !strcmp(trap, call)) exit(9);
    const char *f = getenv("RBRC_TEST_FAULT");
    if (!f) return 0;
    const char *c = strchr(f, ':');
    if (!c) return 0;
    size_t n = strlen(call);
    if (strncmp(c + 1, call, n) != 0 || (c[1 + n] != '\0' && c[1 + n] != ':')) return 0;
    double from = c[1 + n] == ':' ? atof(c + 2 + n) : 0.5;
    int loop = !strcmp(call, "fmi2DoStep") || !strcmp(call, "fmi2GetReal")
               || !strcmp(call, "fmi2SetReal");
    if (loop && now < from - 1e-9) return 0;
    if (!strncmp(f, "segv:", 5)) { volatile int *p = NULL; *p = 1; }
    if (!strncmp(f, "forksegv:", 9)) {      /* a child that outlives us, holding our fds */
        int g = (int)fork();
        if (g == 0) { sleep(30); _exit(0); }
        const char *pf = getenv("RBRC_TEST_PIDFILE");
        if (pf) { FILE *o = fopen(pf, "w"); if (o) { fprintf(o, "%d\n", (int)g); fclose(o); } }
        volatile int *p = NULL; *p = 1;
    }
    if (!strncmp(f, "abort:", 6)) abort();
    if (!strncmp(f, "exit:", 5)) exit(3);
    if (!strncmp(f, "hang:", 5)) for (;;) sleep(1);
    if (!strncmp(f, "stdout:", 7)) { printf("an FMU's chatter on stdout\n"); return 0; }
    if (!strncmp(f, "log:", 4)) return 2;
    if (!strncmp(f, "nan:", 4)) return 3;
    if (!strncmp(f, "inf:", 4)) return 4;
    return 0;
}
#define FAULT(call, c) do { int fm_ = fault_mode(call, (c) ? ((Model *)(c))->time : 0.0); \
    if (fm_ == 2) { if (c) logmsg((Model *)(c), fmi2Error, "first line\nsecond line\r\n%s", \
                                  "third\tline"); return fmi2Error; } \
    nan_now = fm_ == 3 ? 1 : fm_ == 4 ? 2 : nan_now; } while (0)
static int nan_now = 0;
'''

_HEAD = re.compile(r"(FMI2_Export (fmi2Status|void|fmi2Component) (fmi2\w+)\(([^)]*)\)\s*\{)")


def hooked(text: str) -> str:
    """Every FMI function defined in ``text`` with the fault hook at its top."""
    def hook(m):
        head, kind, name, args = m.groups()
        if name in ("fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging"):
            return head
        comp = "c" if "fmi2Component c" in args else "NULL"
        if kind == "fmi2Component":          # fmi2Instantiate: nothing to return a status on
            return head + f' {{ int fm_ = fault_mode("{name}", 0.0); (void)fm_; }}'
        if kind == "void":
            return head + f' {{ int fm_ = fault_mode("{name}", {comp} ? ((Model *){comp})->time : 0.0); (void)fm_; }}'
        return head + f' FAULT("{name}", {comp});'
    return _HEAD.sub(hook, text)


def _edit(text: str) -> str:
    marker = "/* ---- FMI 2.0 "
    assert marker in text
    text = text.replace(marker, HOOK + "\n" + marker, 1)
    text = hooked(text)
    # nan mode: the outputs read after the fault's time are NaN
    get_end = "        else return fmi2Error;\n    }\n    return fmi2OK;\n}\n\nFMI2_Export fmi2Status fmi2SetReal"
    assert get_end in text
    text = text.replace(get_end, get_end.replace(
        "    return fmi2OK;\n}", "    if (nan_now) for (size_t i = 0; i < n; i++) "
        "if (vr[i] >= VR_Y0) value[i] = nan_now == 2 ? -INFINITY : NAN;\n    return fmi2OK;\n}", 1), 1)
    return text


def hostile_fmu(folder: Path) -> Path:
    """Build the fault-hooked 4-storey structure FMU (with AMD) into ``folder``."""
    import rbrc_cosim.fmu.build as build
    from rbrc_cosim.fmu.specs import shear_building_spec
    src = folder / "src"
    shutil.copytree(build.sources_dir(), src)
    core = src / "lti_fmu.c"
    core.write_text(_edit(core.read_text()))
    shared = src / "fmi2_instance.h"          # fmi2Instantiate, fmi2FreeInstance, …
    shared.write_text(hooked(shared.read_text()))
    original = build.sources_dir
    try:
        build.sources_dir = lambda: src
        build.content_hash.cache_clear()
        return build.build_fmu(shear_building_spec(4, True), folder / "fmu", use_cache=False)
    finally:
        build.sources_dir = original
        build.content_hash.cache_clear()


def rezip(source: Path, target: Path, rename=None, add: dict | None = None) -> Path:
    """A copy of an archive with entries renamed (``rename(name) -> name``) and added."""
    with zipfile.ZipFile(source) as a, zipfile.ZipFile(target, "w") as b:
        for info in a.infolist():
            name = rename(info.filename) if rename else info.filename
            b.writestr(name, a.read(info))
        for name, data in (add or {}).items():
            b.writestr(name, data)
    return target


def bomb(target: Path, name: str, size: int, base: Path | None = None) -> Path:
    """An archive (a copy of ``base``, if given) with an entry ``name`` of ``size`` zero
    bytes, compressed about 1000 to 1."""
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as b:
        if base is not None:
            with zipfile.ZipFile(base) as a:
                for info in a.infolist():
                    b.writestr(info.filename, a.read(info))
        with b.open(name, "w", force_zip64=True) as f:
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                f.write(chunk)
    return target
