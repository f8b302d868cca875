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


def modal_sum(kernel: Kernel, step_weight: np.ndarray, dt: float, u: np.ndarray) -> np.ndarray:
    """y[n] = sum_j r_j g_j S_j[n], S_j[n] = exp(s_j dt) S_j[n-1] + u[n-1], for every input.

    ``step_weight`` g_j is what one held sample contributes per pole: dt exp(s_j dt/2) for the
    seed's midpoint rectangles, (exp(s_j dt) - 1)/s_j for the exact zero-order hold. Poles come in
    conjugate pairs and the inputs are real, so one pole of each pair is filtered and doubled.
    """
    from scipy.signal import lfilter  # scipy.signal costs ~0.5 s to import: only when used

    lam = np.exp(kernel.poles * dt)
    upper = np.flatnonzero(kernel.poles.imag >= 0)  # one of each pair, and any real pole
    factor = np.where(kernel.poles.imag[upper] > 0, 2.0, 1.0)
    y = np.zeros((u.shape[0], 2))
    for j in range(u.shape[1]):
        uj = u[:, j]
        if not uj.any():
            continue
        uj = uj.astype(complex)
        for pole, f in zip(upper, factor, strict=True):
            S = lfilter([0.0, 1.0], [1.0, -lam[pole]], uj)
            w = f * kernel.weights[:, j, pole] * step_weight[pole]  # (2,) complex
            # Re(w S) for both outputs as one real (N, 2) @ (2, 2) product
            y += S.view(float).reshape(-1, 2) @ np.array([w.real, -w.imag])
    return y


def simulate_convolution(params: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """(N, 2) outputs [x1, x2] for inputs u (N, 3), identical in value to the Toeplitz form."""
    u = np.asarray(u, dtype=float)
    kernel = Kernel(params)
    if kernel.form == "matrix":  # repeated poles: the confluent limit of the same sum
        A, B, C = state_matrices(params)
        Phi, Gamma = midpoint_discretize(A, B, dt)
        return simulate_recursion(Phi, Gamma, C, u)[0]
    return modal_sum(kernel, dt * np.exp(kernel.poles * dt / 2), dt, u)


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
