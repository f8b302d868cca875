"""Exact state-space stepping, sample by sample, with coefficients that may change between samples.

This is the one model code path of the node, of ``tire-start replay`` and of the analysis.
Inputs are held from their stamp to the next one (zero-order hold, contract §1), so the step from
t_n to t_n + dt is exact: z <- Phi z + Gamma u with (Phi, Gamma) from :func:`zoh_discretize`.

When c1, k1 or the masses change, positions and velocities are continuous; the internal
coordinate w = v1 - (k1/m1) zr is re-derived from the physical v1 so no spurious impulse enters.
(Phi, Gamma) are cached per (parameters, dt), so a steady sample rate with slowly updated
coefficients costs one 4x4 product per sample plus one matrix exponential per update.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.state_space import (
    W,
    internal_state,
    physical_state,
    state_matrices,
    zoh_discretize,
)

# Eigenvector matrices worse conditioned than this fall back to the block exponential.
MODAL_CONDITION_LIMIT = 1e6


def _modal_form(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """(V, lambda, V^-1, V^-1 B) of A = V diag(lambda) V^-1, or None where that is not safe.

    Then Phi(dt) = V diag(e^(lambda dt)) V^-1 and Gamma(dt) = V diag((e^(lambda dt) - 1)/lambda)
    V^-1 B exactly, a few microseconds for any dt instead of a 7x7 matrix exponential. Repeated
    poles (ill-conditioned V) or a pole at 0 use :func:`zoh_discretize`.
    """
    lam, V = np.linalg.eig(A)
    tiny_pole = np.min(np.abs(lam)) < 1e-9 * max(1.0, np.max(np.abs(lam)))
    if tiny_pole or np.linalg.cond(V) > MODAL_CONDITION_LIMIT:
        return None
    Vinv = np.linalg.inv(V)
    return V, lam, Vinv, Vinv @ B


class StateSpaceStepper:
    """Quarter-car state with held inputs; ``advance(dt)`` moves it forward exactly.

    The per-sample path works on plain Python floats (a 4x4 product in Python costs less than
    numpy's call overhead at this size); the matrices come from numpy once per (params, dt).
    """

    def __init__(self, params: QuarterCarParams, cache_size: int = 8) -> None:
        self._params = params
        self._A, self._B, _ = state_matrices(params)
        self._modal = _modal_form(self._A, self._B)
        self._z = [0.0, 0.0, 0.0, 0.0]  # [x1, w, x2, v2]
        self._u = (0.0, 0.0, 0.0)
        self._cache: dict[float, tuple[tuple[float, ...], ...]] = {}
        self._cache_size = cache_size

    @property
    def params(self) -> QuarterCarParams:
        return self._params

    @property
    def inputs(self) -> tuple[float, float, float]:
        """The held (force, road_height, actuator_force)."""
        return self._u

    @property
    def state(self) -> np.ndarray:
        """Physical state [x1, v1, x2, v2] (m, m/s)."""
        return physical_state(np.array(self._z), self._params, self._u[1])

    @property
    def physical(self) -> tuple[float, float, float, float]:
        """The same as :attr:`state`, as plain floats (the hot path)."""
        x1, w, x2, v2 = self._z
        return x1, w + self._params.k1 / self._params.m1 * self._u[1], x2, v2

    def reset(self, state: np.ndarray | None = None) -> None:
        """Back to rest (or to a given physical state), inputs zero."""
        self._u = (0.0, 0.0, 0.0)
        z = np.zeros(4) if state is None else internal_state(state, self._params, 0.0)
        self._z = [float(v) for v in z]

    def set_inputs(self, force: float, road_height: float = 0.0, actuator_force: float = 0.0) -> None:
        """Hold new input values from now on. A road step makes v1 jump by (k1/m1) dzr."""
        self._u = (float(force), float(road_height), float(actuator_force))

    def set_params(self, params: QuarterCarParams) -> None:
        """New coefficients from now on, keeping positions and velocities."""
        if params == self._params:
            return
        v1 = self._z[W] + self._params.k1 / self._params.m1 * self._u[1]
        self._params = params
        self._A, self._B, _ = state_matrices(params)
        self._modal = _modal_form(self._A, self._B)
        self._cache.clear()
        self._z[W] = v1 - params.k1 / params.m1 * self._u[1]

    def advance(self, dt: float) -> None:
        """Move the state forward by dt seconds under the held inputs."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        if dt == 0.0:
            return
        rows = self._cache.get(dt)
        if rows is None:
            rows = self._discretization(dt)
        z0, z1, z2, z3 = self._z
        u0, u1, u2 = self._u
        self._z = [r[0] * z0 + r[1] * z1 + r[2] * z2 + r[3] * z3 + r[4] * u0 + r[5] * u1 + r[6] * u2
                   for r in rows]

    def _discretization(self, dt: float) -> tuple[tuple[float, ...], ...]:
        """Rows of [Phi | Gamma] for this dt, cached (a steady rate needs one entry)."""
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        if self._modal is not None:  # jittery stamps: every dt is new, so this runs per sample
            V, lam, Vinv, VinvB = self._modal
            Phi = ((V * np.exp(lam * dt)) @ Vinv).real
            Gamma = ((V * (np.expm1(lam * dt) / lam)) @ VinvB).real
        else:
            Phi, Gamma = zoh_discretize(self._A, self._B, dt)
        rows = tuple(tuple(float(v) for v in row) for row in np.hstack([Phi, Gamma]))
        self._cache[dt] = rows
        return rows
