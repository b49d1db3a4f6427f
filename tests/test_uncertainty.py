"""One value type for the θ a verb uses (rbrc_cosim.model.uncertainty): every form a user
can give reaches the same numbers as the value it names, what a verb does not take is one
error naming what it does, and ``draws`` means θ draws in every verb's signature."""

import inspect

import numpy as np
import pytest
from click.testing import CliRunner

import rbrc_cosim as r
from rbrc_cosim.cli import cli
from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.model.priors import FittedGaussian, PriorSet
from rbrc_cosim.model.uncertainty import (Actual, Draws, Nominal, Posterior, Prior,
                                          load_posterior, posterior_draws, theta_of)

from .golden_cases import GOLDEN

POSTERIOR = GOLDEN / "posterior.nc"
ALL = (Nominal, Actual, Prior, Draws, Posterior, FittedGaussian)


@pytest.fixture(scope="module")
def ex1():
    return r.load_problem("four-storey")


def test_words_files_datasets_and_arrays_become_values(ex1):
    assert isinstance(theta_of("nominal", ex1, ALL), Nominal)
    assert isinstance(theta_of("actual", ex1, ALL), Actual)
    assert isinstance(theta_of("prior", ex1, ALL), Prior)
    from_file = theta_of(str(POSTERIOR), ex1, ALL)
    assert isinstance(from_file, Posterior) and from_file.label == str(POSTERIOR)
    from_ds = theta_of(load_posterior(POSTERIOR, ex1), ex1, ALL)
    np.testing.assert_array_equal(from_ds.draws(ex1).values, from_file.draws(ex1).values)
    rows = np.ones((3, len(ex1.uncertain)))
    assert isinstance(theta_of(rows, ex1, ALL), Draws)
    given = Draws(rows, "mine")
    assert theta_of(given, ex1, ALL) is given


def test_the_vectors_are_the_parameters_stated_values(ex1):
    nominal = [ex1.parameters[n].nominal for n in ex1.uncertain]
    actual = [ex1.parameters[n].actual for n in ex1.uncertain]
    np.testing.assert_array_equal(Nominal().vector(ex1), nominal)
    np.testing.assert_array_equal(Actual().vector(ex1), actual)
    assert not np.array_equal(nominal, actual)


def test_thinning_is_evenly_spaced_and_posterior_draws_flatten_the_chains(ex1):
    post = load_posterior(POSTERIOR, ex1)
    flat = posterior_draws(post, ex1.uncertain)
    k = ex1.uncertain[0]
    assert len(flat) == post[k].size
    np.testing.assert_array_equal(flat[:, 0], post[k].values.ravel())
    thin = Posterior(post).draws(ex1, 5).values
    idx = np.linspace(0, len(flat) - 1, 5).round().astype(int)
    np.testing.assert_array_equal(thin, flat[idx])
    assert Draws(flat).thinned(10 ** 9).values.shape == flat.shape


def test_the_fitted_gaussian_is_the_draws_moments(ex1):
    post = Posterior.read(POSTERIOR, ex1)
    g = post.fitted(ex1)
    u = PriorSet(ex1).to_standard(post.draws(ex1).values)
    np.testing.assert_allclose(g.mean, u.mean(0))
    np.testing.assert_allclose(g.cov, np.cov(u, rowvar=False))


@pytest.mark.parametrize("value,allowed,words", [
    ("prior", (Nominal, Actual), ["'prior'", "'nominal' or 'actual'"]),
    ("nominal", (Prior, Actual, Draws, Posterior), ["'nominal'", "posterior record"]),
    ("somewhere.nc", (Nominal, Actual), ["somewhere.nc", "'nominal' or 'actual'"]),
    (np.ones((4, 2)), (Prior, Draws), ["shape (4, 2)"]),
    (np.full((2, 8), np.nan), (Draws,), ["finite"]),
    (3.5, (Prior, Draws), ["float"]),
    ("", (Prior, Posterior), ["empty"]),
])
def test_what_a_verb_does_not_take_is_named(ex1, value, allowed, words):
    with pytest.raises(ParameterError) as e:
        theta_of(value, ex1, allowed)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_a_posterior_of_another_problem_is_refused(ex1, tmp_path):
    amd = r.load_problem("amd-benchmark")
    with pytest.raises(ProblemError, match="for problem"):
        theta_of(str(POSTERIOR), amd, (Posterior,))


def test_prior_needs_uncertain_parameters(ex1):
    known = ex1.model_copy(update={"parameters": {
        k: v.model_copy(update={"prior": None}) for k, v in ex1.parameters.items()}})
    if known.uncertain:
        pytest.skip("the problem keeps uncertain parameters without priors")
    with pytest.raises(ParameterError, match="uncertain parameters"):
        theta_of("prior", known, (Prior,))


def test_every_form_gives_the_same_evaluation(ex1):
    c3 = r.Controller.of(ex1, "C3")
    for word, value in (("nominal", Nominal()), ("actual", Actual())):
        a, b = r.evaluate(ex1, c3, word), r.evaluate(ex1, c3, value)
        assert a.pf_conditional == b.pf_conditional
        assert a.to_dict()["theta"] == word
    assert r.evaluate(ex1, c3, "nominal").pf_conditional != \
        r.evaluate(ex1, c3, "actual").pf_conditional


def test_design_over_draws_is_the_average_over_them(ex1):
    """A design over Draws reports the average of P(F|θ) over exactly those rows (an
    independent evaluation of each row), and a Posterior is its draws."""
    post = Posterior.read(POSTERIOR, ex1)
    D = post.draws(ex1, 6)
    d = r.design(ex1, "C1", theta=D)
    from rbrc_cosim.reliability.conditional import ConditionalModel
    cond = ConditionalModel(ex1, d.controller.layout)
    mean = np.mean([cond.evaluate(t, d.gains).pf for t in D.values])
    assert d.pf == pytest.approx(mean, rel=1e-9)
    same = r.redesign(ex1, "C1", post, n_draws=6)
    np.testing.assert_allclose(same.gains, d.gains, rtol=1e-9)


def test_validate_and_fragility_take_the_same_values(ex1):
    c = r.Controller.of(ex1, "C2", [60.0])
    kw = dict(samples=3, duration=1.0, warmup=0.5, poisson_check=False)
    a = r.validate(ex1, c, theta="actual", **kw)
    b = r.validate(ex1, c, theta=Actual(), **kw)
    np.testing.assert_array_equal(a["peak"].values, b["peak"].values)
    rows = Posterior.read(POSTERIOR, ex1).draws(ex1)
    p = r.validate(ex1, c, theta=str(POSTERIOR), **kw)
    q = r.validate(ex1, c, theta=rows, **kw)
    np.testing.assert_array_equal(p["theta"].values, q["theta"].values)
    assert all(any(np.array_equal(t, row) for row in rows.values) for t in p["theta"].values)
    with pytest.raises(ParameterError, match="nominal"):
        r.validate(ex1, c, theta="nominal", **kw)


def test_no_verb_calls_a_count_draws():
    """``draws`` is θ draws wherever it appears; a number of them is ``n_draws``."""
    for name in r.VERBS:
        obj = getattr(r, name)
        if not callable(obj) or inspect.isclass(obj):
            continue
        params = inspect.signature(obj).parameters
        assert "draws" not in params, (name, "takes θ through `theta`, counts as n_draws")
        assert "density" not in params and "which" not in params, name


@pytest.mark.parametrize("args,words", [
    (["evaluate", "four-storey", "-c", "C3", "--theta", "prior"], ["prior", "nominal"]),
    (["validate", "four-storey", "-c", "C3", "--theta", "nominal", "--out", "{tmp}/v.nc"],
     ["'nominal'", "posterior record"]),
    (["validate", "four-storey", "-c", "C3", "--theta", "{tmp}/none.nc", "--out",
      "{tmp}/v.nc"], ["none.nc"]),
    (["validate", "four-storey", "-c", "C3", "--method", "subset", "--theta",
      str(POSTERIOR), "--out", "{tmp}/v.nc"], ["'prior' or 'actual'"]),
    (["fragility", "four-storey-hysteretic", "-c", "C3", "--theta", "actual", "--out",
      "{tmp}/f.nc"], ["actual"]),
])
def test_the_cli_parses_theta_once(tmp_path, args, words):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2, res.output
    err = res.stderr
    assert "Traceback" not in res.output and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
