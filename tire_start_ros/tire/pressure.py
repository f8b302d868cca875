"""Inflation pressure from the gas law, in absolute pressure.

People set and read *gauge* pressure; the gas law holds for *absolute* pressure
(gauge + atmosphere). A tire filled to ``set_pressure`` (gauge, Pa) at ``set_temperature`` (°C)
holds n·R = p_abs,set·V_set / T_set of air. At a tire-air temperature T:

    p_abs · V(p) / T = p_abs,set · V_set / T_set                                   (P1)

with the tire volume V(p) = V_set · (1 + β·(p_gauge − p_set)), β the carcass volume
compliance (1/Pa). β = 0 is the textbook fixed-volume law. The final model's β is calibrated on
the seed's one measured point (20 % drop after 10 h at −30 °C, set 0.24 MPa at +20 °C); see
:func:`calibrate_volume_compliance` and the README (Tire warm-up, check 1) for why.

Standard atmosphere: 101325 Pa (ISO 2533). Temperatures in °C at the interface, kelvin inside.
"""

from __future__ import annotations

import math

CELSIUS_TO_KELVIN = 273.15
STANDARD_ATMOSPHERE_PA = 101325.0


def gauge_pressure(
    temperature_c: float,
    set_pressure: float,
    set_temperature: float,
    atmospheric_pressure: float = STANDARD_ATMOSPHERE_PA,
    volume_compliance: float = 0.0,
) -> float:
    """Gauge pressure (Pa) of the tire air at ``temperature_c`` from (P1).

    (P1) with V(p) is a quadratic in the gauge pressure x:
    β·x² + (1 + β(a − s))·x + a(1 − β·s) − R = 0, with a the atmosphere, s the set pressure and
    R = (s + a)·T/T_set. The root is taken in the cancellation-free form 2c/(−b − √(b²−4βc)),
    which is also right for β = 0. A tire cannot hold a vacuum, so the result is floored at 0.
    """
    a = atmospheric_pressure
    s = set_pressure
    r = (s + a) * (temperature_c + CELSIUS_TO_KELVIN) / (set_temperature + CELSIUS_TO_KELVIN)
    b = 1.0 + volume_compliance * (a - s)
    c = a * (1.0 - volume_compliance * s) - r
    x = -2.0 * c / (b + math.sqrt(b * b - 4.0 * volume_compliance * c))
    return x if x > 0.0 else 0.0


def fixed_volume_gauge_pressure(
    temperature_c: float,
    set_pressure: float,
    set_temperature: float,
    atmospheric_pressure: float = STANDARD_ATMOSPHERE_PA,
) -> float:
    """The textbook gas law at fixed volume: p_abs ∝ T (kelvin), then back to gauge."""
    return gauge_pressure(temperature_c, set_pressure, set_temperature, atmospheric_pressure, 0.0)


def naive_gauge_pressure(temperature_c: float, set_pressure: float, set_temperature: float) -> float:
    """The common mistake, for comparison only: gauge pressure taken proportional to T (kelvin)."""
    return set_pressure * (temperature_c + CELSIUS_TO_KELVIN) / (set_temperature + CELSIUS_TO_KELVIN)


def calibrate_volume_compliance(
    measured_gauge_pressure: float,
    temperature_c: float,
    set_pressure: float,
    set_temperature: float,
    atmospheric_pressure: float = STANDARD_ATMOSPHERE_PA,
) -> float:
    """The β (1/Pa) for which (P1) passes through one measured (temperature, gauge pressure).

    Solving (P1) for β: 1 + β(x − s) = (s + a)·T / (T_set·(x + a)).
    """
    x = measured_gauge_pressure
    s = set_pressure
    a = atmospheric_pressure
    ratio = (s + a) * (temperature_c + CELSIUS_TO_KELVIN) / (
        (set_temperature + CELSIUS_TO_KELVIN) * (x + a)
    )
    if x == s:
        raise ValueError("measured pressure equals the set pressure: beta is undetermined")
    return (ratio - 1.0) / (x - s)


def pressure_temperature_slope(
    temperature_c: float,
    set_pressure: float,
    set_temperature: float,
    atmospheric_pressure: float = STANDARD_ATMOSPHERE_PA,
    volume_compliance: float = 0.0,
) -> float:
    """dp/dT (Pa/K) at ``temperature_c``, by a central difference (for reports, not the hot path)."""
    h = 1e-3
    hi = gauge_pressure(temperature_c + h, set_pressure, set_temperature, atmospheric_pressure,
                        volume_compliance)
    lo = gauge_pressure(temperature_c - h, set_pressure, set_temperature, atmospheric_pressure,
                        volume_compliance)
    return (hi - lo) / (2.0 * h)
