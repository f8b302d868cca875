"""The ground-truth generator's effects do what the physics says (issue 13), and its old API is unchanged.

Every record here is short (6–20 s) so the file runs in seconds. Records with the same seed share
their inputs and white noise, so a record with an effect is compared with the clean one.
"""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.analysis import stats
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")

# Recorded from the generator at HEAD before issue 13 (git 8362081): seed 7, 6 s at 200 Hz, strength
# 1.3 (0 for none), TPMS on: sum|x1|, sum|x2|, x1[-1], x2[-1], sum|F|, sum|zr|, sum(tire temperature).
BEFORE = {
    "none": [3.4552946919390237, 4.873443531683949, -0.0006128683763420737, 0.0009779602531473496],
    "parameter_mismatch": [3.457448605833855, 4.434715120386828, -0.0005587254539707483,
                           -9.182621703729174e-05],
    "tire_warmup": [3.451528498822917, 4.863590290734603, -0.0006099139742402663, 0.0009713628350598589],
    "speed_damping": [3.438554775026833, 4.8734449299727105, -0.000611391886003802, 0.0009774081766923356],
    "progressive_stiffness": [3.4557344055603396, 4.869673702250583, -0.0006127276132809614,
                              0.0009937903793673798],
    "tire_liftoff": [3.481204214120841, 4.8824146820445975, -0.0006127281731594127, 0.0009982324235544428],
    "flat_spot": [3.542606803517232, 4.928353977732392, -0.0012429776785055993, 0.0007271401887566861],
    "sensor_delay": [3.4554471084282845, 4.873048569898964, -0.0006184939320924301, 0.000957163083185684],
    "damper_friction": [3.4499665124920664, 4.749410775760257, -0.0006065567837842459,
                        0.0006038442450993738],
}
INPUTS_BEFORE = [195964.90000000002, 3.356643966180525]
TEMPERATURE_BEFORE = {"tire_warmup": -22152.0}


@pytest.mark.parametrize("effect", list(BEFORE))
def test_old_api_gives_the_records_of_before(effect):
    syn = synth.generate(effect, 0.0 if effect == "none" else 1.3, 7, 6.0, 200.0, "normal", True)
    d = syn.data
    got = [np.sum(np.abs(d.x1)), np.sum(np.abs(d.x2)), d.x1[-1], d.x2[-1]]
    np.testing.assert_allclose(got, BEFORE[effect], rtol=1e-9)
    np.testing.assert_allclose([np.sum(np.abs(d.force)), np.sum(np.abs(d.road_height))], INPUTS_BEFORE,
                               rtol=1e-12)
    assert np.sum(d.tire_temperature_c) == pytest.approx(TEMPERATURE_BEFORE.get(effect, -35908.0))
    assert syn.truth["effect"] == effect and syn.truth["causes"] == ([] if effect == "none" else [effect])


def _pair(effect: str, seed: int = 3, duration: float = 10.0, rate: float = 200.0, noise: float = 0.0,
          **kw) -> tuple[synth.Synthetic, synth.Synthetic]:
    """(the record with the effect, the clean record of the same seed)."""
    return (synth.generate(effect, 1.0, seed, duration, rate, NORMAL, noise=noise, **kw),
            synth.generate("none", 0.0, seed, duration, rate, NORMAL, noise=noise))


def test_damper_asymmetry_damps_rebound_ratio_times_compression():
    """The damper force, read from the body's equation of motion (m2·a2 − c2·travel), over the
    relative velocity: its slope in rebound is `ratio` times that in compression."""
    syn = synth.generate("damper_asymmetry", 1.0, 4, 10.0, 1000.0, NORMAL, effect_params={"ratio": 3.0},
                         noise=0.0)
    tr = syn.truth
    eff = {"k2_compression": tr["compression_damping"], "k2_rebound": tr["rebound_damping"]}
    d = syn.data
    x = truth_simulate(NORMAL, d.dt, d.inputs, eff, return_states=True)
    np.testing.assert_allclose(x[:, [0, 2]], np.column_stack([d.x1, d.x2]), atol=1e-12)
    a2 = np.gradient(x[:, 3], d.dt)
    damper = NORMAL.m2 * a2 - NORMAL.c2 * (x[:, 0] - x[:, 2])
    vrel = x[:, 1] - x[:, 3]
    comp, reb = vrel > 1e-4, vrel < -1e-4
    k_comp = np.sum(damper[comp] * vrel[comp]) / np.sum(vrel[comp] ** 2)
    k_reb = np.sum(damper[reb] * vrel[reb]) / np.sum(vrel[reb] ** 2)
    assert k_reb / k_comp == pytest.approx(3.0, rel=0.03)
    assert (k_comp + k_reb) / 2 == pytest.approx(NORMAL.k2, rel=0.03)  # the mean damping is kept


def test_bump_stop_limits_the_travel_beyond_the_clearance():
    syn, clean = _pair("bump_stop", duration=20.0)
    tr = syn.truth
    assert tr["linear_exceed_fraction"] == pytest.approx(0.10, abs=0.002)
    eff = {"bump_clearance": tr["clearance"], "bump_stiffness": tr["stiffness"], "bump_exponent": 1.0}
    d = syn.data
    with_stop = truth_simulate(NORMAL, d.dt, d.inputs, eff, return_states=True)
    without = truth_simulate(NORMAL, d.dt, d.inputs, {}, return_states=True)
    np.testing.assert_allclose(with_stop[:, [0, 2]], np.column_stack([d.x1, d.x2]), atol=1e-12)
    np.testing.assert_allclose(without[:, [0, 2]], np.column_stack([clean.data.x1, clean.data.x2]),
                               atol=1e-12)
    over_with = with_stop[:, 0] - with_stop[:, 2] - tr["clearance"]
    over_without = without[:, 0] - without[:, 2] - tr["clearance"]
    print(f"beyond the clearance: {np.mean(over_with > 0):.3f} of the time "
          f"(linear {np.mean(over_without > 0):.3f}), at most {over_with.max() * 1e3:.2f} mm "
          f"(linear {over_without.max() * 1e3:.2f} mm)")
    assert np.mean(over_with > 0) < 0.85 * np.mean(over_without > 0)
    assert over_with.max() < 0.85 * over_without.max()  # a 5·c2 stop: 7.3 against 9.9 mm here
    edge = synth.generate("bump_stop", 1.0, 3, 20.0, 200.0, NORMAL, noise=0.0,
                          effect_params=synth.EDGE_CASES["bump_stop_5_percent"][1])
    assert edge.truth["linear_exceed_fraction"] == pytest.approx(0.05, abs=0.002)


def test_input_gain_acts_with_another_gain_than_recorded():
    syn, clean = _pair("input_gain")
    d = syn.data
    assert syn.truth["input"] == "road_height" and syn.truth["gain"] == pytest.approx(0.9)
    np.testing.assert_array_equal(d.road_height, clean.data.road_height)  # recorded as before
    acting = d.inputs.copy()
    acting[:, 1] *= 0.9
    y = np.column_stack([d.x1, d.x2])
    np.testing.assert_allclose(y, truth_simulate(NORMAL, d.dt, acting, {}), atol=1e-12)
    assert stats.fit_percent(y[:, 0], np.asarray(clean.data.x1)) < 95.0


def test_input_gain_actuator_sign_flip_adds_an_actuator():
    prm = synth.EDGE_CASES["input_gain_actuator_sign"][1]
    syn = synth.generate("input_gain", 1.0, 3, 10.0, 200.0, NORMAL, noise=0.0, effect_params=prm)
    plain = synth.generate("none", 0.0, 3, 10.0, 200.0, NORMAL, noise=0.0, actuator=True)
    d = syn.data
    assert syn.truth["actuator_rms"] == synth.DEFAULT_ACTUATOR_RMS
    assert np.std(d.actuator_force) == pytest.approx(synth.DEFAULT_ACTUATOR_RMS, rel=0.01)
    np.testing.assert_array_equal(d.actuator_force, plain.data.actuator_force)
    flipped = d.inputs.copy()
    flipped[:, 2] *= -1.0
    np.testing.assert_allclose(np.column_stack([d.x1, d.x2]), truth_simulate(NORMAL, d.dt, flipped, {}),
                               atol=1e-12)
    np.testing.assert_allclose(np.column_stack([plain.data.x1, plain.data.x2]),
                               truth_simulate(NORMAL, d.dt, plain.data.inputs, {}), atol=1e-12)
    with pytest.raises(ValueError, match="unknown input"):
        synth.generate("input_gain", effect_params={"input": "steering"}, duration=2.0)


def test_sensor_gain_measures_gain_times_truth_plus_offset_plus_noise():
    syn, clean = _pair("sensor_gain")
    tr = syn.truth
    assert tr["output"] == "x2" and tr["gain"] == pytest.approx(0.92)
    true_x2 = np.asarray(clean.data.x2)
    assert tr["offset"] == pytest.approx(0.1 * np.sqrt(np.mean(true_x2**2)))
    np.testing.assert_allclose(syn.data.x2, 0.92 * true_x2 + tr["offset"], atol=1e-15)
    np.testing.assert_array_equal(syn.data.x1, clean.data.x1)
    noisy = synth.generate("sensor_gain", 1.0, 3, 10.0, 200.0, NORMAL)
    slope, intercept = np.polyfit(true_x2, noisy.data.x2, 1)
    assert slope == pytest.approx(0.92, abs=0.005)
    assert intercept == pytest.approx(noisy.truth["offset"], abs=2e-5)
    resid = noisy.data.x2 - (0.92 * true_x2 + noisy.truth["offset"])
    assert np.std(resid) == pytest.approx(noisy.truth["noise_sd"]["x2"], rel=0.05)


@pytest.mark.parametrize("delay_ms, shift", [(-30, -6), (90, 18)])
def test_sensor_delay_of_either_sign_shifts_the_measurement(delay_ms, shift):
    syn, clean = _pair("sensor_delay", effect_params={"delay": delay_ms / 1000.0})
    y, c = np.asarray(syn.data.x1), np.asarray(clean.data.x1)
    if shift < 0:  # the measurement leads the truth: it reads the state 30 ms ahead; the tail is dropped
        assert syn.data.n == clean.data.n + shift
        np.testing.assert_allclose(y, c[-shift:], rtol=1e-9, atol=1e-12)
    else:
        assert syn.data.n == clean.data.n
        np.testing.assert_allclose(y[shift:], c[:-shift], rtol=1e-9, atol=1e-12)
    lags = stats.ccf(c[: y.size], y, 30)
    assert int(np.argmax(lags)) - 30 == shift


def test_pairs_carry_both_effects():
    syn = synth.generate(effects=[("sensor_delay", 1.0), ("damper_friction", 1.0)], seed=3, duration=10.0,
                         noise=0.0)
    tr = syn.truth
    assert tr["causes"] == ["sensor_delay", "damper_friction"] and tr["cause"] == "sensor_delay"
    assert not tr["out_of_library"] and [e["effect"] for e in tr["effects"]] == tr["causes"]
    d = syn.data
    eff = {"friction": tr["effects"][1]["friction_force"], "v0": 0.01}
    expected = truth_simulate(NORMAL, d.dt, d.inputs, eff, delay=tr["effects"][0]["delay"])
    np.testing.assert_allclose(np.column_stack([d.x1, d.x2]), expected, atol=1e-12)
    for bad in ([("sensor_delay", 1.0), ("sensor_delay", 2.0)], [("warp_drive", 1.0)]):
        with pytest.raises(ValueError):
            synth.generate(effects=bad, duration=2.0)
    with pytest.raises(ValueError, match="not both"):
        synth.generate("flat_spot", effects=[("sensor_delay", 1.0)], duration=2.0)


@pytest.mark.parametrize("name", synth.OUT_OF_LIBRARY)
def test_out_of_library_cases_have_the_right_flags(name):
    syn, clean = _pair(name)
    tr = syn.truth
    assert tr["name"] == name and tr["causes"] == []
    if name == "coloured_sensor_noise":
        assert tr["cause"] == "none" and tr["out_of_library"] is False
        extra = np.asarray(syn.data.x1) - np.asarray(clean.data.x1)  # the same white noise (none here)
        assert np.std(extra) == pytest.approx(tr["sd"]["x1"], rel=0.35)
        assert stats.acf(extra, 1)[1] == pytest.approx(tr["ar1"], abs=0.03)
    else:
        assert tr["cause"] == "unexplained" and tr["out_of_library"] is True
    if name == "unmeasured_road":
        assert not np.any(syn.data.road_height) and np.any(clean.data.road_height)
        np.testing.assert_array_equal(syn.data.x1, clean.data.x1)  # it rolled over the same road
    if name == "third_mass":
        assert tr["true_params"]["body_mass"] == pytest.approx(NORMAL.m2 - tr["mass"])
        assert stats.fit_percent(np.asarray(clean.data.x2), np.asarray(syn.data.x2)) < 99.99
    if name == "sensor_gain_drift":
        assert syn.data.x2[-1] / clean.data.x2[-1] == pytest.approx(0.9, rel=1e-9)
        assert syn.data.x2[0] == clean.data.x2[0]


@pytest.mark.parametrize("name", list(synth.EDGE_CASES))
def test_every_edge_case_generates_finite_records_that_differ_from_clean(name):
    eid, prm = synth.EDGE_CASES[name]
    syn, clean = _pair(eid, duration=6.0, effect_params=prm)
    y = np.column_stack([syn.data.x1, syn.data.x2])
    assert np.all(np.isfinite(y)) and syn.truth["causes"] == [eid]
    n = syn.data.n
    assert np.max(np.abs(y - np.column_stack([clean.data.x1[:n], clean.data.x2[:n]]))) > 1e-6


def test_power_law_tire_has_stiffness_c1_at_rest():
    from tire_start_ros.testing.truth import _deriv

    syn = synth.generate("progressive_stiffness", effect_params={"exponent": 1.5}, duration=2.0)
    tr = syn.truth
    eff = {"power_n": 1.5, "power_w": tr["static_load"], "power_qs": tr["static_compression"]}
    h = 1e-7

    def tire(q: float) -> float:
        accel = _deriv(-q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, NORMAL.c1, 0.0, NORMAL, eff)[1]
        return accel * NORMAL.m1 - NORMAL.c2 * q  # the tire's force (the strut's spring taken out)

    assert (tire(h) - tire(-h)) / (2 * h) == pytest.approx(NORMAL.c1, rel=1e-5)
    q = tr["static_compression"]  # doubling the total compression multiplies the total force by 2^1.5
    assert tr["static_load"] + tire(q) == pytest.approx(tr["static_load"] * 2**1.5, rel=1e-9)
    assert tire(-1.1 * q) == pytest.approx(-tr["static_load"])  # off the road: no force at all
