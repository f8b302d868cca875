"""Offline helpers over the per-sample warm-up model: the cold-soak report against the seed's
measurement and a whole drive (for ``tire-start warmup`` and the plots)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.tire import pressure
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import (
    SEED_MEASURED_DROP_PERCENT,
    SEED_SOAK,
    TireState,
    TireWarmup,
    _as_params,
)


def cold_soak_report(
    params: WarmupParams | Mapping[str, object] | None, ambient_c: float, soak_hours: float
) -> dict[str, object]:
    """Pressure after a soak by three laws, beside the seed's measured 20 % drop."""
    p = _as_params(params)
    warm = TireWarmup.cold_start(ambient_c, soak_hours, p)
    state = warm.state
    t = state.temperature_c
    fixed = pressure.fixed_volume_gauge_pressure(t, p.set_pressure, p.set_temperature,
                                                 p.atmospheric_pressure)
    naive = pressure.naive_gauge_pressure(t, p.set_pressure, p.set_temperature)

    def drop(x: float) -> float:
        return 100.0 * (1.0 - x / p.set_pressure)

    matches_seed = (
        float(ambient_c) == SEED_SOAK["ambient_c"]
        and float(soak_hours) == SEED_SOAK["soak_hours"]
        and p.set_pressure == SEED_SOAK["set_pressure"]
        and p.set_temperature == SEED_SOAK["set_temperature"]
    )
    return {
        "ambient_c": float(ambient_c),
        "soak_hours": float(soak_hours),
        "temperature_c": t,
        "pressure_pa": state.pressure_pa,
        "drop_percent": drop(state.pressure_pa),
        "gas_law_fixed_volume_pa": fixed,
        "gas_law_fixed_volume_drop_percent": drop(fixed),
        "naive_gauge_law_pa": naive,
        "naive_gauge_law_drop_percent": drop(naive),
        "measured_drop_percent": SEED_MEASURED_DROP_PERCENT,
        "matches_seed_conditions": matches_seed,
        "tire_stiffness": state.tire_stiffness,
        "tire_damping": state.tire_damping,
    }


@dataclass(frozen=True)
class DriveResult:
    """Time series of a drive (sample n = state at time_s[n]) and its settled state."""

    time_s: np.ndarray
    speed_mps: np.ndarray  # speed held over the interval ending at time_s[n]
    temperature_c: np.ndarray
    pressure_pa: np.ndarray
    tire_stiffness: np.ndarray
    tire_damping: np.ndarray
    flat_spot_amplitude: np.ndarray
    settled: TireState
    ambient_c: float

    def time_to_90_percent(self, name: str) -> float | None:
        """Time (s) to 90 % of the rise from the start to the settled value; None if not reached."""
        y = getattr(self, name)
        y0, y_end = float(y[0]), float(getattr(self.settled, name))
        rise = y_end - y0
        if abs(rise) <= 1e-9 * max(1.0, abs(y_end)):
            return None
        target = y0 + 0.9 * rise
        above = (y - target) * np.sign(rise) >= 0.0
        if not above.any():
            return None
        i = int(np.argmax(above))
        if i == 0:
            return float(self.time_s[0])
        t0, t1, a, b = self.time_s[i - 1], self.time_s[i], y[i - 1], y[i]
        return float(t0 + (target - a) / (b - a) * (t1 - t0))

    def state_at(self, i: int) -> dict[str, float]:
        return {
            "temperature_c": float(self.temperature_c[i]),
            "pressure_pa": float(self.pressure_pa[i]),
            "tire_stiffness": float(self.tire_stiffness[i]),
            "tire_damping": float(self.tire_damping[i]),
        }

    def summary(self) -> dict[str, object]:
        """The ``drive`` block of ``tire-start warmup --json``."""
        settled = self.settled
        speeds = np.unique(self.speed_mps[1:]) if len(self.speed_mps) > 1 else self.speed_mps
        steady = len(speeds) == 1
        return {
            "speed_mps": float(speeds[0]) if steady else None,
            "final_speed_mps": float(self.speed_mps[-1]),
            "ambient_c": self.ambient_c,
            "duration_s": float(self.time_s[-1]),
            "time_to_90_percent_s": {
                "temperature": self.time_to_90_percent("temperature_c"),
                "pressure": self.time_to_90_percent("pressure_pa"),
            },
            "start": self.state_at(0),
            "end": self.state_at(-1),
            "settled": {
                "temperature_c": settled.temperature_c,
                "pressure_pa": settled.pressure_pa,
                "tire_stiffness": settled.tire_stiffness,
                "tire_damping": settled.tire_damping,
            },
            "flat_spot_gone_s": _first_time(self.time_s, self.flat_spot_amplitude <= 0.0),
        }


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    return float(t[int(np.argmax(mask))]) if mask.any() else None


def speed_profile_at(profile_t: ArrayLike, profile_speed: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Zero-order hold of a ``t,speed`` profile: each speed holds until the next row."""
    pt = np.asarray(profile_t, dtype=float)
    ps = np.asarray(profile_speed, dtype=float)
    idx = np.searchsorted(pt, np.asarray(t, dtype=float), side="right") - 1
    return ps[np.clip(idx, 0, len(ps) - 1)]


def simulate_drive(
    params: WarmupParams | Mapping[str, object] | None,
    ambient_c: float,
    speed_mps: float | tuple[ArrayLike, ArrayLike],
    duration_s: float = 3600.0,
    dt: float = 1.0,
    soak_hours: float = 10.0,
) -> DriveResult:
    """Cold start after ``soak_hours`` at ``ambient_c``, then drive for ``duration_s``.

    ``speed_mps`` is a steady speed or a ``(t, speed)`` profile (zero-order hold). The loop
    calls :meth:`TireWarmup.step`, the same code the node runs.
    """
    duration_s, dt = float(duration_s), float(dt)
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ParameterError(f"duration must be finite and > 0 s, got {duration_s!r}")
    if not (math.isfinite(dt) and 0.0 < dt <= duration_s):
        raise ParameterError(f"dt must be in (0, duration], got {dt!r}")
    warm = TireWarmup.cold_start(ambient_c, soak_hours, params)
    n = int(math.ceil(duration_s / dt - 1e-9))
    time = np.minimum(np.arange(n + 1) * dt, duration_s)
    if isinstance(speed_mps, tuple):
        held = speed_profile_at(speed_mps[0], speed_mps[1], time[:-1])
    else:
        held = np.full(n, float(speed_mps))
    rows = [warm.state]
    for k in range(n):
        rows.append(warm.step(ambient_c, float(held[k]), float(time[k + 1] - time[k])))
    cols = np.array(rows, dtype=float).T
    speeds = np.concatenate([[0.0], held])
    return DriveResult(
        time_s=time,
        speed_mps=speeds,
        temperature_c=cols[0],
        pressure_pa=cols[1],
        tire_stiffness=cols[2],
        tire_damping=cols[3],
        flat_spot_amplitude=cols[5],
        settled=warm.settled(ambient_c, float(held[-1])),
        ambient_c=float(ambient_c),
    )
