"""Tire radial stiffness c1(T, p) and damping k1(T, p, v) during warm-up.

Physical form, for both coefficients (X = c1 or k1):

    X(T, p) = a·p + X_r,n · exp(−α·(T − T_n))                                       (C1)

* a·p, the pneumatic part, proportional to gauge pressure p (Pa). Its share of X at the normal
  state, a·p_n / X_n, is the pressure sensitivity d ln X / d ln p. For stiffness this is
  MF-Tyre/MF-Swift's PFZ1 (vertical stiffness C_z = C_z0·(1 + PFZ1·dp_i)); PFZ1 ≈ 0.7 is a typical
  identified value (Besselink, Schmeitz & Pacejka 2010, "An improved Magic Formula/Swift tire
  model that can handle inflation pressure changes", Veh. Syst. Dyn. 48 S1; Pacejka, "Tire and
  Vehicle Dynamics", 3rd ed.). For damping the seed's literature review ([4] in the seed) reports
  only a slight change with pressure: share 0.2 (assumption).
* X_r·exp(−α(T − T_n)), the rubber (carcass) part, which stiffens and gets lossier in the cold,
  as rubber does between room temperature and its glass transition (an exponential in T is the
  usual local form of the WLF/Arrhenius shift; assumption).

The two unknowns X_r,n and α are solved so that (C1) passes *exactly* through the two presets:
normal (c1 = 1.5e6 N/m, k1 = 10 N·s/m at 0.24 MPa, +20 °C; contract assumption, the seed's
Table 1 is missing) and adverse (the seed's Table 2, c1 = 1.7e6 N/m, k1 = 12 N·s/m, at the seed's
measured state −30 °C and 20 % below 0.24 MPa, i.e. 0.192 MPa).

Speed dependence of k1 (optional), the shape of the seed's formula (1) (from the seed's ref. [2]):

    c(V, ω) = 1313.2 · V^−1.196 · ω^(0.114·ln V − 0.364)   V in m/s, ω in Hz          (C2)
    k1(T, p, V) = k1(T, p) · c(V, f) / c(V_ref, f_ref)

valid for 1 ≤ V ≤ 25 m/s and 5 ≤ f ≤ 100 Hz; inputs are clipped into that range. In particular
below 1 m/s, including parked, the factor is held at its 1 m/s value (the formula says nothing
about a tire that is not rolling; holding it keeps k1 continuous).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tire_start_ros.core.errors import ParameterError

FORMULA_1_SPEED_RANGE = (1.0, 25.0)  # m/s
FORMULA_1_FREQUENCY_RANGE = (5.0, 100.0)  # Hz


@dataclass(frozen=True)
class CoefficientLaw:
    """(C1): X = pressure_gain·p + rubber_at_reference·exp(−α·(T − reference_temperature)).

    α is ``rubber_temperature_coefficient``.
    """

    pressure_gain: float  # unit of X per Pa
    rubber_at_reference: float  # unit of X
    rubber_temperature_coefficient: float  # 1/K; > 0 means stiffer (lossier) when cold
    reference_temperature: float  # °C

    def __call__(self, temperature_c: ArrayLike, pressure_pa: ArrayLike) -> float | np.ndarray:
        """X at a tire temperature (°C) and gauge pressure (Pa): floats give a float, arrays an
        array (the analysis evaluates a whole record's trajectory at once)."""
        if isinstance(temperature_c, (int, float)) and isinstance(pressure_pa, (int, float)):
            return self.pressure_gain * pressure_pa + self.rubber_at_reference * math.exp(
                -self.rubber_temperature_coefficient * (temperature_c - self.reference_temperature)
            )
        t = np.asarray(temperature_c, dtype=float)
        return self.pressure_gain * np.asarray(pressure_pa, dtype=float) + self.rubber_at_reference * np.exp(
            -self.rubber_temperature_coefficient * (t - self.reference_temperature)
        )

    @classmethod
    def through_presets(
        cls,
        name: str,
        pressure_share: float,
        normal_value: float,
        normal_temperature: float,
        normal_pressure: float,
        adverse_value: float,
        adverse_temperature: float,
        adverse_pressure: float,
    ) -> CoefficientLaw:
        """The law with the given pneumatic share at the normal state, exact at both presets."""
        if not 0.0 <= pressure_share < 1.0:
            raise ParameterError(f"{name}: pressure share must be in [0, 1), got {pressure_share}")
        if normal_temperature == adverse_temperature:
            raise ParameterError(f"{name}: the two preset states need different temperatures")
        gain = pressure_share * normal_value / normal_pressure
        rubber_normal = normal_value - gain * normal_pressure
        rubber_adverse = adverse_value - gain * adverse_pressure
        if rubber_adverse <= 0.0:
            raise ParameterError(
                f"{name}: the adverse preset {adverse_value:g} is below its pneumatic part "
                f"{gain * adverse_pressure:g}; lower the pressure share"
            )
        ratio = rubber_adverse / rubber_normal if rubber_normal > 0.0 else math.nan
        alpha = (-math.log(ratio) / (adverse_temperature - normal_temperature)
                 if math.isfinite(ratio) and ratio > 0.0 else math.nan)
        if not math.isfinite(alpha):  # e.g. presets of 1e-320: the ratio under- or overflows
            raise ParameterError(
                f"{name}: the presets' rubber parts {rubber_normal:g} (normal) and {rubber_adverse:g} "
                "(adverse) give no temperature law (their ratio is not a finite positive number)"
            )
        return cls(gain, rubber_normal, alpha, normal_temperature)


def formula_1_damping(speed_mps: ArrayLike, frequency_hz: ArrayLike) -> np.ndarray:
    """The seed's formula (1) as printed, N·s/m, without clipping (for comparison and tests)."""
    v = np.asarray(speed_mps, dtype=float)
    w = np.asarray(frequency_hz, dtype=float)
    return 1313.2 * v**-1.196 * w ** (0.114 * np.log(v) - 0.364)


def speed_damping_factor(
    speed_mps: float, frequency_hz: float, reference_speed: float, reference_frequency: float
) -> float:
    """c(V, f)/c(V_ref, f_ref) of (C2), both points clipped into formula (1)'s validity range.

    Written with logarithms so it is plain float math (a few hundred ns).
    """
    v_lo, v_hi = FORMULA_1_SPEED_RANGE
    f_lo, f_hi = FORMULA_1_FREQUENCY_RANGE
    lv = math.log(min(max(speed_mps, v_lo), v_hi))
    lf = math.log(min(max(frequency_hz, f_lo), f_hi))
    lv0 = math.log(min(max(reference_speed, v_lo), v_hi))
    lf0 = math.log(min(max(reference_frequency, f_lo), f_hi))
    # ln c = ln 1313.2 − 1.196 ln V + (0.114 ln V − 0.364) ln ω
    return math.exp(-1.196 * (lv - lv0) + 0.114 * (lv * lf - lv0 * lf0) - 0.364 * (lf - lf0))


def formula_1_speed_exponent(frequency_hz: float) -> float:
    """(C2) at a fixed excitation frequency f is a power law in V: c ∝ V^(0.114 ln f − 1.196)."""
    f_lo, f_hi = FORMULA_1_FREQUENCY_RANGE
    return 0.114 * math.log(min(max(float(frequency_hz), f_lo), f_hi)) - 1.196


def speed_damping_factors(
    speed_mps: ArrayLike, frequency_hz: float, reference_speed: float, reference_frequency: float
) -> np.ndarray:
    """:func:`speed_damping_factor` for an array of speeds (the same clipping), as an array."""
    v_lo, v_hi = FORMULA_1_SPEED_RANGE
    f_lo, f_hi = FORMULA_1_FREQUENCY_RANGE
    lv = np.log(np.clip(np.asarray(speed_mps, dtype=float), v_lo, v_hi))
    lf = math.log(min(max(frequency_hz, f_lo), f_hi))
    lv0 = math.log(min(max(reference_speed, v_lo), v_hi))
    lf0 = math.log(min(max(reference_frequency, f_lo), f_hi))
    return np.exp(-1.196 * (lv - lv0) + 0.114 * (lv * lf - lv0 * lf0) - 0.364 * (lf - lf0))
