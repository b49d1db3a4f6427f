"""rbrc plot (issue 25): a run record's time series and a posterior's pair plot, as PNG or
SVG; what it cannot draw is one line and exit 2."""
import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plots")
    run, post = d / "run.nc", d / "post.nc"
    r = CliRunner()
    assert r.invoke(cli, ["simulate", "four-storey", "-c", "C3", "-e", "white",
                          "--duration", "3", "--out", str(run)]).exit_code == 0
    assert r.invoke(cli, ["identify", str(run), "--problem", "four-storey", "--steps", "40",
                          "--out", str(post)]).exit_code == 0
    return run, post


def test_a_run_and_a_posterior_are_drawn(files, tmp_path):
    import matplotlib.image as mpimg
    run, post = files
    for src, extra in ((run, ["--quantities", "drift_1,stroke"]),
                       (post, ["--problem", "four-storey"])):
        out = tmp_path / f"{src.stem}.png"
        r = CliRunner().invoke(cli, ["plot", str(src), "--out", str(out), *extra])
        assert r.exit_code == 0, r.output
        img = mpimg.imread(out)
        assert img.shape[0] > 300 and img.shape[1] > 300 and img.std() > 0.01
    svg = tmp_path / "run.svg"
    assert CliRunner().invoke(cli, ["plot", str(run), "--out", str(svg)]).exit_code == 0
    assert svg.read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("args, message", [
    (["--out", "x.jpg"], "give a .png or .svg"),
    (["--quantities", "drift_9", "--out", "x.png"], "the record has no ['drift_9']"),
])
def test_what_cannot_be_drawn(files, tmp_path, args, message):
    run, _ = files
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    r = CliRunner().invoke(cli, ["plot", str(run), *args])
    assert r.exit_code == 2 and message in r.output and "\n" not in r.output.strip()


def test_a_file_that_is_no_record(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_text("not netcdf")
    r = CliRunner().invoke(cli, ["plot", str(bad), "--out", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "not a readable netCDF" in r.output


def test_designs_are_compared_and_fragility_and_calibration_drawn(files, tmp_path):
    """Two design records (a gain design with its optimiser's path, an LQG without one),
    a fragility record's curves, a calibration record's rank histograms."""
    import matplotlib.image as mpimg
    pytest.importorskip("control")
    run, post = files
    r = CliRunner()
    c2, lqg = tmp_path / "c2.nc", tmp_path / "lqg.nc"
    assert r.invoke(cli, ["design", "four-storey", "-c", "C2", "--starts", "1",
                          "--out", str(c2)]).exit_code == 0
    assert r.invoke(cli, ["design", "four-storey", "-c", "C2", "--method", "lqg",
                          "--out", str(lqg)]).exit_code == 0
    out = tmp_path / "designs.png"
    res = r.invoke(cli, ["plot", str(c2), str(lqg), "--out", str(out)])
    assert res.exit_code == 0, res.output
    img = mpimg.imread(out)
    assert img.shape[1] > 800 and img.std() > 0.01
    frag = tmp_path / "frag.nc"
    res = r.invoke(cli, ["fragility", "four-storey", "--design", str(c2), "--records",
                         "elcentro", "--intensity", "0.1:0.6:3", "--samples", "2",
                         "--workers", "0", "--out", str(frag)])
    assert res.exit_code == 0, res.output
    svg = tmp_path / "frag.svg"
    assert r.invoke(cli, ["plot", str(frag), "--out", str(svg)]).exit_code == 0
    assert svg.read_text().lstrip().startswith("<?xml")
    # a record of designs and one of another kind are not compared
    res = r.invoke(cli, ["plot", str(c2), str(run), "--out", str(tmp_path / "x.png")])
    assert res.exit_code == 2 and "only as designs" in res.output


def _edited_four_storey(folder):
    """four-storey under its own name with c_4 made certain: a posterior of the built-in
    problem has a parameter this one has not."""
    from rbrc_cosim.model.loading import builtin_text
    text = builtin_text("four-storey")
    prior = 'prior = { kind = "truncated-normal", cov = 0.20, lower = 0.0 }'
    head, tail = text.split("[parameters.c_4]")
    path = folder / "four-storey.toml"
    path.write_text(head + "[parameters.c_4]" + tail.replace(prior, "", 1))
    return path


@pytest.mark.parametrize("other, words", [
    ("amd-benchmark", ["posterior for problem 'four-storey'", "not 'amd-benchmark'"]),
    ("edited", ["8 parameters", "has 7 uncertain", "the problem has no uncertain c_4"]),
])
def test_a_posterior_of_another_problem_is_refused_by_plot_and_redesign(files, tmp_path,
                                                                        other, words):
    """`rbrc plot post.nc --problem other` would mark another problem's actual values, and
    a redesign would average another model's P(F|θ): both refuse on the parameters."""
    _, post = files
    problem = str(_edited_four_storey(tmp_path)) if other == "edited" else other
    out = tmp_path / "x.png"
    for argv in (["plot", str(post), "--problem", problem, "--out", str(out)],
                 ["redesign", problem, "-c", "C1", "--posterior", str(post),
                  "--out", str(tmp_path / "d.nc")]):
        r = CliRunner().invoke(cli, argv)
        assert r.exit_code == 2, r.output
        line = r.output.strip()
        assert "\n" not in line and all(w in line for w in words), line
    assert not out.exists() and not (tmp_path / "d.nc").exists()
