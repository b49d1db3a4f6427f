"""The designed controller as an FMI 2.0 co-simulation FMU (``rbrc export controller``):
u[k] = Σ_p G_p z[k-p] (eq. 12) at the sampling period Δt, the A/D and D/A quantisers and
the saturation of the problem's ``[cosim]`` table, all of them parameters (start values
the design's), built from ``fmus/controller_fmu.c`` by the same reproducible build as the
plant FMUs, with its sources inside.

Inputs: the controller's sensor readings, named as the problem names its sensors (the
sensor noise is the plant's, not the controller's). Output: the command ``u``, which
depends directly on the inputs (G_0). Parameters: ``G[p,j]`` (lag p = 0 … N_p, sensor j
from 1, lag-major as the design's gains), ``dt`` (fixed), ``measurement_bits``,
``measurement_range``, ``command_bits``, ``command_range`` (0 bits: no quantiser; the two
``_bits`` are Integer variables) and ``command_limit`` (0: none). ``u`` is a discrete
output: sample and hold, it changes only at the sampling instants.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from rbrc_cosim.designer.controller import Controller
from rbrc_cosim.errors import ParameterError
from rbrc_cosim.fmu.build import build_fmu
from rbrc_cosim.fmu.specs import FmuSpec, Variable
from rbrc_cosim.io.atomic import atomic_path
from rbrc_cosim.model.kinds import SENSOR_KINDS
from rbrc_cosim.model.problem import Problem


def _law_parameters(controller: Controller, names: list[str]) -> tuple[list[Variable], tuple]:
    """The law's parameters (gains G_p, or a state-space controller's A, B, C, D) and the
    defines that size them; ``names``: the commands' (one: ``[""]``, no index)."""
    sensors = list(controller.sensors)
    nu = len(names)
    row = (lambda a: "") if nu == 1 else (lambda a: f"{a + 1},")  # noqa: E731
    to = (lambda a: "") if nu == 1 else (lambda a: f" to {names[a]}")  # noqa: E731
    if not controller.layout.dynamic:
        G = controller.G                                    # (N_p + 1, N_u, N_o)
        return [Variable(f"G[{p},{row(a)}{j + 1}]", "",
                         f"gain of lag {p} on sensor {s}{to(a)} (eq. 12)", float(G[p, a, j]))
                for p in range(G.shape[0]) for a in range(nu)
                for j, s in enumerate(sensors)], (("NLAG", G.shape[0]), ("NU", nu))
    A, B, C, D = controller.state_space()
    nx = A.shape[0]
    out = [Variable(f"A[{i + 1},{k + 1}]", "", "state matrix A_c (x[k+1] = A x + B z)",
                    float(A[i, k])) for i in range(nx) for k in range(nx)]
    out += [Variable(f"B[{i + 1},{j + 1}]", "", f"input matrix B_c, sensor {s}",
                     float(B[i, j])) for i in range(nx) for j, s in enumerate(sensors)]
    out += [Variable(f"C[{a + 1},{i + 1}]", "", f"output matrix C_c (u = C x + D z){to(a)}",
                     float(C[a, i])) for a in range(nu) for i in range(nx)]
    out += [Variable(f"D[{a + 1},{j + 1}]", "", f"feedthrough D_c, sensor {s}{to(a)}",
                     float(D[a, j])) for a in range(nu) for j, s in enumerate(sensors)]
    return out, (("NXC", nx), ("NLAG", 1), ("NU", nu))


def command_names(problem: Problem) -> list[str]:
    """The controller FMU's outputs: ``u`` for one actuator, else ``u_<actuator>``."""
    acts = problem.actuator_names
    return ["u"] if len(acts) <= 1 else [f"u_{a}" for a in acts]


def controller_spec(problem: Problem, controller: Controller) -> FmuSpec:
    """The controller FMU's variables and build settings for ``controller``'s gains (or
    matrices); its design values applied to the problem first."""
    problem = controller.applied_to(problem)
    sensors = list(controller.sensors)
    if not controller.feeds_back:
        raise ValueError(f"controller '{controller.name}' feeds back no sensor: there is "
                         "nothing to export (the passive configuration has no controller)")
    opts = problem.cosim
    outs = command_names(problem)
    gains, sizes = _law_parameters(controller, outs)
    options = [("measurement_bits", "", "A/D converter bits (0: no quantiser)",
                opts.measurement_bits or 0),
               ("measurement_range", "", "A/D range ± (sensor units)",
                opts.measurement_range or 0.0),
               ("command_bits", "", "D/A converter bits (0: no quantiser)",
                opts.command_bits or 0),
               ("command_range", "", "D/A range ±", opts.command_range or 0.0),
               ("command_limit", "", "saturation |u| ≤ limit (0: none)",
                opts.command_limit or 0.0)]
    params = gains + [Variable("dt", "s", "sampling period Δt", float(problem.dt),
                               variability="fixed")]
    params += [Variable(n, u, d, float(v), type="Integer" if n.endswith("_bits") else "Real")
               for n, u, d, v in options]
    inputs = [Variable(s, SENSOR_KINDS[problem.sensor(s).kind].unit, f"reading of sensor {s}")
              for s in sensors]
    law = "C x[k] + D z[k]" if controller.layout.dynamic else "Σ_p G_p z[k-p]"
    outputs = [Variable(u, "", f"command u[k] = {law}, held over each Δt"
                        + (f" ({a})" if len(outs) > 1 else ""),
                        depends=tuple(sensors), variability="discrete")
               for u, a in zip(outs, problem.actuator_names or ["amd"])]
    ident = "Controller_" + re.sub(r"[^A-Za-z0-9_]", "_", f"{problem.name}_{controller.name}")
    init = lambda xs: "{" + ", ".join(repr(float(x)) for x in xs) + "}"  # noqa: E731
    defines = (("NZ", len(sensors)), *sizes,
               ("GAIN_DEFAULTS", init(v.start for v in gains)),
               ("DT_DEFAULT", repr(float(problem.dt))),
               ("OPTION_DEFAULTS", init(v for *_, v in options)))
    kind = "state-space" if controller.layout.dynamic else "output-feedback"
    return FmuSpec(ident[:60], "", f"{kind} controller {controller.name} of "
                   f"problem {problem.name} (Yuen & Beck 2003, eq. 12)", 0, defines,
                   tuple(params), tuple(inputs), tuple(outputs), step=float(problem.dt),
                   core="controller_fmu.c")


def export_controller(problem: Problem, controller: Controller, out: str | Path, *,
                      zero_gains: bool = False) -> Path:
    """Build the controller FMU and write it to ``out`` (atomically).

    Parameters
    ----------
    problem : Problem
    controller : Controller
        Output feedback (gains G_p) or state-space (A, B, C, D).
    out : path
    zero_gains : bool
        Export gains that are all zero (a controller that commands nothing; a
        configuration with neither given nor paper gains has them). Without this word
        they are refused: such an FMU is most often a design that was never applied.

    Returns
    -------
    Path
        ``out``: an FMI 2.0 co-simulation FMU with its C sources inside.

    Raises
    ------
    ProblemError
        A controller that feeds back no sensor (the passive configuration).
    ParameterError
        All-zero gains without ``zero_gains``.
    OSError
        ``out`` cannot be written (nothing is left half-written).

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> r.export_controller(p, r.Controller.of(p, "C3"), "c3.fmu")     # doctest: +SKIP
    """
    spec = controller_spec(problem, controller)
    if not zero_gains and not controller.layout.dynamic \
            and not any(float(g) for g in controller.gains):
        why = ("its configuration has neither given nor paper gains"
               if controller.source == "zero"
               else f"its gains ({controller.describes}) are all zero")
        raise ParameterError("zero_gains", f"controller '{controller.name}' would command "
                             f"nothing: {why}; give --design FILE or --gains, or "
                             "--zero-gains (zero_gains=True) to export it as it is")
    built = build_fmu(spec)
    with atomic_path(out) as tmp:
        shutil.copyfile(built, tmp)
    return Path(out)
