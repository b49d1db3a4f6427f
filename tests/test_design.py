"""The optimiser of §3 and the design record."""
import numpy as np
import pytest

from rbrc_cosim.designer.optimiser import design
from rbrc_cosim.designer.record import design_dataset, read_controller, recorded_gains
from rbrc_cosim.io.records import open_dataset, save_dataset
from rbrc_cosim.reliability.discrete import Layout

from .conftest import models, paper_gains


@pytest.fixture(scope="module")
def c4_design(four_storey):
    return design(four_storey, "C4", starts=2, seed=1)


def test_free_gain_count_and_fixed_zeros(four_storey, c4_design):
    counts = {"passive": 0, "C1": 4, "C2": 1, "C3": 3, "C4": 2}
    for name, n in counts.items():
        assert Layout.of(four_storey, name).n_free == n
    G = c4_design.layout.gain_matrices(c4_design.gains)
    assert G.shape == (3, 1, 1)
    assert G[0, 0, 0] == 0.0                    # G_0 is fixed at zero for C4
    assert np.all(G[1:] != 0.0)


def test_design_is_a_stationary_improvement_over_the_paper_gains(four_storey, c4_design):
    _, rm = models(four_storey, "C4")
    r = rm.laplace_gradient(c4_design.gains)
    assert r.pf == pytest.approx(c4_design.pf, rel=1e-6)
    assert np.all(np.abs(r.grad_gains * np.abs(c4_design.gains)) < 1e-2)
    assert c4_design.pf < rm.laplace(paper_gains(four_storey, "C4")).pf


def test_optimiser_never_returns_unstable_gains(four_storey, c4_design):
    cond, rm = models(four_storey, "C4")
    assert cond.evaluate(cond.family.nominal_theta(), c4_design.gains).stable
    assert c4_design.robust.design_point.stable
    # every point the optimiser accepted as its best is stable; unstable trials score 1
    assert max(h.log_pf for h in c4_design.history) <= 0.0


def test_unstable_gains_give_pf_one(four_storey):
    cond, rm = models(four_storey, "C2")
    assert rm.laplace(np.array([5e4])).pf == 1.0
    r = rm.laplace_gradient(np.array([5e4]))
    assert r.pf == 1.0 and np.all(r.grad_gains == 0)


def test_design_record_round_trip(tmp_path, c4_design):
    ds = design_dataset(c4_design)
    path = save_dataset(ds, tmp_path / "d.nc")
    back = open_dataset(path)
    assert back["gains"].dims == ("lag", "input", "sensor")
    problem, controller, G = recorded_gains(back)
    assert (problem, controller) == ("four-storey", "C4")
    np.testing.assert_array_equal(G, c4_design.layout.gain_matrices(c4_design.gains))
    back_ctl = read_controller(path, c4_design.problem)
    np.testing.assert_array_equal(back_ctl.gains, c4_design.gains)
    assert float(back["pf_robust"]) == c4_design.pf
    assert list(back["parameter"].values) == c4_design.problem.uncertain
    assert not list(tmp_path.glob(".*tmp"))     # no temporary file left behind


def test_same_seed_same_design(four_storey, c4_design):
    again = design(four_storey, "C4", starts=2, seed=1)
    np.testing.assert_array_equal(again.gains, c4_design.gains)


FILTERED = """
[parameters.omega_c]
nominal = 60.0
design = { lower = 10.0, upper = 300.0 }

[[sensors]]
name = "x_4f"
kind = "displacement"
floor = 4
noise_std = 1.0e-4
cutoff = "omega_c"

[controllers.C2f]
sensors = ["x_4f"]
lags = [0]
"""


def test_design_parameter_filter_cutoff_is_optimised_with_the_gains(tmp_path):
    """ω_c of a low-pass filtered roof sensor (H_i, eq. 4) as a design parameter: the outer
    search returns a value no worse than the range's ends and its nominal value, each with
    its gains re-optimised; the record carries it, and --design applies it."""
    import json

    from click.testing import CliRunner

    from rbrc_cosim.cli import cli
    from rbrc_cosim.designer.optimiser import optimise_gains
    from rbrc_cosim.model.loading import builtin_text, parse_problem
    text = builtin_text("four-storey") + FILTERED
    p = parse_problem(text, "four-storey-filtered")
    d = design(p, "C2f")
    w = d.design_values["omega_c"]
    assert 10.0 <= w <= 300.0
    for other in (10.0, 60.0, 300.0):
        e = optimise_gains(p.with_values({"omega_c": other}), "C2f", starts=1, initial=d.gains)
        assert d.pf <= e.pf * 1.01, (w, d.pf, other, e.pf)
    path = tmp_path / "four-storey-filtered.toml"
    path.write_text(text)
    save_dataset(design_dataset(d), tmp_path / "d.nc")
    assert open_dataset(tmp_path / "d.nc")["design_value"].sel(design_parameter="omega_c") == w
    r = CliRunner().invoke(cli, ["evaluate", str(path), "--design", str(tmp_path / "d.nc"),
                                 "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["pf_robust"] == pytest.approx(d.pf, rel=1e-6)


def test_differentiator_sensor_is_H_d_of_the_velocity():
    """The sensor path of a differentiator (eq. 4) has the transfer function
    H_d(iω) = ω0² iω / (ω0² - ω² + √2 ω0 iω) from the floor velocity, computed here from the
    assembled A and the output row, and is ≈ iω (a derivative) well below ω0."""
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.plant import build_plant
    from rbrc_cosim.model.loading import builtin_text, parse_problem
    w0 = 400.0
    p = parse_problem(builtin_text("four-storey") + f"""
[[sensors]]
name = "a_1d"
kind = "acceleration"
floor = 1
noise_std = 0.0
cutoff = {w0}
filter = "differentiator"
""", "d")
    plant = build_plant(p, parameter_values(p))
    k = plant.n - 2                                     # the filter's two states
    Af = plant.A[k:, k:]
    bf = plant.A[k:, 5]                                 # driven by v_1 (state 5)
    cf = plant.rows["a_1d"][0][0, k:]
    assert np.all(plant.A[k:, :5] == 0) and np.all(plant.A[k:, 6:k] == 0)
    for w in (1.0, 12.6, 60.0, 400.0, 2000.0):
        h = cf @ np.linalg.solve(1j * w * np.eye(2) - Af, bf)
        exact = w0**2 * 1j * w / (w0**2 - w**2 + np.sqrt(2) * w0 * 1j * w)
        assert h == pytest.approx(exact, rel=1e-12)
    # at 2 Hz, ω/ω0 = 0.03: a derivative with a √2·0.03 ≈ 4.5 % phase lag
    assert abs(cf @ np.linalg.solve(1j * 12.6 * np.eye(2) - Af, bf) / (12.6j) - 1) < 0.05


@pytest.fixture(scope="module")
def c3_design(four_storey):
    return design(four_storey, "C3")


def test_design_is_a_minimum_judged_afresh(four_storey, c3_design):
    """C3's optimum lies far along a nearly flat valley (the lags' second difference,
    gains of about ±1300 from a start at zero). At the returned gains, judged with cold
    design-point searches, no step along a coordinate (1e-4 of the largest gain) or
    along the valley (1e-2) lowers P(F|Θ), and the slope across each pair of steps is
    small against the curvature between them (a design stopped short of the optimum
    has a slope there)."""
    _, rm = models(four_storey, "C3")
    g = c3_design.gains
    base = rm.laplace(g).log_pf
    assert base == pytest.approx(c3_design.robust.log_pf, abs=1e-9)
    valley = np.array([1.0, -2.0, 1.0]) / np.sqrt(6.0)
    for e, rel in [*((e, 1e-4) for e in np.eye(3)), (valley, 1e-2)]:
        step = rel * np.abs(g).max() * e
        up, down = rm.laplace(g + step).log_pf, rm.laplace(g - step).log_pf
        assert min(up, down) > base
        assert abs(up - down) < 0.1 * (up + down - 2 * base)


def test_newton_start_reaches_the_identity_starts_optimum(four_storey, monkeypatch):
    """The BFGS runs to convergence start from a finite-difference Hessian of J, and the
    design gradient takes its Hessian from the previous gains' eigenbasis; without either
    (the identity start, the Hessian on separate points: the procedure before 2026-12-21)
    C1 ends at the same optimum, in more than twice the evaluations."""
    from rbrc_cosim.designer import optimiser
    from rbrc_cosim.reliability import robust
    fast = design(four_storey, "C1")
    monkeypatch.setattr(robust, "SHARED_POINTS", 10**6)
    monkeypatch.setattr(optimiser._GainSearch, "newton_metric", lambda *a, **k: None)
    converge = optimiser._GainSearch.converge      # and no metric passed on between starts
    monkeypatch.setattr(optimiser._GainSearch, "converge",
                        lambda self, *a, metric=None, **k: converge(self, *a, **k))
    slow = design(four_storey, "C1")
    assert fast.pf == pytest.approx(slow.pf, rel=2e-6)
    # along the optimum's flattest direction the gains are fixed only to the optimiser's
    # tolerance: a few parts in 1e3 of the largest
    np.testing.assert_allclose(fast.gains, slow.gains, atol=5e-3 * np.abs(slow.gains).max())
    assert 2 * len(fast.history) < len(slow.history)


def test_second_finishing_start_stops_in_the_first_optimum(four_storey, monkeypatch):
    """The second start to finish stops where it enters the first's optimum (within
    BASIN of its J by the first's quadratic model and by its own value): C4 ends at the
    same P(F|Θ) as when it runs to convergence, in fewer evaluations."""
    from rbrc_cosim.designer import gain_search
    stopped = design(four_storey, "C4")
    monkeypatch.setattr(gain_search, "BASIN", 0.0)       # never entered: runs to the end
    full = design(four_storey, "C4")
    assert stopped.pf == pytest.approx(full.pf, rel=1e-6)
    np.testing.assert_allclose(stopped.gains, full.gains, atol=5e-3 * np.abs(full.gains).max())
    assert len(stopped.history) < len(full.history)
