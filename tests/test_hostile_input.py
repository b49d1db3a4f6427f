"""The hostile-input corpus (issue 26): foreign FMUs that crash, abort, exit, hang, chatter
or give NaN in each FMI call; archives that reach outside themselves or expand far beyond
their size; outputs over special files; options beyond any sane cost; lab files with a
BOM, wrong units or ragged channels; full disks and signals.

Each case asserts, through the CLI as a user meets it: the exit code, one line on stderr
naming what was wrong, no traceback, no process or temporary file left behind, the
previous output intact, nothing written outside. The misbehaving files are generated
(:mod:`tests.hostile`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from tests.hostile import hostile_fmu

PREVIOUS = b"the previous output, which a failed run must leave as it was"
CALLS = ("fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
         "fmi2ExitInitializationMode", "fmi2SetReal", "fmi2GetReal", "fmi2DoStep",
         "fmi2Terminate", "fmi2FreeInstance")
HOW = {"segv": "SIGSEGV", "abort": "SIGABRT", "exit": "exit code 3",
       "hang": "did not return from"}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return hostile_fmu(tmp_path_factory.mktemp("hostile"))


def children() -> set[int]:
    """This process's child processes (Linux)."""
    out = set()
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        text = (task / "children").read_text().split()
        out |= {int(p) for p in text}
    return out


def temporary(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def fails_cleanly(r, *words, code=2) -> str:
    """The one error line of a result, after checking the code, one line, no traceback."""
    out = r.stderr
    assert r.exit_code == code, (r.exit_code, out, r.stdout)
    assert "Traceback" not in out and "Traceback" not in r.stdout, out
    from rbrc_cosim.cli.app import is_progress_line
    lines = [x for x in out.splitlines() if x.strip() and not is_progress_line(x)]
    assert len(lines) == 1 and lines[0].startswith("error: "), out
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def simulate(fmu: Path, out: Path, fault: str | None, *extra, monkeypatch=None):
    if fault is None:
        monkeypatch.delenv("RBRC_TEST_FAULT", raising=False)
    else:
        monkeypatch.setenv("RBRC_TEST_FAULT", fault)
    return CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                    "--duration", "1", "--structure-fmu", str(fmu),
                                    "--out", str(out), *extra])


# -- a foreign FMU that takes its process down, in every call ----------------------------

@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("mode", ["segv", "abort", "exit", "hang"])
def test_a_foreign_fmu_that_crashes_exits_or_hangs_is_one_line(fmu, tmp_path, monkeypatch,
                                                                mode, call):
    out = tmp_path / "r.nc"
    out.write_bytes(PREVIOUS)
    before = children()
    r = simulate(fmu, out, f"{mode}:{call}", "--fmu-timeout", "0.3", monkeypatch=monkeypatch)
    line = fails_cleanly(r, str(fmu), "instance 'structure'", call, HOW[mode])
    if call in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal"):
        assert "t = 0.5 s" in line, line                 # the time of the call
    assert out.read_bytes() == PREVIOUS
    assert temporary(tmp_path) == []
    assert children() <= before                          # the child was reaped


@pytest.mark.parametrize("fault, status", [("segv:fmi2DoStep", "SIGSEGV"),
                                           ("exit:fmi2DoStep", "exit 3"),
                                           ("hang:fmi2DoStep", "timeout"),
                                           ("log:fmi2DoStep", "fmi2Error")])
def test_an_fmu_error_carries_its_fields(fmu, monkeypatch, fault, status):
    """For a program, FmuError says in fields what its message says: the FMU's file, the
    instance, the call, the status and the model time."""
    import rbrc_cosim as r
    from rbrc_cosim.cosim.binding import FmuError
    monkeypatch.setenv("RBRC_TEST_FAULT", fault)
    p = r.load_problem("four-storey")
    cosim = p.cosim.model_copy(update={"fmu_timeout": 0.3})
    p = p.model_copy(update={"cosim": cosim})
    with pytest.raises(FmuError) as e:
        r.simulate(p, r.Controller.of(p, "C3"), "white", duration=1.0,
                   fmus={"structure": str(fmu)}, cases=("controlled",))
    f = e.value.fields()
    assert f["fmu"] == str(fmu) and f["instance"] == "structure", f
    assert f["call"] == "fmi2DoStep" and f["status"] == status, f
    assert f["time"] == pytest.approx(0.5), f


def test_a_crash_prints_no_fault_handler_dump(fmu, tmp_path, monkeypatch):
    """With Python's fault handler on (PYTHONFAULTHANDLER=1, or pytest's) the isolated
    child printed "Fatal Python error: Segmentation fault" and 170 module names on the
    command's stderr before the one line."""
    monkeypatch.setenv("PYTHONFAULTHANDLER", "1")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code, out, err = rbrc(["simulate", "four-storey", "-c", "C3", "-e", "white",
                           "--duration", "1", "--structure-fmu", str(fmu),
                           "--out", str(tmp_path / "r.nc")], tmp, "segv:fmi2DoStep")
    assert code == 2 and "SIGSEGV" in one_line(err), err


def test_a_crash_whose_grandchild_holds_the_pipe_still_ends(fmu, tmp_path, monkeypatch):
    """The FMU forks a process that sleeps 30 s with the FMU's files open, then crashes:
    the command does not wait for the grandchild (the pipe stays open), but ends at once."""
    import time
    monkeypatch.setenv("RBRC_TEST_PIDFILE", str(tmp_path / "grandchild"))
    t0 = time.perf_counter()
    r = simulate(fmu, tmp_path / "r.nc", "forksegv:fmi2DoStep", monkeypatch=monkeypatch)
    fails_cleanly(r, "SIGSEGV", "fmi2DoStep")
    assert time.perf_counter() - t0 < 20
    grandchild = int((tmp_path / "grandchild").read_text())
    for _ in range(50):                     # killed with the child's process group
        if not Path(f"/proc/{grandchild}").exists() or \
                Path(f"/proc/{grandchild}/stat").read_text().split()[2] == "Z":
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"the FMU's own process {grandchild} outlived the command")


def test_an_fmu_printing_to_stdout_does_not_break_json(fmu, tmp_path, monkeypatch, capfd):
    r = simulate(fmu, tmp_path / "r.nc", "stdout:fmi2DoStep", "--json",
                 monkeypatch=monkeypatch)
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["cases"]
    assert "chatter" in capfd.readouterr().err          # the FMU's lines went to stderr


def test_a_multi_line_fmu_log_stays_one_line(fmu, tmp_path, monkeypatch):
    r = simulate(fmu, tmp_path / "r.nc", "log:fmi2DoStep", monkeypatch=monkeypatch)
    fails_cleanly(r, "fmi2Error", "first line second line third line")


@pytest.mark.parametrize("fault, value", [("nan", "nan"), ("inf", "-inf")])
def test_a_foreign_fmus_non_finite_output_is_named(fmu, tmp_path, monkeypatch, fault, value):
    """The FMU, the variable and the time, never the excitation."""
    r = simulate(fmu, tmp_path / "r.nc", f"{fault}:fmi2DoStep", monkeypatch=monkeypatch)
    fails_cleanly(r, str(fmu), f"gave {value} for its output 'x_1'", "t = 0.51 s")
    assert "far too strong" not in r.stderr and "excitation" not in r.stderr


def test_the_foreign_fmu_runs_as_ours_does_when_it_behaves(fmu, tmp_path, monkeypatch):
    """Isolation changes where the run happens, not its numbers: the same FMU in-process
    (``[cosim] isolation = "never"`` is what the library does for ours) gives the same
    record to the bit."""
    from rbrc_cosim.cosim.run import simulate as run_simulation
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.loading import load_problem
    monkeypatch.delenv("RBRC_TEST_FAULT", raising=False)
    problem = load_problem("four-storey")
    ctl = Controller.of(problem, "C3")
    runs = {}
    for mode in ("always", "never"):
        p = problem.model_copy(update={"cosim": problem.cosim.model_copy(
            update={"isolation": mode})})
        ds = run_simulation(p, ctl, "white", duration=2.0, fmus={"structure": str(fmu)},
                            seed=3)
        runs[mode] = ds
    for v in ("drift_1", "command", "stroke"):
        assert np.array_equal(runs["always"][v].values, runs["never"][v].values,
                              equal_nan=True), v


# -- whole commands in processes of their own: TMPDIR, children and signals --------------

def system_problem(folder: Path, fmu: Path) -> Path:
    """Example 1 as a [plant] system whose building is the hostile FMU."""
    from rbrc_cosim.model.loading import builtin_text
    plant = (Path(__file__).parents[1] / "docs/examples/four-storey-system.toml.plant"
             ).read_text().replace("builtin:ShearBuildingAMD_N4", str(fmu))
    path = folder / "system.toml"
    path.write_text(builtin_text("four-storey") + "\n" + plant)
    return path


def interruptible():
    """In the child before exec: SIGINT as a terminal's process has it. A test run from a
    background job inherits SIGINT ignored, and Python then installs no KeyboardInterrupt
    handler: every Ctrl-C test failed so."""
    import signal as sig
    sig.signal(sig.SIGINT, sig.SIG_DFL)


def rbrc(args, tmp: Path, fault: str | None = None, signal_after: float | None = None,
         signum=None, timeout: float = 120.0, prelude: str = ""):
    """``rbrc ARGS`` in a session of its own with TMPDIR=tmp; with ``signal_after``, the
    signal is sent to its whole process group (as a terminal's Ctrl-C is) that many
    seconds after it starts; ``prelude``, Python run before the CLI in its process.
    Returns (exit code, stdout, stderr)."""
    import signal as sig
    import subprocess
    import sys
    import time
    env = dict(os.environ, TMPDIR=str(tmp))
    env.pop("RBRC_TEST_FAULT", None)
    if fault:
        env["RBRC_TEST_FAULT"] = fault
    start = (["-c", f"{prelude}\nfrom rbrc_cosim.cli import main\nmain()"] if prelude else
             ["-m", "rbrc_cosim.cli"])
    p = subprocess.Popen([sys.executable, *start, *args], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=interruptible)
    if signal_after is not None:
        time.sleep(signal_after)
        os.killpg(p.pid, signum or sig.SIGINT)
    try:
        out, err = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, sig.SIGKILL)
    for _ in range(100):                  # nothing of the group lives on (a worker that
        try:                              # ended with the command is reaped by init)
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("a process of the command outlived it by 10 s")
    return p.returncode, out, err


def one_line(err: str) -> str:
    """The one line a failed command ends in; the progress lines a long command prints
    before it on a stderr that is not a terminal (every 5 s) are not messages."""
    from rbrc_cosim.cli.app import is_progress_line
    lines = [x for x in err.splitlines() if x.strip() and not is_progress_line(x)]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.slow
def test_validate_on_two_workers_with_a_segfaulting_fmu_ends(fmu, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    problem = system_problem(tmp_path, fmu)
    code, out, err = rbrc(["validate", str(problem), "-c", "C3", "--samples", "8",
                           "--duration", "2", "--warmup", "1", "--workers", "2",
                           "--out", str(tmp_path / "v.nc")], tmp, "segv:fmi2DoStep:1")
    line = one_line(err)
    assert code == 2 and "SIGSEGV" in line and "fmi2DoStep" in line, err
    assert list(tmp.iterdir()) == []
    assert not (tmp_path / "v.nc").exists()


@pytest.mark.slow
@pytest.mark.parametrize("signum, code, word", [(2, 130, "interrupted"),
                                                (15, 143, "terminated")])
def test_a_signal_during_a_hung_fmu_cleans_up(fmu, tmp_path, signum, code, word):
    """Ctrl-C (or SIGTERM) while a foreign FMU hangs in fmi2DoStep, the watchdog's
    timeout far away: the command stops at once, says so in one line, and leaves no
    process and no file."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    (tmp_path / "r.nc").write_bytes(PREVIOUS)
    got, out, err = rbrc(["simulate", "four-storey", "-c", "C3", "-e", "white",
                          "--duration", "1", "--structure-fmu", str(fmu),
                          "--out", str(tmp_path / "r.nc")], tmp, "hang:fmi2DoStep",
                         signal_after=5.0, signum=signum, timeout=30)
    assert got == code and one_line(err) == word, (got, err)
    assert list(tmp.iterdir()) == []
    assert (tmp_path / "r.nc").read_bytes() == PREVIOUS


CALIBRATE = ["calibrate", "--replications", "20", "--steps", "200"]


@pytest.mark.parametrize("command, signum, code, word, after", [
    (["validate", "--samples", "4000", "--duration", "20"], 2, 130, "interrupted", 7.0),
    (["validate", "--samples", "4000", "--duration", "20"], 15, 143, "terminated", 7.0),
    (["fragility", "--samples", "50"], 2, 130, "interrupted", 7.0),
    (CALIBRATE, 2, 130, "interrupted", 6.0),
    (CALIBRATE, 2, 130, "interrupted", 10.0),
])
@pytest.mark.slow
def test_a_signal_during_a_dask_study_is_one_line(tmp_path, command, signum, code, word,
                                                  after):
    """Ctrl-C reaches the whole process group, the Dask workers included: they ignore it,
    the command closes them and says one word (a validation printed 50 lines, a
    fragility study 148), and leaves nothing in TMPDIR. A calibration's workers, killed
    in their identifications, left their record folders (rbrc-sbc-*) and, through a
    disabled tqdm's multiprocessing lock, a leaked-semaphore warning."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    got, out, err = rbrc([command[0], "four-storey", "-c", "C3", *command[1:], "--workers",
                          "2", "--out", str(tmp_path / "v.nc")], tmp,
                         signal_after=after, signum=signum, timeout=60)
    assert got == code and one_line(err) == word, (got, err)
    assert list(tmp.iterdir()) == []


# the whole group signalled the moment the fork server has forked a worker's process
# ("born"), or as the first nanny starts, before any worker's process ("nanny")
WORKER_BORN = {"born": """
import os, signal
from multiprocessing import popen_forkserver
launch = popen_forkserver.Popen._launch
def _launch(self, process):
    launch(self, process)
    os.killpg(0, signal.{name})
popen_forkserver.Popen._launch = _launch
""", "nanny": """
import os, signal
from distributed import nanny
start = nanny.Nanny.start_unsafe
async def start_unsafe(self):
    os.killpg(0, signal.{name})
    return await start(self)
nanny.Nanny.start_unsafe = start_unsafe
"""}
# and again as the command begins to kill its workers (a second Ctrl-C)
WORKER_BORN["twice"] = WORKER_BORN["born"] + """
from rbrc_cosim import workers
kill = workers.workers_killed
def workers_killed():
    os.killpg(0, signal.{name})
    return kill()
workers.workers_killed = workers_killed
"""


@pytest.mark.slow
@pytest.mark.parametrize("when, name, code, word", [("born", "SIGINT", 130, "interrupted"),
                                                    ("born", "SIGTERM", 143, "terminated"),
                                                    ("nanny", "SIGINT", 130, "interrupted"),
                                                    ("twice", "SIGINT", 130, "interrupted")])
def test_a_signal_while_the_dask_workers_start_is_not_lost(tmp_path, when, name, code,
                                                            word):
    """Ctrl-C to the whole group while the Dask workers start: the command stops at once
    with one word, no worker prints a traceback (one just forked finds its queues gone),
    none outlives it. This process ignored SIGINT while the workers started, so a Ctrl-C
    in those seconds was lost and the study ran to its end (CI on a slow machine,
    2026-12-21: a 60 s timeout). A second signal while it cleans up changes nothing (it
    left the workers running, and distributed's exit hook hung on them: CI, 2026-12-24)."""
    import time
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    t = time.monotonic()
    got, out, err = rbrc(["validate", "four-storey", "-c", "C3", "--samples", "4000",
                          "--duration", "20", "--workers", "2", "--out",
                          str(tmp_path / "v.nc")], tmp, timeout=60,
                         prelude=WORKER_BORN[when].format(name=name))
    assert got == code and one_line(err) == word, (got, err)
    assert time.monotonic() - t < 30          # the study takes minutes
    assert list(tmp.iterdir()) == []
    assert not (tmp_path / "v.nc").exists()


@pytest.mark.parametrize("signum, word", [(2, "KeyboardInterrupt"), (15, "Terminated")])
def test_a_signal_inside_a_gc_callback_is_not_lost(signum, word):
    """Python swallows an exception raised in a gc callback ("Exception ignored in: ..."),
    so a Ctrl-C that arrived while Dask's ran was lost and the study ran to its end (CI,
    2026-12-17). The CLI's hook signals it again; the main loop below then ends at once."""
    import subprocess
    import sys
    script = f"""
import gc, os, signal, time
from rbrc_cosim.cli.app import handle_sigterm
signal.signal(signal.SIGINT, signal.default_int_handler)   # a background job ignores it
handle_sigterm()
def callback(phase, info):
    if phase == "start" and not fired:
        fired.append(1)
        os.kill(os.getpid(), {signum})
        time.sleep(0.05)        # the signal's handler runs here, inside the callback
fired = []
gc.callbacks.append(callback)
try:
    gc.collect()            # the signal comes back here, or in the loop below
    gc.callbacks.remove(callback)
    t = time.monotonic()
    while time.monotonic() - t < 5:
        pass
    print("lost")
except KeyboardInterrupt as e:
    print(type(e).__name__)
"""
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=30)
    assert p.stdout.strip() == word and p.stderr == "", (p.stdout, p.stderr)


# -- outputs that are not plain files ----------------------------------------------------

def quick(out: str, *extra):
    return CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                    "--duration", "0.5", "--out", out, *extra])


@pytest.mark.parametrize("device", ["/dev/null", "/dev/stdout"])
def test_an_output_on_a_device_is_written_in_place(device):
    import stat
    before = os.stat(device).st_mode
    r = quick(device)
    assert r.exit_code == 0, r.stderr
    assert os.stat(device).st_mode == before and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert Path(device).is_symlink() == (device == "/dev/stdout")


def test_an_output_on_a_full_device_is_one_line():
    r = quick("/dev/full")
    fails_cleanly(r, "No space left on device", "/dev/full")
    assert Path("/dev/full").is_char_device()


def test_an_output_through_a_symlink_replaces_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "real.nc"
    target.write_bytes(PREVIOUS)
    link = tmp_path / "link.nc"
    link.symlink_to(target)
    r = quick(str(link))
    assert r.exit_code == 0, r.stderr
    assert link.is_symlink() and target.read_bytes()[:4] == b"\x89HDF"
    assert temporary(tmp_path) == []


def test_an_output_into_a_fifo_is_streamed(tmp_path):
    import threading
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    r = quick(str(fifo))
    reader.join(30)
    assert r.exit_code == 0, r.stderr
    assert fifo.is_fifo() and got and got[0][:4] == b"\x89HDF"


def test_an_output_into_a_fifo_nobody_reads_is_refused_before_work(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    r = quick(str(fifo))                   # would block forever at the write
    fails_cleanly(r, "--out", str(fifo), "FIFO that no process is reading")
    assert fifo.is_fifo()


@pytest.mark.parametrize("argv, words", [
    (["design", "{p}.toml", "-c", "C1"], ["p.toml' is a FIFO", "a problem file"]),
    (["identify", "{p}.csv", "--problem", "four-storey", "--out", "{out}"],
     ["p.csv' is a FIFO", "data file"]),
    (["identify", "{q}.csv", "--problem", "four-storey", "--out", "{out}"],
     ["q.columns.toml' is a FIFO"]),
    (["identify", "{p}.nc", "--problem", "four-storey", "--out", "{out}"],
     ["p.nc' is a FIFO", "netCDF record"]),
    (["plot", "{p}.nc", "--out", "{tmp}/x.png"], ["p.nc' is a FIFO"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--design", "{p}.nc", "--out",
      "{out}"], ["--design", "p.nc' is a FIFO"]),
    (["redesign", "four-storey", "-c", "C3", "--posterior", "{p}.nc", "--out", "{out}"],
     ["p.nc' is a FIFO"]),
    (["simulate", "four-storey", "-c", "C3", "-e", "{p}.csv", "--out", "{out}"],
     ["--excitation", "p.csv' is a FIFO", "ground-motion CSV"]),
    (["import", "opensees", "{p}.py", "--out", "{tmp}/f"], ["p.py' is a FIFO",
                                                           "OpenSees script"]),
])
def test_a_fifo_named_as_an_input_is_refused_unopened(tmp_path, argv, words):
    """Opening a FIFO to read blocks until a writer comes; every input refuses it first."""
    for name in ("p.toml", "p.csv", "p.nc", "p.py"):
        os.mkfifo(tmp_path / name)
    lab = lab_csv(tmp_path, name="q")
    (tmp_path / "q.columns.toml").unlink()
    os.mkfifo(tmp_path / "q.columns.toml")
    (tmp_path / "p.columns.toml").write_text(LAB_MAP)
    assert lab.exists()
    args = [a.format(p=tmp_path / "p", q=tmp_path / "q", tmp=tmp_path,
                     out=tmp_path / "o.nc") for a in argv]
    fails_cleanly(CliRunner().invoke(cli, args), *words)
    assert not (tmp_path / "o.nc").exists()


@pytest.mark.parametrize("where", ["/proc/x.nc", "/proc/self/x.nc", "/sys/x.nc"])
def test_an_output_where_no_file_can_be_made_is_refused_before_work(where):
    r = quick(where)
    fails_cleanly(r, "--out", where, "does not take new files")


def test_a_socket_is_not_an_output(tmp_path):
    import socket
    path = tmp_path / "s"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    try:
        fails_cleanly(quick(str(path)), "neither a file nor a device")
    finally:
        s.close()


@pytest.mark.parametrize("args", [
    ["simulate", "four-storey", "-c", "C3", "-e", "white", "--out", "{a}", "--rrd", "{a}"],
    ["simulate", "four-storey", "-c", "C3", "-e", "white", "--out", "{a}", "--rrd", "{link}"],
    ["calibrate", "four-storey", "-c", "C3", "--out", "{a}", "--png", "{a}"],
    ["fragility", "four-storey", "-c", "C3", "--out", "{a}", "--png", "{a}"],
    ["fragility", "four-storey", "-c", "C3", "--out", "{a}", "--rrd", "{a}"],
])
def test_two_outputs_naming_one_file_are_refused(tmp_path, args):
    a = tmp_path / "a.nc"
    a.write_bytes(PREVIOUS)
    (tmp_path / "link.nc").symlink_to(a)
    argv = [x.format(a=a, link=tmp_path / "link.nc") for x in args]
    fails_cleanly(CliRunner().invoke(cli, argv), "also the --out output")
    assert a.read_bytes() == PREVIOUS


# -- archives that reach outside themselves or expand without end -------------------------

@pytest.fixture(scope="module")
def good_fmu(tmp_path_factory):
    from rbrc_cosim.fmu.build import build_fmu
    from rbrc_cosim.fmu.specs import shear_building_spec
    return build_fmu(shear_building_spec(4, True), tmp_path_factory.mktemp("good"),
                     use_cache=False)


@pytest.mark.parametrize("entry, words", [
    ("/etc/evil.txt", "is an absolute path"),
    ("binaries\\linux64\\evil.so", "backslash"),
    ("../../evil.txt", "leaves the archive's folder"),
    ("resources/../../evil.txt", "leaves the archive's folder"),
    ("C:/evil.txt", "is an absolute path"),
])
def test_an_fmu_entry_outside_its_folder_is_refused(good_fmu, tmp_path, monkeypatch, entry,
                                                   words):
    from tests.hostile import rezip
    bad = rezip(good_fmu, tmp_path / "bad.fmu", add={entry: b"x"})
    r = simulate(bad, tmp_path / "r.nc", None, monkeypatch=monkeypatch)
    fails_cleanly(r, "bad.fmu", entry, words)
    assert not (tmp_path.parent / "evil.txt").exists() and not Path("/etc/evil.txt").exists()


def test_a_zip_bomb_fmu_is_refused_by_its_ratio(good_fmu, tmp_path, monkeypatch):
    from tests.hostile import bomb
    bad = bomb(tmp_path / "bomb.fmu", "resources/zeros.bin", 64 << 20, base=good_fmu)
    r = simulate(bad, tmp_path / "r.nc", None, monkeypatch=monkeypatch)
    fails_cleanly(r, "resources/zeros.bin", "zip bomb")


def test_an_fmu_beyond_the_extraction_limit_is_refused(good_fmu, tmp_path, monkeypatch):
    from tests.hostile import rezip
    bad = rezip(good_fmu, tmp_path / "big.fmu", add={"resources/data.bin": os.urandom(3 << 20)})
    monkeypatch.setenv("RBRC_MAX_EXTRACT_MB", "2")
    r = simulate(bad, tmp_path / "r.nc", None, monkeypatch=monkeypatch)
    fails_cleanly(r, "big.fmu", "at most 2 MB", "RBRC_MAX_EXTRACT_MB")


def ssp_with(tmp_path, replace=(), add=None):
    """Example 1's SSP (tests/test_system.py) with its SSD edited and entries added."""
    import zipfile

    from rbrc_cosim.model.loading import load_problem
    from tests.test_system import ssp_archive
    path = ssp_archive(tmp_path, load_problem("four-storey"))
    with zipfile.ZipFile(path) as z:
        files = {i.filename: z.read(i) for i in z.infolist()}
    ssd = files["SystemStructure.ssd"].decode()
    for old, new in replace:
        assert old in ssd, old
        ssd = ssd.replace(old, new)
    files["SystemStructure.ssd"] = ssd.encode()
    files.update(add or {})
    with zipfile.ZipFile(path, "w") as z:
        for k, v in files.items():
            z.writestr(k, v)
    return path


def run_ssp(tmp_path, plant_extra=""):
    from tests.test_system import SSP_PLANT
    from rbrc_cosim.model.loading import builtin_text
    problem = tmp_path / "p.toml"
    problem.write_text(builtin_text("four-storey") + "\n" + SSP_PLANT + plant_extra)
    return CliRunner().invoke(cli, ["simulate", str(problem), "-c", "C3", "-e", "white",
                                    "--duration", "0.5", "--out", str(tmp_path / "r.nc")])


@pytest.mark.parametrize("source", ["../outside.fmu", "resources/../../outside.fmu",
                                    "{abs}"])
def test_an_ssp_component_outside_the_archive_is_refused(tmp_path, good_fmu, source):
    import shutil
    outside = tmp_path / "outside.fmu"
    shutil.copy(good_fmu, outside)
    src = source.format(abs=outside)
    ssp_with(tmp_path, [('source="resources/building.fmu"', f'source="{src}"')])
    fails_cleanly(run_ssp(tmp_path), "component 'building'", src, "outside the SSP file",
                  "[plant.components.building] fmu")


def test_an_outside_fmu_the_problem_names_itself_is_used(tmp_path, good_fmu):
    import shutil
    shutil.copy(good_fmu, tmp_path / "outside.fmu")
    ssp_with(tmp_path, [('source="resources/building.fmu"', 'source="../outside.fmu"')])
    r = run_ssp(tmp_path, '\n[plant.components.building]\nfmu = "outside.fmu"\n')
    assert r.exit_code == 0, r.stderr


def test_an_ssp_parameter_file_outside_the_archive_is_refused(tmp_path):
    ssp_with(tmp_path, [('source="resources/building.ssv"', 'source="/etc/passwd"')])
    fails_cleanly(run_ssp(tmp_path), "/etc/passwd", "outside the SSP file's folder")


def test_a_zip_bomb_ssp_is_refused(tmp_path):
    from tests.hostile import bomb
    path = ssp_with(tmp_path)
    bomb(tmp_path / "b.ssp", "resources/zeros.bin", 64 << 20, base=path)
    path.unlink()
    (tmp_path / "b.ssp").rename(path)
    fails_cleanly(run_ssp(tmp_path), "resources/zeros.bin", "zip bomb")


@pytest.mark.parametrize("attribute", ['factor="NaN"', 'factor="INF"', 'offset="-INF"',
                                       'factor="1e999"'])
def test_a_non_finite_ssp_transformation_is_refused(tmp_path, attribute):
    old = 'factor="0.5" offset="0.0"'
    new = old.replace(f'{attribute.split("=")[0]}="{"0.5" if "factor" in attribute else "0.0"}"',
                      attribute)
    ssp_with(tmp_path, [(old, new)])
    fails_cleanly(run_ssp(tmp_path), "LinearTransformation", "finite")


def test_a_non_finite_ssp_parameter_is_refused(tmp_path):
    ssp_with(tmp_path, [('<ssv:Real value="2.0"/>', '<ssv:Real value="NaN"/>')])
    fails_cleanly(run_ssp(tmp_path), "parameter 'D[1,1]'", "finite")


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
def test_a_non_finite_plant_parameter_is_refused(tmp_path, value):
    from rbrc_cosim.model.loading import builtin_text
    plant = (Path(__file__).parents[1] / "docs/examples/four-storey-system.toml.plant"
             ).read_text().replace('"D[1,1]" = 1.0', f'"D[1,1]" = {value}')
    problem = tmp_path / "p.toml"
    problem.write_text(builtin_text("four-storey") + "\n" + plant)
    r = CliRunner().invoke(cli, ["simulate", str(problem), "-c", "C3", "-e", "white",
                                 "--duration", "0.5", "--out", str(tmp_path / "r.nc")])
    fails_cleanly(r, "D[1,1]", "finite")


@pytest.mark.parametrize("model, words", [
    ("LinearStateSpace_300x300x300", "nx must be at most 200"),
    ("LinearStateSpace_2x100x1", "nu must be at most 64"),
    ("LinearStateSpace_0x1x1", "nx must be ≥ 1"),
])
def test_built_in_state_space_sizes_are_bounded(tmp_path, model, words):
    import time

    from rbrc_cosim.model.loading import builtin_text
    plant = (Path(__file__).parents[1] / "docs/examples/four-storey-system.toml.plant"
             ).read_text().replace("builtin:LinearStateSpace_1x1x1", f"builtin:{model}")
    problem = tmp_path / "p.toml"
    problem.write_text(builtin_text("four-storey") + "\n" + plant)
    t0 = time.perf_counter()
    r = CliRunner().invoke(cli, ["simulate", str(problem), "-c", "C3", "-e", "white",
                                 "--duration", "0.5", "--out", str(tmp_path / "r.nc")])
    fails_cleanly(r, words)
    assert time.perf_counter() - t0 < 20


# -- options beyond any sane cost ---------------------------------------------------------

@pytest.mark.parametrize("method", ["montecarlo", "subset"])
@pytest.mark.parametrize("duration, words", [("inf", "finite"), ("1e308", "steps of Δt"),
                                             ("1e-9", "at least one control step"),
                                             ("nan", "finite")])
def test_validate_durations_beyond_reason_are_one_line(tmp_path, method, duration, words):
    r = CliRunner().invoke(cli, ["validate", "four-storey", "-c", "C3", "--method", method,
                                 "--samples", "4", "--per-level", "20", "--workers", "0",
                                 "--duration", duration, "--out", str(tmp_path / "v.nc")])
    fails_cleanly(r, "--duration", words)
    assert not (tmp_path / "v.nc").exists()


@pytest.mark.parametrize("argv, words", [
    (["validate", "four-storey", "-c", "C3", "--method", "subset", "--per-level", "10000000"],
     ["--per-level", "hours", "RBRC_MAX_STEPS"]),
    (["validate", "four-storey", "-c", "C3", "--samples", "10000000"],
     ["--samples", "hours"]),
    (["fragility", "four-storey", "-c", "C3", "--intensity", "0.05:1.5:100000"],
     ["--intensity", "100000 PGAs", "at most 1000"]),
    (["fragility", "four-storey", "-c", "C3", "--intensity", "0.05:1.5:1000", "--samples",
      "1000"], ["--intensity", "hours"]),
    (["fragility", "four-storey", "-c", "C3", "--duration", "inf"], ["--duration", "finite"]),
    (["fragility", "four-storey", "-c", "C3", "--duration", "1e-9"], ["--duration"]),
])
def test_a_study_beyond_any_sane_cost_is_refused_before_work(tmp_path, argv, words):
    import time
    t0 = time.perf_counter()
    r = CliRunner().invoke(cli, [*argv, "--workers", "0", "--out", str(tmp_path / "o.nc")])
    fails_cleanly(r, *words)
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "o.nc").exists()


# -- lab files ------------------------------------------------------------------------------

LAB_MAP = """time = "t"
[columns]
ground_acceleration = { column = "ag", unit = "g" }
command = "u"
x_1 = { column = "x0", unit = "mm" }
x_2 = { column = "x1", unit = "mm" }
x_3 = { column = "x2", unit = "mm" }
x_4 = { column = "x3", unit = "mm" }
"""


def lab_csv(folder: Path, n: int = 600, dt: float = 0.01, bom: bool = False,
            mapping: str = LAB_MAP, name: str = "lab") -> Path:
    """A lab's CSV of ``n`` rows of noise (what identify does with it is not the point:
    these cases end at the reading) and its column mapping."""
    import numpy as np
    rng = np.random.default_rng(0)
    cols = {"t": np.arange(n) * dt, "ag": 0.01 * rng.standard_normal(n),
            "u": rng.standard_normal(n)}
    for i in range(4):
        cols[f"x{i}"] = rng.standard_normal(n)
    text = ",".join(cols) + "\n" + "\n".join(",".join(f"{v:.9g}" for v in row)
                                             for row in zip(*cols.values())) + "\n"
    path = folder / f"{name}.csv"
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    (folder / f"{name}.columns.toml").write_text(mapping)
    return path


def identify_lab(path: Path, out: Path):
    return CliRunner().invoke(cli, ["identify", str(path), "--problem", "four-storey",
                                    "--steps", "20", "--walkers", "16", "--out", str(out)])


def test_a_byte_order_mark_does_not_hide_the_time_column(tmp_path):
    from identification.lab import load_lab
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    plain = load_lab(lab_csv(tmp_path / "a"), p)
    marked = load_lab(lab_csv(tmp_path / "b", bom=True), p)
    assert (plain.measurement == marked.measurement).all()


@pytest.mark.parametrize("old, new, words", [
    ('x_1 = { column = "x0", unit = "mm" }', 'x_1 = { column = "x0", unit = "g" }',
     ["x_1", "displacement", "'g' measures acceleration"]),
    ('x_2 = { column = "x1", unit = "mm" }', 'x_2 = { column = "x1", unit = "mm/s" }',
     ["x_2", "velocity"]),
    ('{ column = "ag", unit = "g" }', '{ column = "ag", unit = "kN" }',
     ["ground_acceleration", "'kN' measures force"]),
    ('{ column = "ag", unit = "g" }', '{ column = "ag", unit = "mm" }',
     ["ground_acceleration", "displacement"]),
    ('time = "t"', 'time = { column = "t", unit = "mm" }', ["time", "displacement"]),
    ('command = "u"', 'command = { column = "u", scale = 1e308 }', ["command", "1e+308"]),
    ('command = "u"', 'command = { column = "u", scale = 1e-300 }', ["command", "1e-300"]),
    ('x_1 = { column = "x0", unit = "mm" }', 'x_1 = { column = "x0", unit = "mm", '
     'scale = 1e15 }', ["x_1", "1e+12"]),
])
def test_lab_units_that_measure_something_else_or_absurd_scales(tmp_path, old, new, words):
    path = lab_csv(tmp_path, mapping=LAB_MAP.replace(old, new))
    out = tmp_path / "p.nc"
    out.write_bytes(PREVIOUS)
    fails_cleanly(identify_lab(path, out), *words)
    assert out.read_bytes() == PREVIOUS


def test_a_lab_file_sampled_far_coarser_than_dt_is_refused(tmp_path):
    path = lab_csv(tmp_path, n=300, dt=10.0)
    fails_cleanly(identify_lab(path, tmp_path / "p.nc"), "every 10 s", "1000 times",
                  "more than 20")


def test_a_ragged_netcdf_lab_file_is_refused(tmp_path):
    import numpy as np
    import xarray as xr
    rng = np.random.default_rng(1)
    ds = xr.Dataset({"ag": (("t",), rng.standard_normal(600)),
                     "u": (("t",), rng.standard_normal(600)),
                     "x0": (("t2",), rng.standard_normal(300)),
                     **{f"x{i}": (("t",), rng.standard_normal(600)) for i in (1, 2, 3)}},
                    coords={"t": np.arange(600) * 0.01})
    path = tmp_path / "lab.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    (tmp_path / "lab.columns.toml").write_text(LAB_MAP)
    fails_cleanly(identify_lab(path, tmp_path / "p.nc"), "as many samples", "x_1 ('x0': 300)")


def test_a_large_lab_csv_is_read_in_a_few_times_its_size(tmp_path):
    """A 13 MB CSV (100 000 rows) read in a process of its own: the peak memory above
    the imports is a few times the file (numpy's C parser: 8 bytes a cell; a list of
    Python floats a row took 17 GB for 185 MB)."""
    import subprocess
    import sys
    path = lab_csv(tmp_path, n=100_000)
    size = path.stat().st_size
    code = ("import resource, sys\nfrom identification.lab import load_lab\n"
            "from rbrc_cosim.model.loading import load_problem\n"
            "p = load_problem('four-storey')\n"
            "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "load_lab(sys.argv[1], p)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base)")
    r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    grown = int(r.stdout.strip()) * 1024
    assert grown < 8 * size, (grown, size)


def test_a_lab_csv_beyond_the_byte_budget_is_refused_before_it_is_read(tmp_path,
                                                                        monkeypatch):
    path = lab_csv(tmp_path, n=20_000)                   # 1.6 MB
    monkeypatch.setenv("RBRC_MAX_EXTRACT_MB", "1")
    fails_cleanly(identify_lab(path, tmp_path / "p.nc"), "lab.csv", "holds 1.6 MB",
                  "at most 1 MB", "RBRC_MAX_EXTRACT_MB")


def test_a_lab_csv_whose_numbers_pass_the_budget_stops_at_the_row(tmp_path, monkeypatch):
    """0.6 MB of text that decodes to 2.4 MB of numbers (short rows: 4 bytes for two
    8-byte values) stops where the budget is passed, and names the rows."""
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.io.table import read_table
    path = tmp_path / "short.csv"
    path.write_text("t,a\n" + "0,0\n" * 150_000)
    monkeypatch.setenv("RBRC_MAX_EXTRACT_MB", "1")
    with pytest.raises(ProblemError, match=r"more than 65536 rows of 2 columns; at most 1 MB"):
        read_table(path)
    monkeypatch.setenv("RBRC_MAX_EXTRACT_MB", "3")
    assert read_table(path)["a"].shape == (150_000,)


def test_a_lab_table_with_gaps_is_read_line_by_line_and_names_its_bad_line(tmp_path):
    import numpy as np
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.io.table import read_table
    path = tmp_path / "gaps.csv"
    path.write_text("# a comment\nt,a,b\n0,1,\n\n1,NA,2\n")
    t = read_table(path)
    assert np.isnan(t["b"][0]) and np.isnan(t["a"][1]) and t["b"][1] == 2
    path.write_text("t,a\n0,1\n1,x\n")
    with pytest.raises(ProblemError, match="line 3: not a number in '1,x'"):
        read_table(path)


@pytest.mark.parametrize("argv, words", [
    (["--sampler", "tmcmc", "--samples", "1000000"], ["--samples", "TMCMC stage", "hours"]),
    (["--sampler", "tmcmc", "--chain-steps", "100000"], ["--chain-steps", "hours"]),
    (["--steps", "10000000"], ["--steps", "emcee", "hours", "RBRC_MAX_STEPS"]),
])
def test_sampler_counts_beyond_any_sane_cost_are_refused_before_work(tmp_path, argv, words):
    import time
    path = lab_csv(tmp_path, n=3000)
    t0 = time.perf_counter()
    r = CliRunner().invoke(cli, ["identify", str(path), "--problem", "four-storey", *argv,
                                 "--out", str(tmp_path / "p.nc")])
    fails_cleanly(r, *words)
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "p.nc").exists()


def test_huge_lab_values_are_one_line_without_the_arithmetics_warnings(tmp_path):
    """Readings of 1e300 m overflow the likelihood: numpy's RuntimeWarnings said where the
    arithmetic noticed, before the line that says what was wrong; now only the line."""
    path = lab_csv(tmp_path)
    text = path.read_text().splitlines()
    rows = [",".join(c if j < 3 else f"{float(c) * 1e300:.6g}" for j, c in
                     enumerate(ln.split(","))) for ln in text[1:]]
    path.write_text("\n".join([text[0], *rows]) + "\n")
    fails_cleanly(identify_lab(path, tmp_path / "p.nc"), "posterior is zero")


def test_an_absurd_lqg_weight_is_one_line_naming_it(tmp_path):
    pytest.importorskip("control")
    r = CliRunner().invoke(cli, ["design", "four-storey", "-c", "C1", "--method", "lqg",
                                 "--weight", "drift_1=1e308", "--out", str(tmp_path / "d.nc")])
    fails_cleanly(r, "weight of 'drift_1'", "from 0 to 1e+12", "1e+308")


def test_the_arithmetics_warnings_of_a_command_that_succeeds_are_shown_after_it(
        monkeypatch):
    import sys
    import warnings
    import click
    from rbrc_cosim.cli.app import Group
    monkeypatch.setattr(warnings, "showwarning", lambda m, c, *a, **k:
                        sys.stderr.write(f"{c.__name__}: {m}\n"))
    warnings.simplefilter("always")

    @click.group(cls=Group)
    def top():
        pass

    @top.command()
    def noisy():
        import numpy as np
        np.float64(1e308) * 10
        warnings.warn("kept", UserWarning)
        click.echo("result")

    @top.command()
    def failing():
        import numpy as np
        np.float64(1e308) * 10
        raise click.UsageError("what was wrong")

    ok = CliRunner().invoke(top, ["noisy"])
    assert ok.exit_code == 0 and "result" in ok.stdout
    assert "overflow" in ok.stderr and "kept" in ok.stderr
    bad = CliRunner().invoke(top, ["failing"])
    fails_cleanly(bad, "what was wrong")


# -- full disks and file size limits --------------------------------------------------------

@pytest.fixture
def full_disk(tmp_path):
    """A 1 MB tmpfs, filled but for 8 KB (root only; skipped where mounting is not
    allowed: the ulimit cases below cover such machines)."""
    import subprocess
    folder = tmp_path / "full"
    folder.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        (folder / "previous.nc").write_bytes(PREVIOUS)
        free = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize
        (folder / "filler").write_bytes(bytes(max(free - 8192, 0)))
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_a_record_onto_a_full_disk_is_one_line(full_disk):
    r = CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                 "--duration", "20", "--out", str(full_disk / "previous.nc")])
    fails_cleanly(r, "No space left on device", str(full_disk / "previous.nc"))
    assert (full_disk / "previous.nc").read_bytes() == PREVIOUS
    assert temporary(full_disk) == []


def test_a_recording_onto_a_full_disk_is_one_line(full_disk, tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                 "--duration", "20", "--out", str(tmp_path / "r.nc"),
                                 "--rrd", str(full_disk / "r.rrd")])
    fails_cleanly(r, "No space left on device", "r.rrd")
    assert temporary(full_disk) == [] and not (full_disk / "r.rrd").exists()


@pytest.fixture(scope="module")
def small_record(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    r = CliRunner().invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                                 "--duration", "10", "--out", str(folder / "run.nc")])
    assert r.exit_code == 0, r.stderr
    return folder / "run.nc"


def test_a_checkpoint_onto_a_full_disk_is_one_line(full_disk, small_record, tmp_path):
    r = CliRunner().invoke(cli, ["identify", str(small_record), "--problem", "four-storey",
                                 "--steps", "60", "--walkers", "16", "--checkpoint",
                                 str(full_disk / "ck.h5"), "--out", str(tmp_path / "p.nc")])
    fails_cleanly(r, "No space left on device", "ck.h5")
    assert temporary(full_disk) == [] and not (tmp_path / "p.nc").exists()


@pytest.mark.parametrize("argv, kb, name", [
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--duration", "20", "--out",
      "{tmp}/r.nc"], 64, "r.nc"),
    (["identify", "{record}", "--problem", "four-storey", "--steps", "300", "--walkers",
      "16", "--checkpoint", "{tmp}/ck.h5", "--out", "/dev/null"], 64, "ck.h5"),
    (["validate", "four-storey", "-c", "C3", "--samples", "4", "--duration", "5",
      "--warmup", "1", "--workers", "2", "--out", "{tmp}/v.nc"], 8, "extracting FMU"),
])
@pytest.mark.slow
def test_a_file_size_limit_is_one_line(tmp_path, small_record, argv, kb, name):
    """``ulimit -f``: HDF5 and rerun's own file sinks ended in a segfault with 150
    lines, and Dask's workers in 76 lines; every file is now made in memory and written
    by Python, which names it (at 8 KB even the FMUs cannot be extracted to TMPDIR)."""
    import resource
    import subprocess
    import sys
    argv = [a.format(tmp=tmp_path, record=small_record) for a in argv]

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (kb << 10, kb << 10))

    r = subprocess.run([sys.executable, "-m", "rbrc_cosim.cli", *argv], capture_output=True,
                       text=True, preexec_fn=limit, timeout=300)
    assert r.returncode == 2, r.stderr
    line = one_line(r.stderr)
    assert "File too large" in line and name in line, line
    assert temporary(tmp_path) == []


# -- the C boundary ---------------------------------------------------------------------------

def test_the_ctypes_mirrors_match_the_c_layout():
    """The master's four structures, 76 fields, against sizeof/offsetof of the compiler."""
    from importlib import resources

    from rbrc_cosim.cosim.kernel import STRUCTS
    from rbrc_cosim.fmu.kernels import check_layout
    source = resources.files("rbrc_cosim.cosim").joinpath("master_kernel.c").read_bytes()
    check_layout(STRUCTS, source, "master_kernel")
    assert sum(len(c._fields_) for c in STRUCTS.values()) >= 75


@pytest.mark.parametrize("swap", ["order", "type"])
def test_a_ctypes_mirror_that_drifted_is_caught(swap):
    """A field moved or retyped in the mirror (what an edit of the C struct without its
    mirror would make) is named."""
    import ctypes
    from importlib import resources

    from rbrc_cosim.cosim.kernel import Link
    from rbrc_cosim.fmu.kernels import check_layout
    fields = list(Link._fields_)
    if swap == "order":
        fields[0], fields[1] = fields[1], fields[0]
        fields[3], fields[4] = fields[4], fields[3]
    else:
        fields[3] = (fields[3][0], ctypes.c_int64)

    class Drifted(ctypes.Structure):
        _fields_ = fields

    source = resources.files("rbrc_cosim.cosim").joinpath("master_kernel.c").read_bytes()
    with pytest.raises(RuntimeError, match="link_t"):
        check_layout({"link_t": Drifted}, source, "master_kernel")


# -- FMI conformance --------------------------------------------------------------------------

@pytest.mark.parametrize("fault", ["log:fmi2DoStep", "log:fmi2ExitInitializationMode"])
def test_no_terminate_after_an_fmi2error(fmu, tmp_path, monkeypatch, fault):
    """After fmi2Error only fmi2FreeInstance (or fmi2Reset) is allowed: the FMU exits
    with code 9 if fmi2Terminate comes, which would make the message a crash's."""
    monkeypatch.setenv("RBRC_TEST_TRAP", "fmi2Terminate")
    r = simulate(fmu, tmp_path / "r.nc", fault, monkeypatch=monkeypatch)
    fails_cleanly(r, "returned fmi2Error", "first line second line")


def test_the_controller_fmu_declares_what_it_is(tmp_path):
    """u is sample-and-hold (discrete), the converters' bits are Integer parameters, and
    fmpy's validation of the model description finds nothing."""
    import fmpy
    import fmpy.validation

    from rbrc_cosim.cosim.controller_fmu import export_controller
    from rbrc_cosim.designer.controller import Controller
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    p = p.model_copy(update={"cosim": p.cosim.model_copy(update={
        "command_bits": 8, "command_range": 1.0})})
    path = export_controller(p, Controller.of(p, "C3"), tmp_path / "c.fmu")
    md = fmpy.read_model_description(str(path))
    by = {v.name: v for v in md.modelVariables}
    assert by["u"].variability == "discrete" and by["u"].causality == "output"
    assert by["command_bits"].type == "Integer" and by["command_bits"].start == "8"
    assert by["measurement_bits"].type == "Integer"
    assert fmpy.validation.validate_fmu(str(path)) == []
    # and the Integer is the quantiser: 2 bits over ±1 leaves the command in {-1, -1/3,...}
    import numpy as np
    inputs = np.array([(0.0, 0.01, 0.02, 0.03, 0.04), (1.0, 0.01, 0.02, 0.03, 0.04)],
                      dtype=[("time", float)] + [(s, float) for s in ("x_1", "x_2", "x_3",
                                                                      "x_4")])
    names = set(Controller.of(p, "C3").sensors)
    inputs = inputs[["time", *[n for n in ("x_1", "x_2", "x_3", "x_4") if n in names]]]
    out = fmpy.simulate_fmu(str(path), stop_time=0.05, step_size=0.01, input=inputs,
                            start_values={"command_bits": 2}, output=["u"])
    levels = np.unique(np.round(out["u"], 12))
    assert len(levels) <= 4, levels


def test_the_structure_fmu_keeps_its_step_when_h_jitters_in_the_last_bit():
    """fmpy and fmusim step with h = t_{k+1} - t_k in floating point, which jitters in the
    last bits: the FMU reuses its discretisation for an h within 1e-12 (before, it made a
    new matrix exponential every step). Reused, the states are bit for bit those of
    constant steps; recomputed, they would differ in the last bits."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from rbrc_cosim.fmu.build import build_fmu
    from rbrc_cosim.fmu.specs import shear_building_spec
    path = build_fmu(shear_building_spec(4, True))
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    runs = []
    for jitter in (0.0, 1.0):
        d = extract(str(path))
        s = FMU2Slave(guid=md.guid, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        t, out = 0.0, []
        for k in range(200):
            h = 0.01 * (1 + jitter * (2e-16 if k % 2 else -3e-16)) if k else 0.01
            s.setReal([vr["ag"]], [np.sin(0.3 * k)])
            s.doStep(t, h)
            t += h
            out.append(s.getReal([vr["x_1"], vr["x_4"]]))
        s.terminate()
        s.freeInstance()
        runs.append(np.array(out))
    assert np.array_equal(runs[0], runs[1])
    assert np.abs(runs[0]).max() > 0


@pytest.mark.slow
def test_two_dask_validations_at_once_share_no_port(tmp_path):
    """Each Dask scheduler's HTTP server is on a free loopback port, none on 8787 (two
    runs at once printed "Port 8787 is already in use")."""
    import subprocess
    import sys
    env = dict(os.environ, TMPDIR=str(tmp_path))
    argv = [sys.executable, "-m", "rbrc_cosim.cli", "validate", "four-storey", "-c", "C3",
            "--samples", "4", "--duration", "2", "--warmup", "1", "--workers", "1"]
    ps = [subprocess.Popen(argv + ["--out", str(tmp_path / f"v{i}.nc")], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
          for i in range(2)]
    errs = [p.communicate(timeout=180)[1] for p in ps]
    assert [p.returncode for p in ps] == [0, 0], errs
    assert not any("8787" in e or "Traceback" in e for e in errs), errs
    assert sorted(x.name for x in tmp_path.iterdir()) == ["v0.nc", "v1.nc"]  # no scratch


def test_a_time_column_rounded_to_microseconds_at_120_hz_is_read(tmp_path):
    """A 120 Hz logger's time column written to 6 decimals (steps of 0.008333 and
    0.008334 s) was refused as "not a ratio of small integers" of Δt: the file's step is
    now the whole column's, 1/120 s to a part in 10⁸, and 120 Hz becomes the problem's
    100 Hz (5/6)."""
    import numpy as np

    from identification.lab import load_lab
    from rbrc_cosim.model.loading import load_problem
    path = lab_csv(tmp_path, n=2400, dt=1 / 120)
    lines = path.read_text().splitlines()
    rows = [ln.split(",") for ln in lines[1:]]
    for r in rows:
        r[0] = f"{float(r[0]):.6f}"
    path.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    d = load_lab(path, load_problem("four-storey"))
    assert d.dt == 0.01 and abs(len(d.ground_acceleration) - 2000) <= 2
    assert np.isfinite(d.measurement).all()


def test_an_ambient_lab_file_needs_no_excitation_column(tmp_path):
    """The ambient likelihood does not replay the ground acceleration: a lab file without
    it is read (the column was required, and the message spoke of the measured
    excitation's likelihood); without the command it names the ambient likelihood."""
    from identification.lab import load_lab
    from rbrc_cosim.errors import ProblemError
    from rbrc_cosim.model.loading import load_problem
    p = load_problem("four-storey")
    mapping = LAB_MAP.replace('ground_acceleration = { column = "ag", unit = "g" }\n', "")
    d = load_lab(lab_csv(tmp_path, mapping=mapping), p, likelihood="ambient")
    assert (d.ground_acceleration == 0).all() and d.command.any()
    with pytest.raises(ProblemError, match="ambient likelihood.*needs the command"):
        load_lab(lab_csv(tmp_path, mapping=mapping.replace('command = "u"\n', "")), p,
                 likelihood="ambient")
    with pytest.raises(ProblemError, match="measured likelihood.*the excitation"):
        load_lab(lab_csv(tmp_path, mapping=mapping), p)


@pytest.mark.parametrize("args, flag", [
    (["simulate", "four-storey", "-c", "C3", "-e", "white", "--fmu-timeout", "nan"],
     "--fmu-timeout"),
    (["validate", "four-storey", "-c", "C3", "--warmup", "nan"], "--warmup"),
    (["import", "opensees", "x.py", "--timeout", "nan"], "--timeout"),
    (["identify", "x.nc", "--problem", "four-storey", "--transient", "nan"], "--transient"),
])
def test_a_bounded_number_that_is_not_finite_is_one_line(tmp_path, args, flag):
    """click's FloatRange lets NaN through its bounds; every bounded option refuses it."""
    r = CliRunner().invoke(cli, args + ["--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and flag in r.stderr and "not a finite number" in r.stderr \
        and r.stderr.count("\n") == 1, r.output


# -- the build of our C ------------------------------------------------------------------

def _compiler(tmp_path, body: str) -> Path:
    cc = tmp_path / "cc"
    cc.write_text("#!/bin/sh\nif [ \"$1\" = --version ]; then echo fake-cc 1.0; exit 0; fi\n"
                  + body)
    cc.chmod(0o755)
    return cc


def test_a_compiler_that_refuses_our_c_is_an_internal_error(tmp_path, monkeypatch):
    """Our sources not compiling is this package's bug: exit 1, one line with the
    compiler's first error line (not its whole output, not the user's fault)."""
    cc = _compiler(tmp_path, "echo 'lti_fmu.c: In function f:' >&2\n"
                             "echo 'lti_fmu.c:12:3: error: boom' >&2\necho 'more' >&2\nexit 1\n")
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("RBRC_CACHE_DIR", str(tmp_path / "cache"))
    r = CliRunner().invoke(cli, ["fmus", "build", "--storeys", "3"])
    assert r.exit_code == 1, r.output
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("internal error: CompileError"), r.stderr
    assert "lti_fmu.c:12:3: error: boom" in lines[0] and "more" not in lines[0]


def test_no_compiler_is_the_users_to_fix(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("RBRC_CACHE_DIR", str(tmp_path / "cache"))
    fails_cleanly(CliRunner().invoke(cli, ["fmus", "build", "--storeys", "3"]),
                  "no C compiler found", "install gcc")
