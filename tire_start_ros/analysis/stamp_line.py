"""A stream's stamps as a uniform grid: the least-squares line through stamp against sample index.

The loader (:mod:`tire_start_ros.analysis.load`) fits one per topic; its module docstring says how
the lines are used (snapping, resampling, gaps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Stamps within this fraction of a sample of their fitted line count as uniform: the samples are kept
# where they are. A tenth of a sample is far below the half-sample timing error the model's own
# zero-order hold makes, and far above float-second rounding (~1e-4 of a sample at 500 Hz).
# Assumption: scatter within it is in the stamps, not in the sampling (either way the time error is
# at most this fraction of a sample).
SNAP_TOLERANCE = 0.1


@dataclass
class StampLine:
    """A stream's stamps as a uniform grid: stamp ≈ origin + step·index (ns from the load's origin)."""

    origin: float
    step: float
    index: np.ndarray  # int64, index[0] = 0, strictly increasing (jumps at dropped samples)
    scatter: float  # max |stamp − line|, ns

    @property
    def uniform(self) -> bool:
        return self.scatter <= SNAP_TOLERANCE * self.step

    def gaps(self) -> list[tuple[float, int]]:
        """(stamp of the first missing sample, samples missing) of each gap in the index."""
        d = np.diff(self.index)
        return [(self.origin + self.step * (self.index[i] + 1), int(d[i] - 1)) for i in np.flatnonzero(d > 1)]


def least_squares(index: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    k = index.astype(float)
    dk = k - k.mean()
    step = float(np.dot(dk, t - t.mean()) / np.dot(dk, dk))
    return float(t.mean() - step * k.mean()), step


def fit_line(t: np.ndarray) -> StampLine | None:
    """The least-squares line through stamp against sample index (t strictly increasing, ns).

    Indices come from the intervals rounded to the median one (robust to a few dropped samples: the
    index jumps), then from the fitted line itself, so a median a fraction off (float stamps) does
    not accumulate over a long record. None below two samples.
    """
    if len(t) < 2:
        return None
    d = np.diff(t)
    step0 = float(np.median(d))
    index = np.concatenate([[0], np.cumsum(np.maximum(1.0, np.rint(d / step0)))]).astype(np.int64)
    origin, step = least_squares(index, t)
    for _ in range(3):
        again = np.rint((t - origin) / step).astype(np.int64)
        if np.any(np.diff(again) < 1):
            break  # stamps scattered by half a sample or more: keep the interval-based indices
        again -= again[0]
        if np.array_equal(again, index):
            break
        index = again
        origin, step = least_squares(index, t)
    scatter = float(np.max(np.abs(t - (origin + step * index))))
    if scatter > 0.5 * step:  # near no uniform grid at all: one sample per index, no gaps to speak of
        index = np.arange(len(t), dtype=np.int64)
        origin, step = least_squares(index, t)
        scatter = float(np.max(np.abs(t - (origin + step * index))))
    return StampLine(origin, step, index, scatter)
