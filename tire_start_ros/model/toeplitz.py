"""The seed's discretisation, done faithfully: midpoint rectangles turn eq. 7 into A F = x (eq. 8).

A is N x N lower triangular Toeplitz, A[n, k] = K(t_n - t_{k+1/2}) dt for k < n and 0 otherwise,
so x(t_n) depends only on inputs before t_n (contract §1). Dense, O(N^2) memory and time: it is the
reference the fast forms are checked against, and what the inverse problem solves.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import toeplitz

from tire_start_ros.model.kernels import Kernel
from tire_start_ros.model.laplace import INPUTS, OUTPUTS
from tire_start_ros.model.params import QuarterCarParams

# A dense float64 matrix larger than this is refused rather than swapping the machine.
MAX_MATRIX_BYTES = 6 * 1024**3


class ToeplitzTooLargeError(ValueError):
    """The dense matrix would not fit the memory budget."""


def check_size(n: int, max_bytes: int = MAX_MATRIX_BYTES) -> None:
    need = 8 * n * n
    if need > max_bytes:
        raise ToeplitzTooLargeError(
            f"toeplitz method: N = {n} samples needs a {need / 1024**3:.1f} GiB matrix "
            f"(limit {max_bytes / 1024**3:.1f} GiB); use --method convolution, which computes "
            "the same sum in O(N)"
        )


def toeplitz_matrix(
    params: QuarterCarParams, dt: float, n: int, output: str = "x1", input: str = "force",
    kernel: Kernel | None = None, max_bytes: int = MAX_MATRIX_BYTES,
) -> np.ndarray:
    """The matrix A of eq. 8 for one output and one input."""
    check_size(n, max_bytes)
    kernel = kernel or Kernel(params)
    k = kernel.midpoint_samples(dt, n - 1)[:, OUTPUTS.index(output), INPUTS.index(input)] * dt
    column = np.concatenate(([0.0], k))
    return toeplitz(column, np.zeros(n))


def simulate_toeplitz(
    params: QuarterCarParams, dt: float, u: np.ndarray, max_bytes: int = MAX_MATRIX_BYTES
) -> np.ndarray:
    """x = A u summed over the inputs present; returns (N, 2) for outputs [x1, x2].

    u has shape (N, 3) with columns [force, road_height, actuator_force]; all-zero columns are
    skipped, so the common force-only case builds two matrices, one at a time.
    """
    u = np.asarray(u, dtype=float)
    n = u.shape[0]
    check_size(n, max_bytes)
    kernel = Kernel(params)
    y = np.zeros((n, len(OUTPUTS)))
    for j, name in enumerate(INPUTS):
        if not np.any(u[:, j]):
            continue
        for i, out in enumerate(OUTPUTS):
            y[:, i] += toeplitz_matrix(params, dt, n, out, name, kernel, max_bytes) @ u[:, j]
    return y
