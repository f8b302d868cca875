"""Exact state-space stepping, sample by sample, with coefficients that may change between samples.

This is the per-sample model of the node and of ``tire-start replay``; the analysis's whole-record
simulator (:mod:`tire_start_ros.model.simulator`) takes the same matrices and the same step.
Inputs are held from their stamp to the next one (zero-order hold, contract §1), so the step from
t_n to t_n + dt is exact: z <- Phi z + Gamma u with (Phi, Gamma) from
:func:`~tire_start_ros.model.state_space.discretize`.

When c1, k1 or the masses change, positions and velocities are continuous; the internal
coordinate w = v1 - (k1/m1) zr is re-derived from the physical v1 so no spurious impulse enters.
(Phi, Gamma) are cached per (parameters, dt), so a steady sample rate with slowly updated
coefficients costs one 4x4 product per sample plus one small eigen-decomposition per update.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.state_space import (
    Rows,
    W,
    internal_state,
    physical_state,
    step_rows,
    zoh_step,
)


class StateSpaceStepper:
    """Quarter-car state with held inputs; ``advance(dt)`` moves it forward exactly.

    The per-sample path works on plain Python floats (:func:`zoh_step`); the matrices come from
    numpy once per (params, dt).
    """

    def __init__(self, params: QuarterCarParams, cache_size: int = 8) -> None:
        self._params = params
        self._z: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # [x1, w, x2, v2]
        self._u = (0.0, 0.0, 0.0)
        self._cache: dict[float, Rows] = {}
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
        self._z = (float(z[0]), float(z[1]), float(z[2]), float(z[3]))

    def set_inputs(self, force: float, road_height: float = 0.0, actuator_force: float = 0.0) -> None:
        """Hold new input values from now on. A road step makes v1 jump by (k1/m1) dzr."""
        self._u = (float(force), float(road_height), float(actuator_force))

    def set_params(self, params: QuarterCarParams) -> None:
        """New coefficients from now on, keeping positions and velocities."""
        if params == self._params:
            return
        z = list(self._z)
        v1 = z[W] + self._params.k1 / self._params.m1 * self._u[1]
        self._params = params
        self._cache.clear()
        z[W] = v1 - params.k1 / params.m1 * self._u[1]
        self._z = (z[0], z[1], z[2], z[3])

    def advance(self, dt: float) -> None:
        """Move the state forward by dt seconds under the held inputs."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        if dt == 0.0:
            return
        rows = self._cache.get(dt)
        if rows is None:
            rows = self._discretization(dt)
        self._z = zoh_step(rows, self._z, self._u)

    def _discretization(self, dt: float) -> Rows:
        """Rows of [Phi | Gamma] for this dt, cached (a steady rate needs one entry)."""
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        rows = self._cache[dt] = step_rows(self._params, dt)
        return rows
