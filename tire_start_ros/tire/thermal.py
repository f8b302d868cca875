"""Lumped tire temperature: one heat capacity heated by rolling loss, cooled to the air and road.

    C · dT/dt = P(v) − G(v) · (T − T_amb)                                           (T1)
    P(v) = C_rr · F_z · v              rolling-resistance power, W (all of it is hysteresis heat)
    G(v) = G_0 + G_v · v               heat-loss conductance to air and road, W/K

T is the tire (carcass + air) temperature in °C; the inflation air is taken to follow the carcass
(assumption: the air's own heat capacity, ~60 J/K, is negligible beside the carcass's ~30 kJ/K).
Parked (v = 0) the tire only cools towards ambient. Rolling, it settles at
T_eq = T_amb + P/G with the time constant τ = C/G, so 90 % of the rise takes τ·ln 10.

For a piecewise-constant speed and ambient temperature over a step dt the exact solution is
T(t+dt) = T_eq + (T − T_eq)·exp(−dt/τ): stable and exact for any dt (:func:`step_temperature`).

Calibration (:func:`calibrate_thermal`), to published facts:
  * A highway run raises the tire temperature by the order of 25–30 °C (tire-industry consumer
    guidance, as cited in issue 3). We take 27.5 K at 25 m/s = 90 km/h.
  * Most of the rise happens in the first 15–30 min of driving (same guidance; it is why
    NHTSA, Bridgestone and Michelin say to check pressures "cold"). We take 90 % of the rise in
    18 min at 25 m/s; 15 m/s then follows from G(v) (≈ 28 min).
  * A tire counts as "cold" after about 3 h parked (NHTSA tire-safety guidance; Tire Industry
    Association). Assumption built on it: parked cooling time constant 60 min, so 95 % of a
    rise is gone after 3 h.
  * Check, not input: a passenger tire rises roughly 2–4 psi (14–28 kPa) from a cold start
    (same guidance); the model gives 25–27 kPa from −30 °C at 15–25 m/s.
  * C_rr = 0.010: assumption, inside the 0.007–0.014 range of passenger/light-truck tires
    (Transportation Research Board Special Report 286, "Tires and Passenger Vehicle Fuel Economy",
    2006). F_z = (25 + 700) kg · g, the seed's Table 2 masses.
The result, C ≈ 30 kJ/K (≈ 17 kg of rubber at c_p ≈ 1.8 kJ/(kg·K)) and G_0 ≈ 8 W/K
(≈ 6 W/(m²·K) over the tire's ≈ 1.35 m² outer surface, natural convection plus radiation), is
physically plausible, which is a check on the calibration rather than a further input.
Assumption: the heating does not depend on ambient or tire temperature (cold rubber is lossier,
which would speed up the first minutes; not modelled).
"""

from __future__ import annotations

import math

LN_10 = math.log(10.0)
STANDARD_GRAVITY = 9.80665  # m/s², ISO 80000-3


def heating_power(speed_mps: float, rolling_resistance_coefficient: float, tire_load: float) -> float:
    """Rolling-loss power P = C_rr·F_z·v (W) that heats the tire."""
    return rolling_resistance_coefficient * tire_load * speed_mps


def heat_loss_conductance(speed_mps: float, heat_loss_parked: float, heat_loss_per_speed: float) -> float:
    """G(v) = G_0 + G_v·v (W/K): convection grows with speed, radiation and road contact do not."""
    return heat_loss_parked + heat_loss_per_speed * speed_mps


def equilibrium_temperature(
    ambient_c: float,
    speed_mps: float,
    rolling_resistance_coefficient: float,
    tire_load: float,
    heat_loss_parked: float,
    heat_loss_per_speed: float,
) -> float:
    """T_eq = T_amb + P/G (°C): where (T1) settles at a steady speed."""
    g = heat_loss_conductance(speed_mps, heat_loss_parked, heat_loss_per_speed)
    return ambient_c + heating_power(speed_mps, rolling_resistance_coefficient, tire_load) / g


def time_constant(
    speed_mps: float, heat_capacity: float, heat_loss_parked: float, heat_loss_per_speed: float
) -> float:
    """τ = C/G(v) (s)."""
    return heat_capacity / heat_loss_conductance(speed_mps, heat_loss_parked, heat_loss_per_speed)


def step_temperature(
    temperature_c: float,
    ambient_c: float,
    speed_mps: float,
    dt: float,
    heat_capacity: float,
    rolling_resistance_coefficient: float,
    tire_load: float,
    heat_loss_parked: float,
    heat_loss_per_speed: float,
) -> float:
    """Advance (T1) by dt (s) with speed and ambient held: the exact exponential update."""
    g = heat_loss_parked + heat_loss_per_speed * speed_mps
    t_eq = ambient_c + rolling_resistance_coefficient * tire_load * speed_mps / g
    return t_eq + (temperature_c - t_eq) * math.exp(-dt * g / heat_capacity)


def calibrate_thermal(
    rise_at_reference: float = 27.5,
    time_to_90_percent_at_reference: float = 18.0 * 60.0,
    parked_time_constant: float = 60.0 * 60.0,
    reference_speed: float = 25.0,
    rolling_resistance_coefficient: float = 0.010,
    tire_load: float = (25.0 + 700.0) * STANDARD_GRAVITY,
) -> dict[str, float]:
    """Heat capacity and conductances that reproduce the three calibration facts exactly.

    From T_eq − T_amb = P/G(v_ref): G(v_ref); from τ(v_ref) = t90/ln 10: C = τ·G(v_ref);
    from τ_parked = C/G_0: G_0; then G_v = (G(v_ref) − G_0)/v_ref.
    """
    g_ref = heating_power(reference_speed, rolling_resistance_coefficient, tire_load) / rise_at_reference
    heat_capacity = time_to_90_percent_at_reference / LN_10 * g_ref
    g_parked = heat_capacity / parked_time_constant
    if g_parked >= g_ref:
        raise ValueError("parked cooling must be slower than cooling at the reference speed")
    return {
        "tire_heat_capacity": heat_capacity,
        "tire_heat_loss_parked": g_parked,
        "tire_heat_loss_per_speed": (g_ref - g_parked) / reference_speed,
    }
