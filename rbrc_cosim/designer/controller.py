"""The controller of eq. (12), u[k] = Σ_p G_p z[k-p]: one object from the command line to
the co-simulation's loop.

A :class:`Controller` is the problem's configuration (which gains are free: the
:class:`~rbrc_cosim.reliability.discrete.Layout`), the values of its free gains and the
design parameters chosen with them (e.g. a filter cut-off). It is validated once, where a
command starts (:meth:`Controller.of`, or :func:`~rbrc_cosim.designer.record.read_controller`
from a design record), and passed down.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rbrc_cosim.errors import ParameterError
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.reliability.discrete import Layout, controller_law
from rbrc_cosim.reliability.dynamic import StateSpaceLaw

GainSource = Literal["given", "paper", "zero", "designed", "record"]


@dataclass(frozen=True)
class Controller:
    """A configuration of the problem with its gains.

    ``gains`` are the free gains, lag-major (for each free lag p, one per free entry of
    G_p: with one actuator, one per sensor); ``design_values`` the design parameters that
    go with them (applied to the problem by :meth:`applied_to`); ``source`` says where the
    gains came from.

    Raises
    ------
    ParameterError
        Gains that do not fit the configuration's free gains, or gains given to a
        state-space controller.

    Examples
    --------
    >>> import rbrc_cosim as r
    >>> p = r.load_problem("four-storey")
    >>> r.Controller.of(p, "C3").gains.size            # the paper's: lags 0-2 of x_4
    3
    >>> r.Controller.of(p, "C2", [60.0]).source
    'given'
    """

    name: str
    layout: Layout | StateSpaceLaw
    gains: np.ndarray
    design_values: dict[str, float] = field(default_factory=dict)
    source: GainSource = "given"
    label: str = ""           # how a table names the source ("design c3.nc")

    def __post_init__(self):
        g = np.asarray(self.gains, dtype=float)
        if self.layout.dynamic and g.size:
            raise ParameterError("gains", f"controller '{self.name}' is a state-space "
                                 "controller: its matrices are its gains, it takes no --gains")
        if g.shape != (self.layout.n_free,):
            per_lag = (f"{self.layout.n_o} sensors" if self.layout.n_u == 1 else
                       f"{len(self.layout.free_entries())} free entries of actuators × "
                       "sensors")
            raise ParameterError(
                "gains", f"controller '{self.name}' has {self.layout.n_free} free gains "
                f"(lag-major: {len(self.layout.lags)} lags × {per_lag}), got {g.size}")
        if not np.all(np.isfinite(g)):
            raise ParameterError("gains", f"the gains must be finite numbers, got {g.tolist()}")
        g.setflags(write=False)
        object.__setattr__(self, "gains", g)

    @classmethod
    def of(cls, problem: Problem, name: str, gains=None) -> "Controller":
        """The problem's configuration ``name`` with ``gains`` if given, else the paper's
        gains (and their design parameters) where the file gives them, else zeros."""
        config = problem.controller_config(name)
        layout = controller_law(problem, name)
        if layout.dynamic:
            return cls(name, layout, np.zeros(0) if gains is None else np.asarray(gains),
                       {}, "given", "matrices")
        if gains is not None:
            return cls(name, layout, np.asarray(gains, dtype=float), {}, "given")
        if config.paper_gains is not None:
            return cls(name, layout, np.array(config.paper_gains), dict(config.paper_parameters),
                       "paper")
        return cls(name, layout, np.zeros(layout.n_free), {}, "zero")

    def with_gains(self, gains, source: GainSource = "designed",
                   design_values: dict[str, float] | None = None) -> "Controller":
        return Controller(self.name, self.layout, np.asarray(gains, dtype=float),
                          dict(self.design_values if design_values is None else design_values),
                          source)

    def applied_to(self, problem: Problem) -> Problem:
        """The problem with this controller's design parameters set."""
        return problem.with_values(self.design_values)

    @property
    def sensors(self) -> tuple[str, ...]:
        return self.layout.sensors

    @property
    def feeds_back(self) -> bool:
        """Whether the controller reads any sensor (the passive configuration does not)."""
        return self.layout.feeds_back

    @property
    def G(self) -> np.ndarray:
        """G_0 … G_Np as an (N_p + 1, N_u, N_o) array (a row per actuator of the
        problem); fixed entries zero."""
        if self.layout.dynamic:
            raise TypeError(f"controller '{self.name}' is a state-space controller: it has "
                            "matrices, not gains G_p")
        return self.layout.gain_matrices(self.gains)

    def state_space(self):
        """The controller as (A_c, B_c, C_c, D_c), discrete, a row of C_c and D_c per
        actuator of the problem: a state-space controller's matrices, or eq. (12) with the
        readings' history as its state."""
        if self.layout.dynamic:
            m, E = self.layout.matrices, self.layout.output_rows()
            return m.A, m.B, E @ m.C, E @ m.D
        G, no = self.G, self.layout.n_o
        nc = (G.shape[0] - 1) * no               # x_c = [z[k-1], …, z[k-N_p]] (eq. 14)
        A, B = np.zeros((nc, nc)), np.zeros((nc, no))
        A[no:, :nc - no] = np.eye(nc - no)
        B[:no] = np.eye(no)[:nc]
        C = np.concatenate(list(G[1:]), axis=1) if nc else np.zeros((G.shape[1], 0))
        return A, B, C, G[0]

    def to_control(self, dt: float):
        """The controller as python-control's discrete ``StateSpace`` with sampling time
        ``dt`` (the problem's Δt), the sensors its inputs and the problem's actuators its
        outputs (:meth:`state_space`); python-control is the ``controls`` extra.

        Raises
        ------
        ProblemError
            python-control is not installed.
        ParameterError
            A sampling time that is not a positive number.
        """
        try:
            import control
        except ImportError:
            from rbrc_cosim.errors import ProblemError
            raise ProblemError("python-control is not installed: pip install "
                               "'rbrc-cosim[controls]' (or python-control)") from None
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise ParameterError("dt", f"give the sampling time in seconds (> 0), got {dt!r}")
        A, B, C, D = self.state_space()
        return control.ss(A, B, C, D, float(dt), inputs=list(self.sensors),
                          outputs=list(self.layout.outputs), name=self.name)

    @property
    def describes(self) -> str:
        """Where the gains came from, for a table: 'paper', 'design c3.nc', …"""
        return self.label or self.source
