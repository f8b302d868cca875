"""Offline simulation of the constant-coefficient quarter car by any of the three methods.

``toeplitz``     the seed's eq. 8 as a dense matrix product (faithful reference, O(N^2));
``convolution``  the same midpoint sum computed recursively (O(N), equal to rounding);
``state-space``  exact zero-order-hold stepping (O(N)); the node's method.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from tire_start_ros.model.convolution import modal_sum, simulate_convolution
from tire_start_ros.model.kernels import Kernel
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import simulate_recursion
from tire_start_ros.model.state_space import state_matrices, zoh_discretize
from tire_start_ros.model.toeplitz import simulate_toeplitz

Method = Literal["state-space", "convolution", "toeplitz"]
METHODS: tuple[str, ...] = ("state-space", "convolution", "toeplitz")
BLOCKED_FROM = 100_000  # samples: the state-space method's blocked form from here on (see below)


def input_matrix(
    n: int,
    force: np.ndarray | float | None = None,
    road_height: np.ndarray | float | None = None,
    actuator_force: np.ndarray | float | None = None,
) -> np.ndarray:
    """Stack the three inputs into (n, 3); an absent input is zero."""
    u = np.zeros((n, 3))
    for j, v in enumerate((force, road_height, actuator_force)):
        if v is not None:
            u[:, j] = v
    return u


def simulate_state_space(params: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """Exact zero-order hold for constant coefficients.

    With distinct poles and fewer than :data:`BLOCKED_FROM` samples this is the convolution form's
    modal sum with the exact weight of one held sample, int_0^dt exp(s_j tau) dtau =
    (exp(s_j dt) - 1)/s_j, in place of the midpoint rule's dt exp(s_j dt/2): the two methods differ
    only in that weight. From :data:`BLOCKED_FROM` samples on, and with (nearly) repeated poles or a
    pole at s = 0, it is the blocked state recursion of the exact ZOH matrices over the inputs that
    are not zero throughout: the same values to rounding (4e-13 relative at 10^6 samples), no
    residues and no ``scipy.signal``, whose import (0.4-1 s) cost more than the whole simulation of
    10^6 samples (issue 15: ``tire-start simulate``). Below that size the blocked form's fixed
    costs (the block Toeplitz matrix, BLAS threads waking for a small product: 8 ms instead of
    1 ms at 2·10^4 samples) would make it the slower one.
    """
    kernel = Kernel(params)
    if len(u) < BLOCKED_FROM and kernel.form == "residue" and np.all(np.abs(kernel.poles) * dt > 1e-8):
        return modal_sum(kernel, np.expm1(kernel.poles * dt) / kernel.poles, dt, u)
    A, B, C = state_matrices(params)
    Phi, Gamma = zoh_discretize(A, B, dt)
    used = np.flatnonzero(np.any(u != 0.0, axis=0))  # an input zero throughout adds nothing
    if used.size == 0:
        return np.zeros((len(u), C.shape[0]))
    return simulate_recursion(Phi, Gamma[:, used], C, u[:, used])[0]


def simulate(
    params: QuarterCarParams, dt: float, u: np.ndarray, method: Method = "state-space"
) -> np.ndarray:
    """Outputs (N, 2) = [x1, x2] at t_n = n dt for inputs u (N, 3) = [F, zr, Fa] held per sample."""
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = input_matrix(len(u), force=u)
    if u.ndim != 2 or u.shape[1] != 3:
        raise ValueError(f"inputs must have shape (N, 3) [force, road_height, actuator_force], got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError("inputs contain NaN or Inf")
    if method == "state-space":
        return simulate_state_space(params, dt, u)
    if method == "convolution":
        return simulate_convolution(params, dt, u)
    if method == "toeplitz":
        return simulate_toeplitz(params, dt, u)
    raise ValueError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
