"""The seed's midpoint sum (eq. 8) computed recursively, O(1) per sample.

Because K(t) = sum_j r_j exp(s_j t), the midpoint sum
    x(t_n) = sum_{k<n} K(t_n - t_{k+1/2}) u_k dt = dt sum_j r_j exp(s_j dt/2) S_j[n]
needs only four running sums S_j[n] = exp(s_j dt) S_j[n-1] + u_{n-1}. This is the same number as
the Toeplitz product, to rounding, in O(N) time and memory instead of O(N^2).

Why this form cannot follow a tire that warms up: the sums S_j belong to one set of poles. If c1
or k1 change at t_m, the true response is no longer a convolution at all (the system is time
varying), and swapping the kernel re-weights the whole past input as if the new coefficients had
always held. The physical state (positions and velocities) is what carries over a coefficient
change; see :mod:`tire_start_ros.model.stepper`.
"""

from __future__ import annotations

import numpy as np

from tire_start_ros.model.kernels import Kernel
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import simulate_recursion
from tire_start_ros.model.state_space import midpoint_discretize, state_matrices


def simulate_convolution(params: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """(N, 2) outputs [x1, x2] for inputs u (N, 3), identical in value to the Toeplitz form."""
    from scipy.signal import lfilter  # scipy.signal costs ~0.5 s to import: only when used

    u = np.asarray(u, dtype=float)
    kernel = Kernel(params)
    if kernel.form == "matrix":  # repeated poles: the confluent limit of the same sum
        A, B, C = state_matrices(params)
        Phi, Gamma = midpoint_discretize(A, B, dt)
        return simulate_recursion(Phi, Gamma, C, u)[0]
    lam = np.exp(kernel.poles * dt)
    gain = dt * np.exp(kernel.poles * dt / 2)  # (4,)
    y = np.zeros((u.shape[0], 2))
    for j in range(u.shape[1]):
        if not np.any(u[:, j]):
            continue
        for pole in range(len(lam)):
            S = lfilter([0.0, 1.0], [1.0, -lam[pole]], u[:, j].astype(complex))
            y += np.outer(S, kernel.weights[:, j, pole] * gain[pole]).real
    return y


class RecursiveConvolution:
    """The same sum one sample at a time (uniform dt, constant coefficients): O(1) per call."""

    def __init__(self, params: QuarterCarParams, dt: float) -> None:
        kernel = Kernel(params)
        if kernel.form == "matrix":
            raise ValueError("repeated poles: use the state-space stepper for per-sample use")
        self._lam = np.exp(kernel.poles * dt)
        self._weights = kernel.weights * (dt * np.exp(kernel.poles * dt / 2))  # (2, 3, 4)
        self._S = np.zeros((3, 4), dtype=complex)

    def push(self, u: np.ndarray) -> np.ndarray:
        """Return x(t_n) (before u_n acts), then take u_n into the sums."""
        x = np.einsum("iuj,uj->i", self._weights, self._S).real
        self._S = self._S * self._lam + np.asarray(u, dtype=float)[:, None]
        return x
