"""Continuous state-space form of contract §1 and its exact zero-order-hold discretisation.

State z = [x1, w, x2, v2] with w = v1 - (k1/m1) zr. Writing the wheel velocity this way removes
the road velocity zr' from the equations: with a held (piecewise constant) road height, zr' is a
train of impulses and v1 jumps by (k1/m1)*dzr at each step, while w stays continuous. The inputs
are u = [F, zr, Fa]; the outputs x1 and x2 are states, so there is no direct feedthrough.

    x1' = w + (k1/m1) zr
    m1 w' = -(c1+c2) x1 - (k1+k2) w + c2 x2 + k2 v2 + F - Fa + (c1 - (k1+k2) k1/m1) zr
    x2' = v2
    m2 v2' = c2 x1 + k2 w - c2 x2 - k2 v2 + Fa + (k2 k1/m1) zr
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from tire_start_ros.model.params import QuarterCarParams

N_STATES = 4
N_INPUTS = 3
X1, W, X2, V2 = range(4)


def state_matrices(p: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) with C selecting [x1, x2]."""
    m1, m2, c1, c2, k1, k2 = p.m1, p.m2, p.c1, p.c2, p.k1, p.k2
    r = k1 / m1
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-(c1 + c2) / m1, -(k1 + k2) / m1, c2 / m1, k2 / m1],
            [0.0, 0.0, 0.0, 1.0],
            [c2 / m2, k2 / m2, -c2 / m2, -k2 / m2],
        ]
    )
    B = np.array(
        [
            [0.0, r, 0.0],
            [1.0 / m1, (c1 - (k1 + k2) * r) / m1, -1.0 / m1],
            [0.0, 0.0, 0.0],
            [0.0, k2 * r / m2, 1.0 / m2],
        ]
    )
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return A, B, C


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation for inputs held constant over each step (zero-order hold).

    Phi = exp(A dt), Gamma = int_0^dt exp(A s) ds B, both from one exponential of the block
    matrix [[A, B], [0, 0]] * dt (Van Loan), which needs no inverse of A.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def midpoint_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The seed's midpoint rectangles written as a recursion: Gamma = exp(A dt/2) B dt.

    Summing x(t_n) = sum_{k<n} K(t_n - t_{k+1/2}) u_k dt with K(t) = C exp(A t) B gives
    s_{k+1} = exp(A dt) s_k + exp(A dt/2) B dt u_k. Gamma differs from the exact ZOH Gamma by
    O(dt^3) per step, so the midpoint sum is second-order accurate.
    """
    return expm(A * dt), expm(A * (dt / 2)) @ B * dt


def physical_state(z: np.ndarray, p: QuarterCarParams, road_height: float) -> np.ndarray:
    """[x1, v1, x2, v2] from the internal state [x1, w, x2, v2] at the given road height."""
    x = np.array(z, dtype=float)
    x[W] = z[W] + p.k1 / p.m1 * road_height
    return x


def internal_state(x: np.ndarray, p: QuarterCarParams, road_height: float) -> np.ndarray:
    """Inverse of :func:`physical_state`."""
    z = np.array(x, dtype=float)
    z[W] = x[W] - p.k1 / p.m1 * road_height
    return z
