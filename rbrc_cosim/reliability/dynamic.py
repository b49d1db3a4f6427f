"""A dynamic controller closed around the plant (issue 27): eqs. (15)-(19) with the
controller's own state in place of the readings' history.

With x_c[k+1] = A_c x_c[k] + B_c z[k], u[k] = C_c x_c[k] + D_c z[k] and z[k] = L₀ v[k] + n[k],
the augmented state U = [v; x_c] evolves as

    U[k+1] = [[Ā + B̄_c D_c L₀, B̄_c C_c], [B_c L₀, A_c]] U[k] + [B̄; 0] w[k] + [B̄_c D_c; B_c] n[k]

and u[k] = [D_c L₀, C_c] U[k] + D_c n[k]. Each law gives its K_U, K_n and the rows of its
own state's update, as the output feedback of
:class:`~rbrc_cosim.reliability.discrete.Layout` does, and the plant's rows are assembled
once around them, so the Lyapunov pair (eq. 20), the
moments (eq. 21), Rice's rates and the robust integral (eq. 28) serve both unchanged. The
output feedback of eq. (12) is this with x_c the readings' history (A_c a shift, C_c =
[G_1 … G_Np], D_c = G_0): the tests check the two routes against each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rbrc_cosim.model.state_space import ControllerMatrices


@dataclass(frozen=True)
class StateSpaceLaw:
    """A fixed dynamic controller on ``sensors``: it has no free gains (``n_free`` = 0);
    its matrices are its design."""

    sensors: tuple[str, ...]
    matrices: ControllerMatrices
    actuators: tuple[str, ...] = ("amd",)   # the rows of C_c, D_c
    outputs: tuple[str, ...] = ("amd",)     # the problem's actuators: the rows of u

    dynamic = True
    lags: tuple[int, ...] = ()
    n_free = 0
    n_p = 0

    @classmethod
    def of(cls, problem, name: str) -> "StateSpaceLaw":
        config = problem.controller_config(name)
        return cls(tuple(config.sensors), config.matrices, tuple(problem.commanded(name)),
                   tuple(problem.actuator_names))

    @property
    def n_u(self) -> int:
        return len(self.outputs)

    def output_rows(self) -> np.ndarray:
        """E (n_u × the controller's outputs): u = E (C_c x_c + D_c z)."""
        E = np.zeros((self.n_u, len(self.actuators)))
        for j, a in enumerate(self.actuators):
            E[self.outputs.index(a), j] = 1.0
        return E

    @property
    def n_o(self) -> int:
        return len(self.sensors)

    @property
    def n_state(self) -> int:
        return self.matrices.order

    @property
    def feeds_back(self) -> bool:
        return True

    def labels(self) -> list[str]:
        return []

    def feedback(self, L0: np.ndarray, gains, dtype):
        """(K_U, K_n, S, S_n) as :meth:`Layout.feedback`: u[k] = [D_c L₀, C_c] U[k] +
        D_c n[k], x_c[k+1] = [B_c L₀, A_c] U[k] + B_c n[k]; ``gains`` is empty."""
        m = self.matrices
        n, nc = L0.shape[-1], m.order
        batch = L0.shape[:-2]
        dtype = np.result_type(dtype, L0)
        E = self.output_rows()
        KU = np.zeros(batch + (self.n_u, n + nc), dtype)
        KU[..., :n] = E @ m.D @ L0
        KU[..., n:] = E @ m.C
        S = np.zeros(batch + (nc, n + nc), dtype)
        S[..., :n] = m.B @ L0
        S[..., n:] = m.A
        return KU, E @ m.D, S, m.B
