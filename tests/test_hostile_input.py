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
    lines = [x for x in out.splitlines() if x.strip()]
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


def test_an_fmu_printing_to_stdout_does_not_break_json(fmu, tmp_path, monkeypatch, capfd):
    r = simulate(fmu, tmp_path / "r.nc", "stdout:fmi2DoStep", "--json",
                 monkeypatch=monkeypatch)
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["cases"]
    assert "chatter" in capfd.readouterr().err          # the FMU's lines went to stderr


def test_a_multi_line_fmu_log_stays_one_line(fmu, tmp_path, monkeypatch):
    r = simulate(fmu, tmp_path / "r.nc", "log:fmi2DoStep", monkeypatch=monkeypatch)
    fails_cleanly(r, "fmi2Error", "first line second line third line")


def test_a_foreign_fmus_nan_output_is_named(fmu, tmp_path, monkeypatch):
    r = simulate(fmu, tmp_path / "r.nc", "nan:fmi2DoStep", monkeypatch=monkeypatch)
    fails_cleanly(r, str(fmu), "gave nan for its output 'x_1'", "t = 0.51 s")
    assert "far too strong" not in r.stderr


def test_the_foreign_fmu_runs_as_ours_does_when_it_behaves(fmu, tmp_path, monkeypatch):
    """Isolation changes where the run happens, not its numbers: the same FMU in-process
    (``[cosim] isolation = "never"`` is what the library does for ours) gives the same
    record to the bit."""
    from rbrc_cosim.cosim.run import simulate as run_simulation
    from rbrc_cosim.design.controller import Controller
    from rbrc_cosim.model.problem import load_problem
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
    from rbrc_cosim.model.problem import builtin_text
    plant = (Path(__file__).parents[1] / "docs/examples/four-storey-system.toml.plant"
             ).read_text().replace("builtin:ShearBuildingAMD_N4", str(fmu))
    path = folder / "system.toml"
    path.write_text(builtin_text("four-storey") + "\n" + plant)
    return path


def rbrc(args, tmp: Path, fault: str | None = None, signal_after: float | None = None,
         signum=None, timeout: float = 120.0):
    """``rbrc ARGS`` in a session of its own with TMPDIR=tmp; with ``signal_after``, the
    signal is sent to its whole process group (as a terminal's Ctrl-C is) that many
    seconds after it starts. Returns (exit code, stdout, stderr)."""
    import signal as sig
    import subprocess
    import sys
    import time
    env = dict(os.environ, TMPDIR=str(tmp))
    env.pop("RBRC_TEST_FAULT", None)
    if fault:
        env["RBRC_TEST_FAULT"] = fault
    p = subprocess.Popen([sys.executable, "-m", "rbrc_cosim.cli", *args], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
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
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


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


@pytest.mark.parametrize("signum, code, word", [(2, 130, "interrupted"),
                                                (15, 143, "terminated")])
def test_a_signal_during_a_dask_validation_is_one_line(tmp_path, signum, code, word):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    got, out, err = rbrc(["validate", "four-storey", "-c", "C3", "--samples", "4000",
                          "--duration", "20", "--workers", "2",
                          "--out", str(tmp_path / "v.nc")], tmp,
                         signal_after=7.0, signum=signum, timeout=60)
    assert got == code and one_line(err) == word, (got, err)
    assert list(tmp.iterdir()) == []
