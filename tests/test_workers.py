"""The worker processes' interface (rbrc_cosim.workers), each call in a process of its
own so that this one's fork server and signals are left as they are."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no fork server")


def run(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.strip()


def test_the_fork_server_ignores_sigint_and_this_process_does_not():
    out = run("""
import signal, psutil
from rbrc_cosim import workers
signal.signal(signal.SIGINT, signal.default_int_handler)
print(workers.start_method())
server = [p for p in psutil.Process().children()
          if "multiprocessing.forkserver" in " ".join(p.cmdline())][0]
ignored = int(open(f"/proc/{server.pid}/status").read().split("SigIgn:")[1].split()[0], 16)
print(bool(ignored & (1 << (signal.SIGINT - 1))))
print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)
""")
    assert out.split() == ["forkserver", "True", "True"]


def test_no_fork_after_the_workers_are_killed_until_the_next_start():
    out = run("""
import multiprocessing as mp
from rbrc_cosim import workers
ctx = mp.get_context("forkserver")
workers.start_method()
def child():
    p = ctx.Process(target=int); p.start(); p.join(); return p.exitcode
print(child())
with workers.workers_killed():
    pass
try:
    child(); print("forked")
except OSError as e:
    print("refused")
workers.start_method()
print(child())
""")
    assert out.split() == ["0", "refused", "0"]


def test_a_cluster_whose_start_is_interrupted_is_found_again():
    out = run("""
import distributed
from rbrc_cosim import workers
def interrupted(self, *a, **k):
    raise KeyboardInterrupt
distributed.LocalCluster.__init__ = interrupted
try:
    workers.cluster(n_workers=1)
except KeyboardInterrupt as e:
    frames = e.__traceback__    # what a half-started cluster's event loop holds it by
print(len(workers._CLUSTERS))
""")
    assert out == "1"


def test_the_signal_behind_a_closing_error_is_found():
    from rbrc_cosim.workers import interrupt_in
    sig = KeyboardInterrupt()
    try:
        try:
            raise sig
        except KeyboardInterrupt:
            raise AssertionError("a nanny closed while it started")
    except AssertionError as e:
        assert interrupt_in(e) is sig
    assert interrupt_in(ValueError("plain")) is None
