"""Measured data on one uniform time grid: the analysis's input, whatever it came from.

A :class:`Dataset` holds inputs held per sample (the contract's zero-order hold) and the measured
outputs at the same instants. Bags are turned into Datasets by
:func:`tire_start_ros.analysis.load.load_bag`; the generator and the tests build them directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Dataset:
    """Uniformly sampled data, SI units. Absent signals are None (inputs absent are zero)."""

    t: np.ndarray  # (N,) s, uniform, t[k] = t[0] + k*dt
    force: np.ndarray  # (N,) N, wheel force F (zeros when the bag has none)
    road_height: np.ndarray  # (N,) m, zr
    actuator_force: np.ndarray  # (N,) N, Fa
    x1: np.ndarray | None  # (N,) m, measured wheel displacement
    x2: np.ndarray | None  # (N,) m, measured body displacement
    ambient_c: np.ndarray | None = None  # (N,) °C
    speed: np.ndarray | None = None  # (N,) m/s
    tire_temperature_c: np.ndarray | None = None  # (N,) °C, measured (TPMS)
    tire_pressure_pa: np.ndarray | None = None  # (N,) Pa gauge, measured (TPMS)
    source: str = ""
    notes: list[str] = field(default_factory=list)  # what loading did (resampling, gaps, ...)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def inputs(self) -> np.ndarray:
        """(N, 3) = [force, road_height, actuator_force], as the model core takes them."""
        return np.column_stack([self.force, self.road_height, self.actuator_force])

    @property
    def outputs(self) -> dict[str, np.ndarray]:
        """The measured outputs present, by name."""
        return {k: v for k, v in (("x1", self.x1), ("x2", self.x2)) if v is not None}

    def slice(self, start: int, stop: int) -> Dataset:
        """Samples [start, stop) as a new Dataset (the same grid)."""
        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[start:stop]

        return Dataset(self.t[start:stop], self.force[start:stop], self.road_height[start:stop],
                       self.actuator_force[start:stop], cut(self.x1), cut(self.x2), cut(self.ambient_c),
                       cut(self.speed), cut(self.tire_temperature_c), cut(self.tire_pressure_pa),
                       self.source, list(self.notes))
