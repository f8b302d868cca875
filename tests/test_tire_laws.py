"""Stiffness/damping laws (coefficients.py) and the gas law (pressure.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tire_start_ros.core.errors import ParameterError
from tire_start_ros.tire import pressure
from tire_start_ros.tire.coefficients import CoefficientLaw, formula_1_damping, speed_damping_factor
from tire_start_ros.tire.drive import cold_soak_report
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import TireWarmup

SET_P, SET_T, COLD_T = 0.24e6, 20.0, -30.0


@pytest.fixture(scope="module")
def warm() -> TireWarmup:
    return TireWarmup(WarmupParams.from_values())


def test_presets_hit_exactly(warm: TireWarmup) -> None:
    c_normal, k_normal = warm.coefficients(20.0, 0.24e6)
    c_adverse, k_adverse = warm.coefficients(-30.0, 0.8 * 0.24e6)
    assert c_normal == pytest.approx(1.5e6, rel=1e-9)
    assert k_normal == pytest.approx(10.0, rel=1e-9)
    assert c_adverse == pytest.approx(1.7e6, rel=1e-9)
    assert k_adverse == pytest.approx(12.0, rel=1e-9)


def test_step_state_at_normal_state_is_the_normal_preset() -> None:
    state = TireWarmup(None, temperature_c=20.0).state  # just set: 0.24 MPa at +20 °C
    assert state.pressure_pa == pytest.approx(0.24e6, rel=1e-12)
    assert state.tire_stiffness == pytest.approx(1.5e6, rel=1e-9)
    assert state.tire_damping == pytest.approx(10.0, rel=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 0.69), st.floats(0.0, 0.6))
def test_presets_exact_for_any_pressure_share(share_c: float, share_k: float) -> None:
    params = WarmupParams.from_values(
        {"stiffness_pressure_share": share_c, "damping_pressure_share": share_k}
    )
    warm = TireWarmup(params)
    assert warm.coefficients(20.0, 0.24e6) == pytest.approx((1.5e6, 10.0), rel=1e-9)
    assert warm.coefficients(-30.0, 0.192e6) == pytest.approx((1.7e6, 12.0), rel=1e-9)


def test_pressure_sensitivity_is_pfz1_at_the_normal_state(warm: TireWarmup) -> None:
    h = 1.0
    c_hi, _ = warm.coefficients(20.0, 0.24e6 + h)
    c_lo, _ = warm.coefficients(20.0, 0.24e6 - h)
    dlnc_dlnp = (math.log(c_hi) - math.log(c_lo)) / (math.log(0.24e6 + h) - math.log(0.24e6 - h))
    assert dlnc_dlnp == pytest.approx(0.7, rel=1e-6)


def test_rubber_part_stiffens_in_the_cold(warm: TireWarmup) -> None:
    temps = np.linspace(-60.0, 60.0, 25)
    stiffness = [warm.coefficients(t, 0.24e6)[0] for t in temps]
    damping = [warm.coefficients(t, 0.24e6)[1] for t in temps]
    assert np.all(np.diff(stiffness) < 0.0)
    assert np.all(np.diff(damping) < 0.0)


def test_step_matches_reference_laws() -> None:
    warm = TireWarmup.cold_start(-30.0, 10.0, {"speed_dependent_damping": True})
    for _ in range(50):
        s = warm.step(-30.0, 12.0, 7.0)
    assert s.pressure_pa == pytest.approx(warm.pressure_at(s.temperature_c), rel=1e-12)
    c1, k1 = warm.coefficients(s.temperature_c, s.pressure_pa, 12.0)
    assert s.tire_stiffness == pytest.approx(c1, rel=1e-12)
    assert s.tire_damping == pytest.approx(k1, rel=1e-12)


def test_law_refuses_a_preset_below_its_pneumatic_part() -> None:
    with pytest.raises(ParameterError, match="tire_stiffness"):
        CoefficientLaw.through_presets("tire_stiffness", 0.99, 1.5e6, 20, 0.24e6, 1.0e6, -30, 0.24e6)


# --- speed factor, formula (1) ---------------------------------------------------------------


def test_speed_factor_is_one_at_the_reference() -> None:
    assert speed_damping_factor(15.0, 39.0, 15.0, 39.0) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("v", [1.0, 3.0, 10.0, 20.0, 25.0])
@pytest.mark.parametrize("f", [5.0, 20.0, 100.0])
def test_speed_factor_follows_formula_1(v: float, f: float) -> None:
    expected = formula_1_damping(v, f) / formula_1_damping(15.0, 39.0)
    assert speed_damping_factor(v, f, 15.0, 39.0) == pytest.approx(float(expected), rel=1e-12)


def test_formula_1_printed_value() -> None:
    # 1313.2 · 10^-1.196 · 10^(0.114 ln 10 − 0.364), by hand
    expected = 1313.2 * 10**-1.196 * 10 ** (0.114 * math.log(10.0) - 0.364)
    assert float(formula_1_damping(10.0, 10.0)) == pytest.approx(expected, rel=1e-12)


def test_speed_factor_clipped_outside_validity() -> None:
    assert speed_damping_factor(0.0, 39.0, 15.0, 39.0) == speed_damping_factor(1.0, 39.0, 15.0, 39.0)
    assert speed_damping_factor(0.3, 39.0, 15.0, 39.0) == speed_damping_factor(1.0, 39.0, 15.0, 39.0)
    assert speed_damping_factor(40.0, 39.0, 15.0, 39.0) == speed_damping_factor(25.0, 39.0, 15.0, 39.0)
    assert speed_damping_factor(10.0, 1.0, 15.0, 39.0) == speed_damping_factor(10.0, 5.0, 15.0, 39.0)
    assert speed_damping_factor(10.0, 500.0, 15.0, 39.0) == speed_damping_factor(10.0, 100.0, 15.0, 39.0)


def test_speed_dependent_damping_in_step() -> None:
    warm = TireWarmup(WarmupParams.from_values({"speed_dependent_damping": True}), temperature_c=20.0)
    at_reference = warm.step(20.0, 15.0, 0.0).tire_damping
    at_25 = warm.step(20.0, 25.0, 0.0).tire_damping
    parked = warm.step(20.0, 0.0, 0.0).tire_damping
    at_1 = warm.step(20.0, 1.0, 0.0).tire_damping
    assert at_reference == pytest.approx(10.0, rel=1e-9)
    assert at_25 / at_reference == pytest.approx(
        float(formula_1_damping(25.0, 39.0) / formula_1_damping(15.0, 39.0)), rel=1e-9
    )
    assert parked == pytest.approx(at_1, rel=1e-12)
    off = TireWarmup(None, temperature_c=20.0)
    assert off.step(20.0, 25.0, 0.0).tire_damping == pytest.approx(10.0, rel=1e-9)


# --- gas law and the cold soak ---------------------------------------------------------------


def test_fixed_volume_gas_law_by_hand() -> None:
    expected = (SET_P + 101325.0) * (273.15 - 30.0) / (273.15 + 20.0) - 101325.0
    got = pressure.fixed_volume_gauge_pressure(COLD_T, SET_P, SET_T)
    assert got == pytest.approx(expected, rel=1e-12)
    assert 100.0 * (1.0 - got / SET_P) == pytest.approx(24.256, abs=1e-3)


def test_naive_gauge_law_by_hand() -> None:
    got = pressure.naive_gauge_pressure(COLD_T, SET_P, SET_T)
    assert got == pytest.approx(SET_P * 243.15 / 293.15, rel=1e-12)
    assert 100.0 * (1.0 - got / SET_P) == pytest.approx(17.056, abs=1e-3)


def test_volume_compliance_calibration_round_trip() -> None:
    beta = pressure.calibrate_volume_compliance(0.8 * SET_P, COLD_T, SET_P, SET_T)
    assert pressure.gauge_pressure(COLD_T, SET_P, SET_T, volume_compliance=beta) == pytest.approx(
        0.8 * SET_P, rel=1e-12
    )
    default = WarmupParams.from_values().tire_volume_compliance
    assert default == pytest.approx(beta, rel=1e-3)  # the default is the calibrated value


def test_cold_soak_final_model_within_tolerance_of_measurement() -> None:
    report = cold_soak_report(None, -30.0, 10.0)
    assert report["matches_seed_conditions"] is True
    assert report["measured_drop_percent"] == 20.0
    assert abs(report["drop_percent"] - 20.0) < 0.1  # stated tolerance: 0.1 percentage point
    assert report["gas_law_fixed_volume_drop_percent"] == pytest.approx(24.256, abs=0.01)
    assert report["naive_gauge_law_drop_percent"] == pytest.approx(17.055, abs=0.01)
    assert report["temperature_c"] == pytest.approx(-30.0, abs=0.01)  # soaked through in 10 h
    assert report["tire_stiffness"] == pytest.approx(1.7e6, rel=1e-4)
    assert report["tire_damping"] == pytest.approx(12.0, rel=1e-4)


@pytest.mark.parametrize("beta", [0.0, 7.26e-7, 3e-6])
def test_gas_law_at_set_state_and_monotone(beta: float) -> None:
    assert pressure.gauge_pressure(SET_T, SET_P, SET_T, volume_compliance=beta) == pytest.approx(
        SET_P, rel=1e-12
    )
    temps = np.linspace(-60.0, 100.0, 33)
    values = [pressure.gauge_pressure(t, SET_P, SET_T, volume_compliance=beta) for t in temps]
    assert np.all(np.diff(values) > 0.0)


def test_compliance_damps_the_temperature_sensitivity() -> None:
    rigid = pressure.pressure_temperature_slope(-30.0, SET_P, SET_T)
    compliant = pressure.pressure_temperature_slope(-30.0, SET_P, SET_T, volume_compliance=7.26e-7)
    assert rigid == pytest.approx((SET_P + 101325.0) / 293.15, rel=1e-6)
    assert 0.7 * rigid < compliant < 0.9 * rigid


def test_gauge_pressure_floored_at_zero() -> None:
    assert pressure.gauge_pressure(-60.0, 1.0e4, 60.0) == 0.0
