"""``rbrc export``: what the package designs, in a form other tools run."""

from __future__ import annotations

import click

from rbrc_cosim.cli.app import Group, cli
from rbrc_cosim.cli.format import emit
from rbrc_cosim.cli.options import (OUTPUT, controller_options, gain_options, json_option,
                                    problem_option)
from rbrc_cosim.errors import ParameterError


@cli.group(cls=Group)
def export():
    """Export a designed controller for other FMI tools."""


@export.command("controller")
@click.argument("problem")
@gain_options
@click.option("--out", required=True, type=OUTPUT, help="the controller FMU (.fmu)")
@json_option
def export_controller(problem, controller, gains, design_path, out, as_json):
    """The controller u[k] = Σ G_p z[k-p] (eq. 12) as an FMI 2.0 co-simulation FMU: inputs
    the sensor readings, output the command, sampled at Δt; gains, quantisers and
    saturation as parameters; C sources inside."""
    from rbrc_cosim.cosim.controller_fmu import controller_spec
    from rbrc_cosim.cosim.controller_fmu import export_controller as build

    prob, ctl = controller_options(problem_option(problem), controller, gains, design_path)
    try:
        spec = controller_spec(prob, ctl)
    except ValueError as e:
        raise ParameterError("controller", str(e)) from None
    build(prob, ctl, out)
    inputs = [v.name for v in spec.inputs]
    lags = int(dict(spec.defines)["NLAG"])
    states = int(dict(spec.defines).get("NXC", 0))
    law = f"{states} state(s)" if ctl.layout.dynamic else f"{lags} lags"
    outputs = [v.name for v in spec.outputs]       # u, or u_<actuator> for several
    emit({"out": str(out), "model": spec.model_name, "inputs": inputs, "output": outputs[0],
          "outputs": outputs, "lags": lags, "states": states,
          "gains": [float(g) for g in ctl.gains], "dt": prob.dt}, as_json,
         f"written: {out} ({spec.model_name}: inputs {', '.join(inputs)}, "
         f"output{'s' if len(outputs) > 1 else ''} {', '.join(outputs)}, "
         f"{law} at Δt = {prob.dt:g} s)")
