"""Progress where stderr is not a terminal (issue 44, item 5): a plain line every few
seconds, not nothing and not tqdm's carriage returns."""

import io
import sys

from rbrc_cosim.cli import app


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_line_every_few_seconds_and_one_at_the_end(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    b = app.bar("design C3", " eval")
    assert isinstance(b, app.LogLines)
    clock = Clock()
    b._clock, b._start, b._last = clock, 0.0, 0.0
    with b:
        for k in range(30):
            clock.t = k * 1.0                 # one evaluation a second
            b.update(1)
    lines = err.getvalue().splitlines()
    assert lines[0] == "design C3: 6 eval, 5 s"
    assert lines[-1] == "design C3: 30 eval, 29 s" and len(lines) == 6   # 5 s apart, then the end
    assert "\r" not in err.getvalue()


def test_a_quick_job_and_json_print_nothing(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    with app.bar("x", "it", total=3) as b:    # done within LOG_EVERY
        b.update(3)
    with app.bar("x", "it", quiet=True) as b:
        b.update(1)
    assert err.getvalue() == ""


def test_a_known_total_says_its_share(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    b = app.LogLines("validate", "run", total=200, every=0.0)
    b.update(50)
    assert err.getvalue() == "validate: 50/200 run (25 %), 0 s\n"


def test_a_progress_line_is_told_from_a_message():
    assert app.is_progress_line("calibration: 1/20 replication (5 %), 8 s")
    assert app.is_progress_line("design C3: 6 eval, 5 s")
    assert not app.is_progress_line("interrupted")
    assert not app.is_progress_line("error: --seed: give a whole number ≥ 0, got -1")
