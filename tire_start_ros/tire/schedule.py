"""The tire as the node runs it, sample by sample: one code path for the node and the analysis.

The real-time model (:class:`tire_start_ros.runtime.realtime.RealtimeSuspension`) steps its
:class:`~tire_start_ros.tire.warmup.TireWarmup` at every wheel-force sample, with the ambient
temperature and speed held since the previous one, and hands the tire's c1, k1 to the integrator
when :func:`coefficients_due` says so (every ``coefficient_update_period`` of stamp time; 0: every
sample). :func:`sampled_trajectory` does exactly that over a whole record (the same calls in the
same order), so the analysis builds c1(t), k1(t) and the flat spot's road height as the node does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import TireWarmup


def coefficients_due(stamp_ns: int, last_update_ns: int | None, period_ns: int) -> bool:
    """Whether the tire's c1, k1 go to the integrator at this sample: at least ``period_ns`` of
    stamp time since the last hand-over (or none yet)."""
    return last_update_ns is None or stamp_ns - last_update_ns >= period_ns


@dataclass(frozen=True)
class SampledTrajectory:
    """The tire per wheel-force sample n, as the node has it right after the sample.

    ``applied_*``: the c1, k1 the integrator holds from t_n to t_{n+1}; ``flat_spot_height``: the
    road-height input the flat spot adds over the same interval (m, ≤ 0); ``phase``/``max_rise``:
    what (F1)/(F2) are evaluated at; ``flat_spot_depth``: the depth the soak set (m).
    """

    temperature_c: np.ndarray
    pressure_pa: np.ndarray
    tire_stiffness: np.ndarray
    tire_damping: np.ndarray
    applied_stiffness: np.ndarray
    applied_damping: np.ndarray
    flat_spot_height: np.ndarray
    phase: np.ndarray
    max_rise: np.ndarray
    flat_spot_depth: float
    tire: TireWarmup  # the model after the last sample (its laws, for vectorised evaluation)


def sampled_trajectory(
    params: WarmupParams,
    soak_hours: float,
    update_period_s: float,
    stamps_ns: ArrayLike,
    ambient_c: ArrayLike,
    speed_mps: ArrayLike,
) -> SampledTrajectory:
    """The node's tire over a record: cold-soaked ``soak_hours`` at the first ambient value, then
    stepped at every sample n ≥ 1 by (t_n − t_{n−1}) with ``ambient_c[n]``, ``speed_mps[n]`` (the
    values the node holds when sample n arrives), c1, k1 handed over when due.

    Assumes what a clean record gives the node: the ambient temperature before the first force
    sample, stamps increasing, no jump longer than the parked cooling time (those restart the node).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    ambient = np.asarray(ambient_c, dtype=float)
    speed = np.asarray(speed_mps, dtype=float)
    n = len(stamps)
    tire = TireWarmup.cold_start(float(ambient[0]), soak_hours, params)
    depth = tire.flat_spot_depth
    period_ns = int(round(float(update_period_s) * 1e9))
    rows = np.empty((n, 9))
    state = tire.state
    applied = (state.tire_stiffness, state.tire_damping)
    last_update: int | None = None
    amb, spd, st = ambient.tolist(), speed.tolist(), stamps.tolist()
    for k in range(n):
        if k == 0:
            last_update = st[0]
        else:
            state = tire.step(amb[k], spd[k], (st[k] - st[k - 1]) * 1e-9)
            if coefficients_due(st[k], last_update, period_ns):
                applied = (state.tire_stiffness, state.tire_damping)
                last_update = st[k]
        rows[k] = (state.temperature_c, state.pressure_pa, state.tire_stiffness, state.tire_damping,
                   applied[0], applied[1], state.flat_spot_height, tire.phase, tire.max_rise)
    return SampledTrajectory(*(rows[:, j].copy() for j in range(9)), depth, tire)
