"""Accuracy of the forward methods against a fine-grid ``scipy.signal.lsim`` reference.

Used by the tests (the convergence order) and by ``make bench`` (the README's table).
"""

from __future__ import annotations

import numpy as np

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulate import input_matrix, simulate
from tire_start_ros.model.state_space import state_matrices

HORIZON_S = 0.2
REFINEMENT = 64


def lsim_zoh(params: QuarterCarParams, dt: float, u: np.ndarray) -> np.ndarray:
    """scipy's reference with the same input hold as ours (``interp=False``)."""
    from scipy import signal

    A, B, C = state_matrices(params)
    t = np.arange(len(u)) * dt
    _, y, _ = signal.lsim((A, B, C, np.zeros((2, 3))), u, t, interp=False)
    return y


def errors_for_dt(params: QuarterCarParams, dt: float, smooth: bool) -> dict[str, float]:
    """Relative error at t = 0.2 s of state-space and midpoint sum, against a 64x finer lsim.

    smooth=False: a 1 kN step, exactly piecewise constant on every grid (the held-input case).
    smooth=True: a 1 kN, 7 Hz sine sampled and held on the coarse grid; the reference is the
    response to the sine itself, so the hold's own error is included.
    """
    fine = dt / REFINEMENT

    def force(t: np.ndarray) -> np.ndarray:
        return 1000.0 * np.sin(2 * np.pi * 7.0 * t) if smooth else np.full_like(t, 1000.0)

    tf = np.arange(int(round(HORIZON_S / fine)) + 1) * fine
    ref = lsim_zoh(params, fine, input_matrix(len(tf), force=force(tf + fine / 2)))[-1]
    tc = np.arange(int(round(HORIZON_S / dt)) + 1) * dt
    uc = input_matrix(len(tc), force=force(tc))
    scale = np.abs(ref).max()
    return {
        m: float(np.abs(simulate(params, dt, uc, m)[-1] - ref).max() / scale)
        for m in ("state-space", "convolution")
    }


def convergence_table(
    params: QuarterCarParams, dts: tuple[float, ...] = (8e-4, 4e-4, 2e-4, 1e-4, 5e-5)
) -> str:
    """Markdown table of errors and the ratio of successive errors as dt halves."""
    lines = [
        "| dt [s] | step: midpoint sum | ratio | step: state-space | held sine: midpoint sum | ratio "
        "| held sine: state-space | ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    prev: tuple[dict[str, float], dict[str, float]] | None = None
    for dt in dts:
        step, sine = errors_for_dt(params, dt, False), errors_for_dt(params, dt, True)
        if prev is None:
            ratios = ("–", "–", "–")
        else:
            ratios = (f"{prev[0]['convolution'] / step['convolution']:.2f}",
                      f"{prev[1]['convolution'] / sine['convolution']:.2f}",
                      f"{prev[1]['state-space'] / sine['state-space']:.2f}")
        lines.append(
            f"| {dt:.0e} | {step['convolution']:.3e} | {ratios[0]} | {step['state-space']:.1e} | "
            f"{sine['convolution']:.3e} | {ratios[1]} | {sine['state-space']:.3e} | {ratios[2]} |"
        )
        prev = (step, sine)
    return "\n".join(lines)
