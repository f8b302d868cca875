"""The convolution kernels K_iu(t) of the seed's eq. 7, on a uniform grid.

Two ways to the same function, both without dividing by zero:
- the residue form sum_j A_iu(s_j)/B'(s_j) exp(s_j t), the seed's second expansion theorem, used
  when the four poles are distinct;
- the matrix form C exp(A t) B_u, used when two poles nearly coincide (relative gap below
  ``REPEATED_POLE_TOLERANCE``): there 1/B'(s_j) grows like 1/gap and the two large residues
  cancel, losing digits, while exp(A t) is the confluent (Jordan) limit of the same sum and
  stays accurate. Both are exact for distinct poles; the tests compare them.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from tire_start_ros.model.laplace import INPUTS, OUTPUTS, poles, poles_are_distinct, residues
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.state_space import state_matrices


class Kernel:
    """K_iu(t) for one quarter car: ``kernel(t)`` returns an array (len(t), 2 outputs, 3 inputs)."""

    def __init__(self, params: QuarterCarParams, force_matrix_form: bool = False) -> None:
        self.params = params
        self.poles = poles(params)
        self.form = (
            "residue" if poles_are_distinct(self.poles) and not force_matrix_form else "matrix"
        )
        if self.form == "residue":
            res = residues(params, self.poles)
            # weights[i, u, j] = A_iu(s_j) / B'(s_j)
            self.weights = np.array([[res[(o, i)] for i in INPUTS] for o in OUTPUTS])

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.form == "residue":
            e = np.exp(np.outer(t, self.poles))  # (n, 4)
            return np.einsum("nj,iuj->niu", e, self.weights).real
        A, B, C = state_matrices(self.params)
        return np.array([C @ expm(A * tk) @ B for tk in t])

    def midpoint_samples(self, dt: float, n: int) -> np.ndarray:
        """K((d - 1/2) dt) for d = 1..n: the entries of the seed's eq. 8 matrix, divided by dt."""
        if self.form == "residue":
            return self((np.arange(1, n + 1) - 0.5) * dt)
        A, B, C = state_matrices(self.params)
        Phi = expm(A * dt)
        M = expm(A * (dt / 2)) @ B
        out = np.empty((n, C.shape[0], B.shape[1]))
        for d in range(n):
            out[d] = C @ M
            M = Phi @ M
        return out

