"""The tire over a record, for the effects that need it (``tire_warmup``, ``flat_spot``).

Two schedules, both through the public API of :mod:`tire_start_ros.tire`, with the record's
warm-up settings (:attr:`Dataset.warmup`, None: the defaults) and soak (:attr:`Dataset.soak_hours`):

* **the node's** (:func:`node_trajectory`): :func:`tire_start_ros.tire.schedule.sampled_trajectory`,
  the tire stepped at every sample and its c1, k1 handed over every ``coefficient_update_period``,
  exactly as the real-time model does: on the record's own samples, the analysis then simulates
  what the node computes (tests/test_one_code_path.py);
* **the fit's** (:func:`warmup_trajectory`): the same :meth:`TireWarmup.step`, every 0.5 s with the
  block's mean ambient and speed (the temperature step is exact for held inputs; only the speed
  within a block is averaged), interpolated to the samples. A fit evaluates it for every trial
  heat capacity, ~40 times cheaper than per sample at 200 Hz.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.schedule import SampledTrajectory, sampled_trajectory
from tire_start_ros.tire.warmup import TireWarmup

WARMUP_STEP_S = 0.5
AMBIENT_RANGE_C = (-60.0, 60.0)
SPEED_RANGE_MPS = (0.0, 100.0)


@functools.cache
def _default_settings() -> WarmupParams:
    """The schema's defaults, checked once (immutable; a fit asks for them thousands of times)."""
    return WarmupParams.from_values()


def warmup_settings(data: Dataset, heat_capacity_factor: float = 1.0) -> WarmupParams:
    """The record's warm-up settings, the heat capacity scaled by ``heat_capacity_factor``."""
    wp = data.warmup if data.warmup is not None else _default_settings()
    if heat_capacity_factor != 1.0:
        wp = wp.replace(tire_heat_capacity=wp.tire_heat_capacity * float(heat_capacity_factor))
    return wp


def measured_tire(data: Dataset) -> bool:
    return data.tire_temperature_c is not None and data.tire_pressure_pa is not None


def _drive(data: Dataset) -> tuple[np.ndarray, np.ndarray]:
    if data.ambient_c is None or data.speed is None:
        raise ValueError("the warm-up model needs ambient temperature and speed")
    return (np.clip(np.asarray(data.ambient_c, float), *AMBIENT_RANGE_C),
            np.clip(np.asarray(data.speed, float), *SPEED_RANGE_MPS))


def warmup_trajectory(data: Dataset, heat_capacity_factor: float = 1.0, memo: dict | None = None
                      ) -> dict[str, np.ndarray]:
    """Tire temperature T, pressure p, c1 and k1 relative to the reference state (dc1, dk1: the
    laws' c1/c1_ref − 1) and the rise above the start, per sample (the fit's schedule).

    ``memo``: a dict the caller keeps (an effect's fit context) to reuse the drive's blocks across
    trial heat capacities.

    Measured TPMS (``tire_temperature_c`` and ``tire_pressure_pa``) when present; else the warm-up
    model cold-soaked ``data.soak_hours`` at the first ambient reading (assumption: the record
    starts with a parked, soaked car), driven by the recorded ambient and speed in 0.5 s steps.
    """
    if measured_tire(data):
        wp = warmup_settings(data)
        temperature = np.asarray(data.tire_temperature_c, float)
        pressure = np.asarray(data.tire_pressure_pa, float)
    else:
        wp = warmup_settings(data, heat_capacity_factor)
        amb0, blocks = _warmup_blocks(data, memo)
        warm = TireWarmup.cold_start(amb0, data.soak_hours, wp)
        tt = np.empty(len(blocks) + 1)
        pp = np.empty(len(blocks) + 1)
        st = warm.state
        tt[0], pp[0] = st.temperature_c, st.pressure_pa
        for j, (ambient, speed, seconds) in enumerate(blocks):
            st = warm.step(ambient, speed, seconds)
            tt[j + 1], pp[j + 1] = st.temperature_c, st.pressure_pa
        n = data.n
        step = max(1, int(round(WARMUP_STEP_S / data.dt)))
        grid = np.append(np.arange(0, n, step), n).astype(float)
        k = np.arange(n, dtype=float)
        temperature = np.interp(k, grid, tt)
        pressure = np.interp(k, grid, pp)
    warm = TireWarmup(wp)
    c1, k1 = warm.coefficients_array(temperature, pressure, data.speed)
    c_ref, k_ref = warm.reference_coefficients
    return {
        "temperature": temperature,
        "pressure": pressure,
        "dc1": c1 / c_ref - 1.0,
        "dk1": k1 / k_ref - 1.0 if k_ref > 0.0 else np.zeros_like(k1),
        "rise": np.maximum.accumulate(temperature - temperature[0]),
    }


def _warmup_blocks(data: Dataset, memo: dict | None) -> tuple[float, list[tuple[float, float, float]]]:
    """The first ambient reading and (mean ambient, mean speed, seconds) of each ``WARMUP_STEP_S``
    block of the record: the warm-up's inputs, the same for every trial heat capacity (kept in
    ``memo`` for the last record asked)."""
    last = memo.get("warmup_blocks") if memo is not None else None
    if last is not None and last[0] is data:
        return last[1], last[2]
    amb, spd = _drive(data)
    step = max(1, int(round(WARMUP_STEP_S / data.dt)))
    n = data.n
    blocks = []
    for a in range(0, n, step):
        b = min(n, a + step)
        blocks.append((float(np.mean(amb[a:b])), float(np.mean(spd[a:b])), float((b - a) * data.dt)))
    if memo is not None:
        memo["warmup_blocks"] = (data, float(amb[0]), blocks)
    return float(amb[0]), blocks


FLAT_SPOT_SHAPES_KEPT = 4  # a Jacobian's point and its phase and width steps, and one more


def record_stamps_ns(data: Dataset) -> np.ndarray:
    """The samples' stamps (ns) from the record's start, as the node's integer stamps."""
    return np.round((np.asarray(data.t, float) - float(data.t[0])) * 1e9).astype(np.int64)


def node_trajectory(data: Dataset, update_period_s: float = 0.0, heat_capacity_factor: float = 1.0
                    ) -> SampledTrajectory:
    """The node's tire on the record's samples (per sample; c1, k1 handed over every
    ``update_period_s`` of stamp time, 0: every sample)."""
    amb, spd = _drive(data)
    wp = warmup_settings(data, heat_capacity_factor)
    return sampled_trajectory(wp, data.soak_hours, update_period_s, record_stamps_ns(data), amb, spd)


def rolling_radius(data: Dataset) -> float:
    return TireWarmup(warmup_settings(data)).rolling_radius


def flat_spot_profile(
    data: Dataset, rise: np.ndarray, amplitude: float, recovery_rise: float, oversample: int = 8,
    width_factor: float = 1.0, fade_exponent: float = 1.0, phase: float = 0.0,
    rows: np.ndarray | None = None, memo: dict | None = None,
) -> np.ndarray:
    """Road-height dip (m) per sample, averaged over ``oversample`` points inside each sample (the
    fit's schedule: the dip's mean over a sample is the held input of a coarse grid).

    (F1)/(F2) of tire/flat_spot.py: phase from the speed integral (``phase`` rad at the first
    sample; 0: the car was parked on the flat spot), the settings' rolling radius and flat length
    (times ``width_factor``: the dip's angular width), the fade max(0, 1 − ΔT/ΔT_rec) raised to
    ``fade_exponent`` (1: tire/'s linear recovery). The defaults are tire/'s law exactly.
    ``rows``: only these samples are evaluated (the others 0), e.g. the windows a fit counts; the
    phase still integrates the whole record. ``memo``: a dict the caller keeps (an effect's fit
    context) for the last dip shape: a fit's Jacobian moves the amplitude and the fade more often
    than the phase and the width, and only those two change the shape.
    """
    if data.speed is None:
        raise ValueError("the flat spot needs vehicle speed")
    rise = np.asarray(rise, float)
    if rows is not None:
        out = np.zeros(data.n)
        out[rows] = _dip(_shape(data, phase, width_factor, oversample, rows, memo), rise[rows],
                         amplitude, recovery_rise, fade_exponent)
        return out
    return _dip(_shape(data, phase, width_factor, oversample, None, memo), rise, amplitude,
                recovery_rise, fade_exponent)


def _shape(data: Dataset, phase: float, width_factor: float, oversample: int,
           rows: np.ndarray | None, memo: dict | None) -> np.ndarray:
    """(F1) averaged over ``oversample`` points inside each sample (of ``rows``, or all).

    With ``memo``, the last few shapes are kept (a Jacobian perturbs the phase and the width one at a
    time and comes back to the same point between them) and so are the phase's integral and the
    tire, which do not depend on the parameters."""
    key = (float(phase), float(width_factor), int(oversample))
    shapes = memo.setdefault("flat_spot_shapes", {}) if memo is not None else {}
    base = memo.get("flat_spot_base") if memo is not None else None
    if base is None or base[0] is not data or base[1] is not rows:
        shapes.clear()
        warm = TireWarmup(warmup_settings(data))
        dphi = np.clip(np.asarray(data.speed, float), *SPEED_RANGE_MPS) * data.dt / warm.rolling_radius
        phi0 = np.concatenate([[0.0], np.cumsum(dphi)[:-1]])
        base = (data, rows, warm, phi0, dphi)
        if memo is not None:
            memo["flat_spot_base"] = base
    hit = shapes.get(key)
    if hit is not None:
        return hit
    _, _, warm, phi0, dphi = base
    if phase != 0.0:
        phi0 = phi0 + float(phase)
    if rows is not None:
        phi0, dphi = phi0[rows], dphi[rows]
    frac = (np.arange(oversample) + 0.5) / oversample
    phi = phi0[:, None] + dphi[:, None] * frac[None, :]
    if width_factor == 1.0:
        dip = warm.flat_spot_shape(phi).mean(axis=1)
    else:  # (F1) with the half width scaled: a raised cosine over |ψ| < ψ_w
        half = warmup_settings(data).flat_spot_length / (2.0 * warm.rolling_radius) * float(width_factor)
        half = min(max(half, 1e-6), math.pi)
        psi = np.remainder(phi + math.pi, 2.0 * math.pi) - math.pi
        dip = np.where(np.abs(psi) < half, 0.5 * (1.0 + np.cos(psi * (math.pi / half))), 0.0).mean(axis=1)
    if memo is not None:
        if len(shapes) >= FLAT_SPOT_SHAPES_KEPT:
            shapes.pop(next(iter(shapes)))
        shapes[key] = dip
    return dip


def _dip(dip: np.ndarray, rise: np.ndarray, amplitude: float, recovery_rise: float,
         fade_exponent: float) -> np.ndarray:
    """(F1)·(F2): the shape ``dip`` faded (see :func:`flat_spot_profile`)."""
    return -amplitude * flat_spot_fade(rise, recovery_rise, fade_exponent) * dip


def flat_spot_fade(rise: np.ndarray, recovery_rise: float, fade_exponent: float) -> np.ndarray:
    """(F2) the flat spot's depth as a share of its soaked depth: max(0, 1 − ΔT/ΔT_rec)^exponent."""
    fade = np.clip(1.0 - rise / max(recovery_rise, 1e-9), 0.0, 1.0)
    if fade_exponent != 1.0:
        fade = fade ** float(fade_exponent)
    return fade


def wheel_revolution_hz(speed: np.ndarray, data: Dataset | None = None) -> np.ndarray:
    """Wheel revolutions per second at these speeds (the record's tire size, else the default)."""
    radius = TireWarmup(WarmupParams.from_values() if data is None else warmup_settings(data)).rolling_radius
    return np.asarray(speed, float) / (2.0 * math.pi * radius)
