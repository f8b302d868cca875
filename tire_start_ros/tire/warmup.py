"""The per-sample warm-up API the node calls, and offline helpers for the CLI and plots.

    warm = TireWarmup.cold_start(ambient_c=-30.0, soak_hours=10.0, params=WarmupParams.from_values())
    state = warm.step(ambient_c, speed_mps, dt)   # -> TireState, a few µs per call
    c1, k1 = state.tire_stiffness, state.tire_damping

``step`` holds ambient temperature and speed over dt (zero-order hold, as the contract's sampling
convention) and returns the state at the end of the step. The temperature update is exact for
any dt, so the node may call it every sample or at any lower rate; the flat-spot height needs a
sample rate well above the dip's passing frequency (v/L, ≈ 140 Hz at 25 m/s) to be resolved.
Bad input raises :class:`ParameterError` naming it, and leaves the state unchanged.

The offline helpers (the cold-soak report and a whole drive for the CLI and plots) are in
:mod:`tire_start_ros.tire.drive`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.tire import flat_spot, pressure, thermal
from tire_start_ros.tire.coefficients import CoefficientLaw, speed_damping_factor, speed_damping_factors
from tire_start_ros.tire.parameters import WarmupParams

AMBIENT_RANGE_C = (-60.0, 60.0)
MAX_SPEED_MPS = 100.0  # 360 km/h: anything above is a unit error, not a car
MAX_DT_S = 1.0e7  # ~ 4 months; any finite step is exact, this only rejects garbage
SEED_MEASURED_DROP_PERCENT = 20.0
SEED_SOAK = {"ambient_c": -30.0, "soak_hours": 10.0, "set_pressure": 0.24e6, "set_temperature": 20.0}
TWO_PI = 2.0 * math.pi


class TireState(NamedTuple):
    """The tire at one instant (a NamedTuple: immutable and cheap to build per sample)."""

    temperature_c: float  # tire air/carcass temperature, °C
    pressure_pa: float  # gauge, Pa
    tire_stiffness: float  # c1, N/m
    tire_damping: float  # k1, N·s/m
    flat_spot_height: float  # road-height input zr from the flat spot, m (≤ 0)
    flat_spot_amplitude: float  # current depth of the flat spot, m


def _as_params(params: WarmupParams | Mapping[str, object] | None) -> WarmupParams:
    if isinstance(params, WarmupParams):
        return params
    return WarmupParams.from_values(params)


def _check_inputs(ambient_c: object, speed_mps: object, dt: object) -> tuple[float, float, float]:
    """Floats, or ParameterError naming the bad input (NaN fails every comparison below)."""
    try:
        a = float(ambient_c)  # type: ignore[arg-type]
        v = float(speed_mps)  # type: ignore[arg-type]
        h = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"ambient_c, speed_mps and dt must be numbers: {exc}") from None
    if not AMBIENT_RANGE_C[0] <= a <= AMBIENT_RANGE_C[1]:
        raise ParameterError(f"ambient temperature must be in [-60, 60] degC, got {ambient_c!r}")
    if not 0.0 <= v <= MAX_SPEED_MPS:
        raise ParameterError(f"speed must be in [0, {MAX_SPEED_MPS:g}] m/s, got {speed_mps!r}")
    if not 0.0 <= h <= MAX_DT_S:
        raise ParameterError(f"dt must be finite and in [0, {MAX_DT_S:g}] s, got {dt!r}")
    return a, v, h


class TireWarmup:
    """Tire temperature, pressure, c1, k1 and flat spot as a state advanced sample by sample."""

    def __init__(
        self,
        params: WarmupParams | Mapping[str, object] | None = None,
        temperature_c: float | None = None,
        flat_spot_fraction: float = 0.0,
    ) -> None:
        """A tire at ``temperature_c`` (default: ``set_temperature``, i.e. just inflated).

        ``flat_spot_fraction`` (0..1) is the flat spot's depth as a fraction of
        ``flat_spot_amplitude``; :meth:`cold_start` sets it from the soak.
        """
        p = _as_params(params)
        self.params = p
        self._stiffness_law = CoefficientLaw.through_presets(
            "adverse_tire_stiffness", p.stiffness_pressure_share,
            p.normal_tire_stiffness, p.normal_tire_temperature, p.normal_tire_pressure,
            p.adverse_tire_stiffness, p.adverse_tire_temperature, p.adverse_tire_pressure,
        )  # fmt: skip
        self._damping_law = CoefficientLaw.through_presets(
            "adverse_tire_damping", p.damping_pressure_share,
            p.normal_tire_damping, p.normal_tire_temperature, p.normal_tire_pressure,
            p.adverse_tire_damping, p.adverse_tire_temperature, p.adverse_tire_pressure,
        )  # fmt: skip
        self.rolling_radius = flat_spot.rolling_radius(p.tire_size, p.rolling_circumference_factor)
        # Constants of the hot path, unpacked once.
        self._heat_per_speed = p.rolling_resistance_coefficient * p.tire_load  # W per m/s
        self._g0 = p.tire_heat_loss_parked
        self._gv = p.tire_heat_loss_per_speed
        self._inv_capacity = 1.0 / p.tire_heat_capacity
        self._atm = p.atmospheric_pressure
        self._set_p = p.set_pressure
        self._beta = p.tire_volume_compliance
        self._p_ratio = (p.set_pressure + p.atmospheric_pressure) / (
            p.set_temperature + pressure.CELSIUS_TO_KELVIN
        )
        self._b = 1.0 + self._beta * (self._atm - self._set_p)
        self._c0 = self._atm * (1.0 - self._beta * self._set_p)
        self._half_width = p.flat_spot_length / (2.0 * self.rolling_radius)
        self._pi_over_half_width = math.pi / self._half_width
        self._inv_radius = 1.0 / self.rolling_radius
        self._inv_recovery = 1.0 / p.flat_spot_recovery_rise
        law_c, law_k = self._stiffness_law, self._damping_law
        self._t_ref = law_c.reference_temperature  # the same for both laws
        self._c_gain, self._c_rubber = law_c.pressure_gain, law_c.rubber_at_reference
        self._c_alpha = -law_c.rubber_temperature_coefficient
        self._k_gain, self._k_rubber = law_k.pressure_gain, law_k.rubber_at_reference
        self._k_alpha = -law_k.rubber_temperature_coefficient
        # Formula (1) at the fixed excitation frequency f is a power law in V:
        # c(V, f)/c(V_ref, f) = (V/V_ref)^(0.114 ln f − 1.196); V_ref and f are in range (schema).
        self._speed_dependent = bool(p.speed_dependent_damping)
        self._inv_ref_speed = 1.0 / p.damping_reference_speed
        self._speed_exponent = 0.114 * math.log(p.damping_reference_frequency) - 1.196
        self.reset(p.set_temperature if temperature_c is None else temperature_c, flat_spot_fraction)

    # --- construction -------------------------------------------------------------------------

    @classmethod
    def cold_start(
        cls,
        ambient_c: float,
        soak_hours: float,
        params: WarmupParams | Mapping[str, object] | None = None,
    ) -> TireWarmup:
        """The tire after parking ``soak_hours`` in ``ambient_c`` air, set at ``set_temperature``.

        The flat spot sets as the parked carcass cools in its deformed shape: its depth fraction
        is 1 − exp(−t_soak/τ_parked) (assumption; 1.0 after the seed's 10 h).
        """
        p = _as_params(params)
        try:
            soak_s = float(soak_hours) * 3600.0
        except (TypeError, ValueError):
            raise ParameterError(f"soak_hours must be a number, got {soak_hours!r}") from None
        if not 0.0 <= soak_s <= MAX_DT_S:
            raise ParameterError(f"soak_hours must be finite and >= 0, got {soak_hours!r}")
        warm = cls(p, temperature_c=p.set_temperature)
        warm.step(ambient_c, 0.0, soak_s)
        warm.reset(warm.temperature_c, 1.0 - math.exp(-soak_s / p.parked_time_constant))
        return warm

    @property
    def parked_time_constant(self) -> float:
        """τ_parked = C / G_parked (s): how fast a standing tire cools to the air (≈ 1 h calibrated)."""
        return self.params.parked_time_constant

    def park(self, ambient_c: float, duration_s: float) -> TireState:
        """The tire after standing ``duration_s`` in ``ambient_c`` air: cooled (exact exponential
        at speed 0, any duration) with the flat spot set again as in :meth:`cold_start`.

        What a stamp jump longer than τ_parked means to the node: the car stood in between.
        """
        tau = self.parked_time_constant
        duration = min(max(float(duration_s), 0.0), 1000.0 * tau, MAX_DT_S)  # beyond: exp() is 0
        self.step(float(ambient_c), 0.0, duration)
        self.reset(self._temperature, 1.0 - math.exp(-duration / tau))
        return self.state

    def reset(self, temperature_c: float, flat_spot_fraction: float = 0.0, phase: float = 0.0) -> None:
        """Restart from a tire temperature (°C); the flat spot (if any) is in the contact patch."""
        t = float(temperature_c)
        if not -100.0 <= t <= 200.0:
            raise ParameterError(f"tire temperature must be in [-100, 200] degC, got {temperature_c!r}")
        fraction = float(flat_spot_fraction)
        if not 0.0 <= fraction <= 1.0:
            raise ParameterError(f"flat_spot_fraction must be in [0, 1], got {flat_spot_fraction!r}")
        if not math.isfinite(float(phase)):
            raise ParameterError(f"phase must be finite, got {phase!r}")
        self._temperature = t
        self._soak_temperature = t  # the flat spot's recovery counts from here
        self._max_rise = 0.0
        self._flat_spot_depth = fraction * self.params.flat_spot_amplitude
        self._phase = math.fmod(float(phase), TWO_PI)
        self._speed = 0.0

    # --- per sample ---------------------------------------------------------------------------

    @property
    def temperature_c(self) -> float:
        return self._temperature

    @property
    def phase(self) -> float:
        """Revolution phase (rad, 0 = flat spot in the contact patch)."""
        return self._phase

    def step(self, ambient_c: float, speed_mps: float, dt: float) -> TireState:
        """Advance by dt (s) with ambient (°C) and speed (m/s) held; return the new state."""
        # Checks inlined (hot path). NaN fails every comparison, so it is refused too.
        if not (type(ambient_c) is float and type(speed_mps) is float and type(dt) is float):
            ambient_c, speed_mps, dt = _check_inputs(ambient_c, speed_mps, dt)
        elif not (
            -60.0 <= ambient_c <= 60.0 and 0.0 <= speed_mps <= MAX_SPEED_MPS and 0.0 <= dt <= MAX_DT_S
        ):
            _check_inputs(ambient_c, speed_mps, dt)  # raises, naming the input
        g = self._g0 + self._gv * speed_mps
        t_eq = ambient_c + self._heat_per_speed * speed_mps / g
        temperature = t_eq + (self._temperature - t_eq) * math.exp(-dt * g * self._inv_capacity)
        self._temperature = temperature
        rise = temperature - self._soak_temperature
        if rise > self._max_rise:
            self._max_rise = rise
        self._phase = math.fmod(self._phase + speed_mps * dt * self._inv_radius, TWO_PI)
        self._speed = speed_mps
        return self._state(temperature, speed_mps)

    @property
    def state(self) -> TireState:
        """The current state, without advancing."""
        return self._state(self._temperature, self._speed)

    def _state(self, temperature: float, speed_mps: float) -> TireState:
        # Everything below is the plain-float form of pressure.gauge_pressure, CoefficientLaw,
        # speed_damping_factor and flat_spot.*, inlined to keep a call to a few µs (tests check
        # that both forms agree).
        c = self._c0 - self._p_ratio * (temperature + 273.15)
        b = self._b
        p_gauge = -2.0 * c / (b + math.sqrt(b * b - 4.0 * self._beta * c))
        if p_gauge < 0.0:
            p_gauge = 0.0
        dtemp = temperature - self._t_ref
        stiffness = self._c_gain * p_gauge + self._c_rubber * math.exp(self._c_alpha * dtemp)
        damping = self._k_gain * p_gauge + self._k_rubber * math.exp(self._k_alpha * dtemp)
        if self._speed_dependent:
            v = 1.0 if speed_mps < 1.0 else (25.0 if speed_mps > 25.0 else speed_mps)
            damping *= (v * self._inv_ref_speed) ** self._speed_exponent
        depth = self._flat_spot_depth
        height = 0.0
        if depth > 0.0:
            depth *= 1.0 - self._max_rise * self._inv_recovery
            if depth > 0.0:
                psi = math.remainder(self._phase, TWO_PI)
                if -self._half_width < psi < self._half_width:
                    height = -0.5 * depth * (1.0 + math.cos(psi * self._pi_over_half_width))
            else:
                depth = 0.0
        return TireState(temperature, p_gauge, stiffness, damping, height, depth)

    @property
    def max_rise(self) -> float:
        """The largest rise (K) above the soaked temperature so far: what fades the flat spot (F2)."""
        return self._max_rise

    @property
    def flat_spot_depth(self) -> float:
        """The flat spot's depth (m) as the soak set it, before the warm-up fades it (F2)."""
        return self._flat_spot_depth

    # --- the laws, vectorised (the analysis evaluates a whole record at once) ------------------

    @property
    def stiffness_law(self) -> CoefficientLaw:
        """(C1) for c1, N/m; its ``__call__`` takes floats or arrays."""
        return self._stiffness_law

    @property
    def damping_law(self) -> CoefficientLaw:
        """(C1) for k1 without the speed factor, N·s/m; floats or arrays."""
        return self._damping_law

    @property
    def reference_coefficients(self) -> tuple[float, float]:
        """(c1, k1) at ``tire_reference_state``: what tire_stiffness and tire_damping mean while the
        warm-up runs (the laws pass through the preset exactly)."""
        p = self.params
        if p.tire_reference_state == "adverse":
            return p.adverse_tire_stiffness, p.adverse_tire_damping
        return p.normal_tire_stiffness, p.normal_tire_damping

    def coefficients_array(
        self, temperature_c: ArrayLike, pressure_pa: ArrayLike, speed_mps: ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(c1, k1) arrays of the laws at tire temperatures (°C) and gauge pressures (Pa); with
        ``speed_dependent_damping`` and speeds given, k1 carries the speed factor (C2) as in
        :meth:`step`."""
        stiffness = np.asarray(self._stiffness_law(temperature_c, pressure_pa), dtype=float)
        damping = np.asarray(self._damping_law(temperature_c, pressure_pa), dtype=float)
        if self._speed_dependent and speed_mps is not None:
            p = self.params
            damping = damping * speed_damping_factors(
                speed_mps, p.damping_reference_frequency, p.damping_reference_speed,
                p.damping_reference_frequency,
            )  # fmt: skip
        return stiffness, damping

    def flat_spot_shape(self, phase: ArrayLike) -> np.ndarray:
        """(F1) over A: the dip's shape 0..1 at revolution phases (rad, 0 = in the contact patch)."""
        psi = np.remainder(np.asarray(phase, dtype=float) + math.pi, TWO_PI) - math.pi
        inside = np.abs(psi) < self._half_width
        return np.where(inside, 0.5 * (1.0 + np.cos(psi * self._pi_over_half_width)), 0.0)

    # --- helpers for reports ------------------------------------------------------------------

    def coefficients(
        self, temperature_c: float, pressure_pa: float, speed_mps: float | None = None
    ) -> tuple[float, float]:
        """(tire_stiffness, tire_damping) of the laws at a given state (reference form of step)."""
        stiffness = self._stiffness_law(temperature_c, pressure_pa)
        damping = self._damping_law(temperature_c, pressure_pa)
        if self._speed_dependent and speed_mps is not None:
            p = self.params
            damping *= speed_damping_factor(
                speed_mps, p.damping_reference_frequency,
                p.damping_reference_speed, p.damping_reference_frequency,
            )  # fmt: skip
        return stiffness, damping

    def pressure_at(self, temperature_c: float) -> float:
        """Gauge pressure (Pa) at a tire temperature (reference form of step)."""
        p = self.params
        return pressure.gauge_pressure(
            temperature_c, p.set_pressure, p.set_temperature, p.atmospheric_pressure,
            p.tire_volume_compliance,
        )  # fmt: skip

    def revolution_frequency(self, speed_mps: float) -> float:
        """Once-per-revolution frequency (Hz) of the flat spot at ``speed_mps``."""
        return flat_spot.revolution_frequency(speed_mps, self.rolling_radius)

    def settled(self, ambient_c: float, speed_mps: float) -> TireState:
        """The equilibrium this tire approaches at a steady speed (state unchanged)."""
        ambient_c, speed_mps, _ = _check_inputs(ambient_c, speed_mps, 0.0)
        p = self.params
        t_eq = thermal.equilibrium_temperature(
            ambient_c, speed_mps, p.rolling_resistance_coefficient, p.tire_load,
            p.tire_heat_loss_parked, p.tire_heat_loss_per_speed,
        )  # fmt: skip
        saved = (self._temperature, self._max_rise, self._phase, self._speed)
        try:
            self._max_rise = max(self._max_rise, t_eq - self._soak_temperature)
            self._phase = math.pi  # report the amplitude, not a point on the dip
            return self._state(t_eq, speed_mps)._replace(flat_spot_height=0.0)
        finally:
            self._temperature, self._max_rise, self._phase, self._speed = saved


# --- offline ----------------------------------------------------------------------------------
