"""The documentation site's generated references (docs/reference/generate.py), checked
without building the site (.ci/run builds it with `mkdocs build --strict`): every field of
every problem-file table and every command and option of the CLI is on its page, so a new
field or option cannot be left undocumented."""

import importlib.util
from pathlib import Path

import click

DOCS = Path(__file__).resolve().parent.parent / "docs"


def generator():
    spec = importlib.util.spec_from_file_location("generate", DOCS / "reference" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_problem_file_reference_lists_every_field():
    from rbrc_cosim.model.problem import ForceActuator, Problem
    gen = generator()
    page = gen.problem_file_page()
    models = gen._models(Problem)
    assert ForceActuator in models and len(models) > 20
    for m in models:
        assert f"## {m.__name__}\n" in page
        for name in m.model_fields:
            if m is Problem and name in ("name", "folder"):
                continue
            assert f"| `{name}` |" in page, (m.__name__, name)
    assert "| `noise_std` | number | required | ≥ 0.0 |" in page     # type, default, bound


def test_the_cli_reference_lists_every_command_and_option():
    from rbrc_cosim.cli import cli
    gen = generator()
    page = gen.cli_page()
    for path, cmd in gen._commands(cli):
        assert f"## `{path}`" in page
        for p in cmd.params:
            if isinstance(p, click.Option):
                assert f"`{p.opts[0]}`" in page, (path, p.opts)
    assert "## `rbrc import opensees`" in page and "`--actuator`" in page


def test_the_records_reference_lists_a_records_variables():
    import xarray as xr
    gen = generator()
    ds = xr.Dataset({"command": (("case", "time"), [[0.0]], {"long_name": "u", "units": "N"})},
                    attrs={"kind": "run"})
    page = gen.records_page({"run": ds})
    assert "| `command` | case, time | N | u |" in page and "`kind`" in page


def test_the_readme_page_links_into_the_site():
    gen = generator()
    page = gen.readme_page("see [the CLI](docs/cli.md) and [x](docs/findings/a.md#b)")
    assert "[the CLI](cli.md)" in page and "(findings/a.md#b)" in page
