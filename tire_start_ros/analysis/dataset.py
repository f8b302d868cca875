"""Measured data on one uniform time grid: the analysis's input, whatever it came from.

A :class:`Dataset` holds inputs per sample (held over the step, the contract's zero-order hold, or
linear to the next sample: :attr:`Dataset.hold`) and the measured
outputs at the same instants. Bags are turned into Datasets by
:func:`tire_start_ros.analysis.load.load_bag`; the generator and the tests build them directly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from tire_start_ros.model.simulator import ZERO_ORDER
from tire_start_ros.tire.parameters import WarmupParams

# What the analysis needs to fit at all: the loader refuses less, the diagnosis checks it again on
# Datasets built by hand (one definition for both).
MIN_SAMPLES = 200
MIN_DURATION_S = 2.0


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
    # The warm-up settings of the parameter file (None: WarmupParams.from_values() defaults) and the
    # soak before the record (h, the node's `soak_hours`): the effects read them so the analysis
    # warms the tire exactly as the node would.
    warmup: WarmupParams | None = None
    soak_hours: float = 10.0
    # How the inputs went between their samples (the diagnosis chooses: analysis/diagnosis/run.py):
    # held (ZERO_ORDER, the node's and the contract's convention) or linear to the next sample
    # (FIRST_ORDER, point samples of smooth signals); every simulation of the analysis reads it here.
    hold: str = ZERO_ORDER
    # Inputs logged at other instants than the grid's (another rate, or stamps off it) are held from
    # their stamps onto the grid (contract §1). For the diagnosis's point-sample holds (FIRST_ORDER,
    # MIDPOINT; prepare.with_hold) the loader also keeps each such input's value at the grid
    # instants, linear between its own samples (None: on the grid, absent, or not loaded from a bag).
    force_at_points: np.ndarray | None = None  # (N,) N
    road_height_at_points: np.ndarray | None = None  # (N,) m
    actuator_force_at_points: np.ndarray | None = None  # (N,) N
    # The sample interval (s) of the inputs logged at another interval than the grid's, where they
    # share one (faster, or every few samples of a grid finer than theirs that also holds the
    # outputs' samples): held from their stamps, inputs sampled at points then lag by half of it
    # (None: on the grid).
    input_dt: float | None = None
    # Outputs measured at every k-th sample only (inputs logged faster: the loader keeps a grid that
    # holds their samples too); the samples between are interpolated, and the analysis compares the
    # outputs at the measured ones only (its decimation divides k or is a multiple of it).
    output_every: int = 1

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
        """Samples [start, stop) as a new Dataset (the same grid, the same settings); with outputs
        measured at every k-th sample only, ``start`` is one of those."""
        if start % self.output_every:
            raise ValueError(f"a slice from sample {start} starts between the measured outputs "
                             f"(every {self.output_every}th)")
        return self.map_signals(lambda a: a[start:stop])

    def measured_rows(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """The indices in [start, stop) where the outputs are measured (every one, or every
        :attr:`output_every`-th from sample 0)."""
        k = self.output_every
        stop = self.n if stop is None else stop
        return np.arange(-(-start // k) * k, stop, k)

    def map_signals(self, fn: Callable[[np.ndarray], np.ndarray]) -> Dataset:
        """A copy with ``fn`` applied to every per-sample array (absent ones stay None)."""
        return self.with_signals(**{name: None if getattr(self, name) is None else fn(getattr(self, name))
                                    for name in SIGNALS})

    def with_signals(self, **arrays: np.ndarray | None) -> Dataset:
        """A copy with some per-sample arrays replaced and everything else kept.

        Every Dataset-building helper (slicing, decimation, resampling, concatenation) goes through
        here, so the metadata (source, a copy of the notes, the warm-up settings, the soak) is kept
        in one place.
        """
        unknown = set(arrays) - set(SIGNALS)
        if unknown:
            raise TypeError(f"not per-sample arrays of a Dataset: {', '.join(sorted(unknown))}")
        return replace(self, **arrays, notes=list(self.notes))


# The per-sample arrays of a Dataset, in field order (t first).
SIGNALS = ("t", "force", "road_height", "actuator_force", "x1", "x2", "ambient_c", "speed",
           "tire_temperature_c", "tire_pressure_pa", "force_at_points", "road_height_at_points",
           "actuator_force_at_points")
# Each input and its values at the grid instants (the fields above), where the loader keeps them.
POINT_INPUTS = {"force": "force_at_points", "road_height": "road_height_at_points",
                "actuator_force": "actuator_force_at_points"}
