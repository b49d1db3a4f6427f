"""``rbrc export``: what the package designs, in a form other tools run."""

from __future__ import annotations

from pathlib import Path

import click

from rbrc_cosim.cli.app import Group, cli
from rbrc_cosim.cli.format import emit
from rbrc_cosim.cli.options import (OUTPUT, controller_options, gain_options, json_option,
                                    problem_option)
from rbrc_cosim.errors import ParameterError


@cli.group(cls=Group)
def export():
    """Export a designed controller, or the built-in plant, for other FMI tools."""


@export.command("controller")
@click.argument("problem")
@gain_options
@click.option("--out", required=True, type=OUTPUT, help="the controller FMU (.fmu)")
@click.option("--zero-gains", is_flag=True, help="export a controller whose gains are all "
              "zero (it commands nothing): refused without this word")
@json_option
def export_controller(problem, controller, gains, design_path, out, zero_gains, as_json):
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
    build(prob, ctl, out, zero_gains=zero_gains)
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


@export.command("plant")
@click.argument("problem")
@click.option("--structure", type=click.Choice(["nominal", "actual"]), default="nominal",
              show_default=True, help="the parameter values written into the FMUs")
@click.option("--out", required=True, type=OUTPUT, help="the [plant] section (.toml)")
@json_option
def export_plant(problem, structure, out, as_json):
    """The built-in plant as a [plant] section: the system of FMUs that `rbrc simulate`
    runs for this problem (structure, actuators, sensor filter stages as builtin: FMUs,
    their connections, sensors and quantities), with its parameter values at the nominal
    or actual θ. Appended to the problem file, it gives the same run; edit it to put your
    own FMU in place of one of ours."""
    from rbrc_cosim.io.atomic import atomic_path
    from rbrc_cosim.model.builtin_plant import builtin_system
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.system import plant_toml
    from rbrc_cosim.version import __version__

    prob = problem_option(problem)
    if prob.plant is not None:
        raise ParameterError("problem", f"'{problem}' already has a [plant] section; "
                             "the built-in plant is the one a problem without it runs")
    values = parameter_values(prob, structure)
    system = builtin_system(prob, values, "controlled")
    header = (f"The built-in plant of '{problem}' as a [plant] section, written by "
              f"rbrc-cosim {__version__}.\n"
              f"Parameter values are numbers at the {structure} θ: this plant does not "
              "follow [parameters]\n(write { parameter = NAME, scale = S } to let it).")
    text = plant_toml(system, header)
    with atomic_path(out) as tmp:
        Path(tmp).write_text(text)
    comps = list(system.components)
    emit({"out": str(out), "structure": structure, "components": comps,
          "connections": len(system.connections), "sensors": list(system.sensors),
          "quantities": list(system.quantities)}, as_json,
         f"written: {out} ({len(comps)} components: {', '.join(comps)}; "
         f"{len(system.connections)} connections)")
