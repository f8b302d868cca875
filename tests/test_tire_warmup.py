"""Thermal model, warm-up drive, flat spot, the per-sample API and its input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tire_start_ros.config.schema import all_specs
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.tire import flat_spot, thermal
from tire_start_ros.tire.drive import simulate_drive
from tire_start_ros.tire.parameters import WARMUP_PARAMETER_NAMES, WarmupParams
from tire_start_ros.tire.warmup import TireWarmup


@pytest.fixture(scope="module")
def drives() -> dict[float, object]:
    return {v: simulate_drive(None, -30.0, v, duration_s=3600.0, dt=2.0) for v in (15.0, 25.0)}


# --- calibration and the warm-up drive -------------------------------------------------------


def test_defaults_are_the_calibrated_values() -> None:
    calibrated = thermal.calibrate_thermal()
    p = WarmupParams.from_values()
    for name, value in calibrated.items():
        assert getattr(p, name) == pytest.approx(value, rel=5e-3), name


@pytest.mark.parametrize("speed", [15.0, 25.0])
def test_warmup_rise_within_cited_bands(drives: dict, speed: float) -> None:
    d = drives[speed]
    t_rise = d.settled.temperature_c - d.temperature_c[0]
    p_rise = d.settled.pressure_pa - d.pressure_pa[0]
    assert 20.0 <= t_rise <= 30.0
    assert 14e3 <= p_rise <= 28e3  # 2–4 psi
    for name in ("temperature_c", "pressure_pa"):
        t90 = d.time_to_90_percent(name)
        assert t90 is not None and 15 * 60 <= t90 <= 30 * 60, (name, t90)
    assert d.settled.temperature_c > -30.0  # equilibrium above ambient


def test_highway_rise_is_25_to_30_kelvin(drives: dict) -> None:
    d = drives[25.0]
    assert 25.0 <= d.settled.temperature_c - d.temperature_c[0] <= 30.0
    assert d.time_to_90_percent("temperature_c") < drives[15.0].time_to_90_percent("temperature_c")


@pytest.mark.parametrize("speed", [15.0, 25.0])
def test_monotone_approach_to_settled(drives: dict, speed: float) -> None:
    d = drives[speed]
    assert np.all(np.diff(d.temperature_c) > 0.0)
    assert np.all(np.diff(d.pressure_pa) > 0.0)
    assert np.all(np.diff(d.tire_stiffness) < 0.0)  # softens as it warms and inflates
    assert np.all(np.diff(d.tire_damping) < 0.0)
    assert np.all(d.temperature_c < d.settled.temperature_c)
    assert d.temperature_c[-1] == pytest.approx(d.settled.temperature_c, abs=0.5)
    assert d.tire_stiffness[0] == pytest.approx(1.7e6, rel=1e-4)
    summary = d.summary()
    assert summary["speed_mps"] == speed
    assert summary["settled"]["tire_stiffness"] < summary["start"]["tire_stiffness"]


def test_t90_matches_time_constant(drives: dict) -> None:
    p = WarmupParams.from_values()
    tau = thermal.time_constant(25.0, p.tire_heat_capacity, p.tire_heat_loss_parked,
                                p.tire_heat_loss_per_speed)
    assert drives[25.0].time_to_90_percent("temperature_c") == pytest.approx(tau * math.log(10), rel=2e-3)


def test_cooling_when_parked() -> None:
    warm = TireWarmup(None, temperature_c=0.0)
    temps = [warm.step(-30.0, 0.0, 60.0).temperature_c for _ in range(180)]
    assert np.all(np.diff(temps) < 0.0)
    assert min(temps) > -30.0
    assert (temps[-1] + 30.0) / 30.0 < 0.05  # "cold" after 3 h: < 5 % of the rise left


def test_exponential_update_is_exact_for_any_dt() -> None:
    one = TireWarmup(None, temperature_c=-30.0)
    many = TireWarmup(None, temperature_c=-30.0)
    big = one.step(-30.0, 20.0, 600.0).temperature_c
    for _ in range(6000):
        small = many.step(-30.0, 20.0, 0.1).temperature_c
    assert big == pytest.approx(small, abs=1e-9)
    huge = TireWarmup(None, temperature_c=-30.0).step(-30.0, 20.0, 1e6).temperature_c
    p = WarmupParams.from_values()
    assert huge == pytest.approx(
        thermal.equilibrium_temperature(-30.0, 20.0, p.rolling_resistance_coefficient, p.tire_load,
                                        p.tire_heat_loss_parked, p.tire_heat_loss_per_speed),
        abs=1e-9,
    )


def test_speed_profile_is_zero_order_hold() -> None:
    d = simulate_drive(None, -30.0, (np.array([0.0, 100.0]), np.array([10.0, 0.0])), 200.0, 1.0)
    assert np.all(d.speed_mps[1:101] == 10.0) and np.all(d.speed_mps[101:] == 0.0)
    assert np.argmax(d.temperature_c) == 100  # heats while rolling, cools once parked


# --- flat spot -------------------------------------------------------------------------------


def test_rolling_radius_of_the_seed_tire() -> None:
    assert flat_spot.unloaded_radius("265/70R16") == pytest.approx(0.2032 + 0.1855, abs=1e-12)
    assert flat_spot.rolling_radius("265/70R16") == pytest.approx(3.05 / math.pi * 0.3887, rel=1e-12)
    with pytest.raises(ParameterError, match="tire_size"):
        flat_spot.parse_tire_size("big tyre")


def test_flat_spot_repeats_once_per_revolution() -> None:
    warm = TireWarmup.cold_start(-30.0, 10.0)
    speed, dt = 15.0, 1e-4
    heights = np.array([warm.step(-30.0, speed, dt).flat_spot_height for _ in range(20000)])
    r = warm.rolling_radius
    frequency = speed / (2 * math.pi * r)
    assert warm.revolution_frequency(speed) == pytest.approx(frequency, rel=1e-12)
    minima = np.flatnonzero((heights[1:-1] < heights[:-2]) & (heights[1:-1] <= heights[2:])) + 1
    periods = np.diff(minima) * dt
    assert periods == pytest.approx(1.0 / frequency, abs=2 * dt)
    assert heights.max() == 0.0 and heights.min() < -0.45e-3  # a dip, up to the amplitude


def test_flat_spot_at_start_and_fading() -> None:
    warm = TireWarmup.cold_start(-30.0, 10.0)
    first = warm.state
    assert first.flat_spot_amplitude == pytest.approx(0.5e-3, rel=1e-4)
    assert first.flat_spot_height == pytest.approx(-first.flat_spot_amplitude, rel=1e-12)
    amplitudes = [warm.step(-30.0, 25.0, 1.0).flat_spot_amplitude for _ in range(600)]
    assert np.all(np.diff(amplitudes) <= 0.0) and amplitudes[0] < first.flat_spot_amplitude
    assert amplitudes[-1] == 0.0  # gone once warmed by flat_spot_recovery_rise
    for _ in range(100):  # cooling again does not bring it back
        assert warm.step(-30.0, 0.0, 600.0).flat_spot_amplitude == 0.0


def test_no_flat_spot_without_soak() -> None:
    assert TireWarmup.cold_start(-30.0, 0.0).state.flat_spot_amplitude == 0.0


# --- API inputs ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("ambient", "speed", "dt", "word"),
    [
        (61.0, 10.0, 0.01, "ambient"),
        (-61.0, 10.0, 0.01, "ambient"),
        (math.nan, 10.0, 0.01, "ambient"),
        (math.inf, 10.0, 0.01, "ambient"),
        (0.0, -1.0, 0.01, "speed"),
        (0.0, math.nan, 0.01, "speed"),
        (0.0, math.inf, 0.01, "speed"),
        (0.0, 10.0, -0.01, "dt"),
        (0.0, 10.0, math.nan, "dt"),
        (0.0, 10.0, math.inf, "dt"),
        ("cold", 10.0, 0.01, "ambient"),
        (0.0, None, 0.01, "speed"),
    ],
)
def test_bad_step_input_raises_and_keeps_state(ambient, speed, dt, word: str) -> None:
    warm = TireWarmup.cold_start(-30.0, 10.0)
    warm.step(-30.0, 10.0, 5.0)
    before = warm.state
    with pytest.raises(ParameterError, match=word):
        warm.step(ambient, speed, dt)
    assert warm.state == before


def test_int_inputs_are_accepted() -> None:
    warm = TireWarmup.cold_start(-30, 10)
    assert warm.step(-30, 15, 1).temperature_c > warm.step(-30, 0, 0).temperature_c - 1.0


def test_cold_start_and_params_refuse_bad_values() -> None:
    with pytest.raises(ParameterError, match="ambient"):
        TireWarmup.cold_start(-70.0, 10.0)
    with pytest.raises(ParameterError, match="soak_hours"):
        TireWarmup.cold_start(-30.0, -1.0)
    with pytest.raises(ParameterError, match="set_pressure"):
        WarmupParams.from_values({"set_pressure": math.nan})
    with pytest.raises(ParameterError, match="tire_heat_capacity"):
        WarmupParams.from_values({"tire_heat_capacity": 0.0})
    with pytest.raises(ParameterError, match="adverse_tire_stiffness"):
        WarmupParams.from_values({"adverse_tire_stiffness": 0.5e6})
    with pytest.raises(ParameterError, match="adverse_tire_temperature"):
        WarmupParams.from_values({"adverse_tire_temperature": 20.0})
    with pytest.raises(ParameterError, match="soak_hours"):
        TireWarmup.cold_start(-30.0, "long")


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True, width=64),
            st.floats(allow_nan=True, allow_infinity=True, width=64),
            st.floats(allow_nan=True, allow_infinity=True, width=64),
        ),
        min_size=1,
        max_size=20,
    ),
    st.booleans(),
)
def test_fuzz_step_never_yields_nan(calls, speed_dependent: bool) -> None:
    warm = TireWarmup.cold_start(-30.0, 10.0, {"speed_dependent_damping": speed_dependent})
    for ambient, speed, dt in calls:
        try:
            state = warm.step(ambient, speed, dt)
        except ParameterError:
            state = warm.state
        assert all(math.isfinite(x) for x in state), state
        assert state.tire_stiffness > 0.0 and state.tire_damping > 0.0 and state.pressure_pa >= 0.0


# --- parameter table -------------------------------------------------------------------------


def test_parameters_registered_in_schema() -> None:
    specs = all_specs()
    for name in WARMUP_PARAMETER_NAMES:
        assert specs[name].group == "warmup"
        assert specs[name].unit is not None and specs[name].description
    assert specs["set_pressure"].default == 0.24e6 and specs["set_temperature"].default == 20.0
    assert WarmupParams.from_values().as_dict() == {n: specs[n].default for n in WARMUP_PARAMETER_NAMES}
    # names of other groups (the quarter-car constants, node settings) are ignored
    assert WarmupParams.from_values({"wheel_mass": 30.0, "warmup": True}).set_pressure == 0.24e6


def test_benchmark_runs() -> None:
    """The benchmark's measurement works (its figures go to bench/RESULTS.md, not into asserts)."""
    from bench.bench_warmup import measure

    results = measure(calls=5000, repeats=3)
    assert results
    for r in results.values():
        assert 0.0 < r["min_us"] <= r["median_us"] <= r["max_us"]
