"""A design in python-control's own type (issue 44, item 4): ``Controller.to_control``
gives ``control.StateSpace`` with its sampling time, from a configuration or read back
from a design record, and its transfer function is the package's own at ten
frequencies."""

import numpy as np
import pytest

import rbrc_cosim as r
from rbrc_cosim.designer.record import design_dataset
from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.records import open_dataset, save_dataset

control = pytest.importorskip("control", reason="python-control is the controls extra")


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def _points(dt):
    """Ten points e^{iωΔt} from 0.05 Hz to below Nyquist."""
    f = np.geomspace(0.05, 0.45 / dt, 10)
    return np.exp(2j * np.pi * f * dt)


def test_eq_12_is_its_gains_polynomial(ex1):
    """C(z) = Σ_p G_p z^{-p}, straight from the gains (no state space on this side)."""
    for name in ("C3", "L8"):
        c = r.Controller.of(ex1, name) if name == "C3" else r.Controller.of(
            ex1, name, np.arange(1.0, 9.0))
        sys = c.to_control(ex1.dt)
        assert isinstance(sys, control.StateSpace) and sys.dt == ex1.dt
        assert sys.input_labels == list(c.sensors) and sys.output_labels == ["amd"]
        for z in _points(ex1.dt):
            own = sum(G * z ** (-p) for p, G in enumerate(c.G))
            assert np.allclose(sys(z), own, rtol=1e-10, atol=0)


def test_an_lqg_record_reads_back_into_its_state_space(ex1, tmp_path):
    """An LQG design's record: its dt, and the controller read back from it is a
    StateSpace whose transfer function is D + C (zI - A)⁻¹ B of the record's matrices."""
    from rbrc_cosim.designer.lqg import design_classical
    d = design_classical(ex1, "C2", "lqg")
    path = save_dataset(design_dataset(d), tmp_path / "lqg.nc")
    assert float(open_dataset(path).attrs["dt"]) == ex1.dt
    back = r.read_controller(path, ex1)
    sys = back.to_control(float(open_dataset(path).attrs["dt"]))
    A, B, C, D = back.state_space()
    assert sys.nstates == A.shape[0] > 0
    for z in _points(ex1.dt):
        own = D + C @ np.linalg.solve(z * np.eye(len(A)) - A, B)
        assert np.allclose(sys(z), own, rtol=1e-10, atol=1e-12 * np.abs(own).max())


def test_without_python_control_the_error_says_how(ex1, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ProblemError, match=r"pip install 'rbrc-cosim\[controls\]'"):
        r.Controller.of(ex1, "C3").to_control(ex1.dt)
    monkeypatch.undo()
    with pytest.raises(Exception, match="sampling time"):
        r.Controller.of(ex1, "C3").to_control(0.0)
