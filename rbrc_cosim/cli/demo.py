"""``rbrc demo``: Example 1 end to end."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import cli
from rbrc_cosim.cli.format import demo_text, emit
from rbrc_cosim.cli.options import OUTPUT_FOLDER, json_option, seed_option


@cli.command()
@click.option("--out", "out_dir", default="rbrc-demo", show_default=True,
              type=OUTPUT_FOLDER)
@click.option("--quick", is_flag=True, help="short records and chains (a smoke test)")
@seed_option()
@json_option
def demo(out_dir, quick, seed, as_json):
    """Design, co-simulate, identify, redesign and evaluate: Example 1 end to end."""
    from rbrc_cosim.demo import run_demo
    r = run_demo(out_dir, quick=quick, seed=seed, quiet=as_json)
    emit(r.to_dict(), as_json, demo_text(r))
