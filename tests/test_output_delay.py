"""A sensor delay on one output only (found from outside, session 25).

An outside simulator's records with one sensor late and the other on time: x2 25 ms late (500 Hz)
and 60 ms late (200 Hz) were `unexplained`, x1 8 ms late on a 17 s record was named `input_gain`:
the `sensor_delay` candidate had one delay for both outputs. It now has a second form, a delay of
each output's own (mean and difference), taken only when it passes against the common delay the
test an added effect passes. The truth here is scipy's lsim of smooth inputs on a grid 16 times
finer than the samples, each output read at its own lag, not this package's simulator.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from test_input_hold import NORMAL, smooth_inputs

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import diagnose
from tire_start_ros.analysis.report.verdict import verdict
from tire_start_ros.model.state_space import state_matrices

FINE = 16


def delayed_record(seed: int, duration: float, rate: float, delays_s: tuple[float, float]) -> Dataset:
    """Smooth inputs sampled at ``rate``; x1 and x2 of the nominal car read ``delays_s`` late
    (whole steps of the fine grid), 1 % white noise."""
    rng = np.random.default_rng(seed)
    force, road = smooth_inputs(rng, duration, True)
    m = int(duration * rate)
    tf = np.arange((m - 1) * FINE + 1) / (rate * FINE)
    A, B, C = state_matrices(NORMAL)
    u = np.column_stack([force(tf), road(tf), np.zeros_like(tf)])
    fine = signal.lsim((A, B, C, np.zeros((2, 3))), u, tf, interp=True)[1]
    y = np.empty((m, 2))
    for j, tau in enumerate(delays_s):
        idx = np.arange(m) * FINE - int(round(tau * rate * FINE))
        y[:, j] = np.where(idx >= 0, fine[np.clip(idx, 0, None), j], 0.0)
    y += rng.standard_normal(y.shape) * 0.01 * np.sqrt(np.mean(y**2, axis=0))
    t = np.arange(m) / rate
    return Dataset(t, force(t), road(t), np.zeros(m), y[:, 0], y[:, 1])


@pytest.mark.parametrize("rate, delays_ms, seconds", [
    (250.0, (8.0, 0.0), (17.0, 10.0)),  # the outside record that was named input_gain
    (500.0, (0.0, 25.0), (15.0, 10.0)),  # the one that was unexplained
], ids=["x1_8ms_late", "x2_25ms_late"])
def test_one_sensor_late_is_a_delay_of_that_output(rate, delays_ms, seconds):
    delays = (delays_ms[0] / 1e3, delays_ms[1] / 1e3)
    fit_data, validation = (delayed_record(seed, s, rate, delays)
                            for seed, s in ((21, seconds[0]), (22, seconds[1])))
    d = diagnose(fit_data, NORMAL, validation)
    assert d.cause == "sensor_delay" and d.causes == ["sensor_delay"], (d.cause, d.causes, d.notes)
    kept = d.detail.causes[0]
    assert kept.describe["x1_delay_ms"] == pytest.approx(delays_ms[0], abs=0.3), kept.describe
    assert kept.describe["x2_delay_ms"] == pytest.approx(delays_ms[1], abs=0.3), kept.describe
    assert kept.departure_z > 2.0
    # each output said on its own, the one on time as such (an outside check: "delay = 0.0015 s",
    # the mean, came first, and "x2 -0.01 ms late")
    words = verdict(d)
    late = f"x1 {delays_ms[0]:g}" if delays_ms[0] else f"x2 {delays_ms[1]:g}"
    assert "on time" in words and "ms late" in words and late[:4] in words, words
    assert words.index("ms late") < words.index("as fitted: delay = "), words
    late = 0 if delays_ms[0] else 1
    output = ("x1", "x2")[late]
    assert d.extended.fit_percent[output] > d.baseline.fit_percent[output] + 5.0, (d.extended, d.baseline)


def test_a_common_delay_keeps_one_delay():
    """Both sensors 15 ms late: the common delay, no difference fitted (the second form did not
    pass against it)."""
    fit_data, validation = (delayed_record(seed, s, 500.0, (0.015, 0.015))
                            for seed, s in ((23, 15.0), (24, 10.0)))
    d = diagnose(fit_data, NORMAL, validation)
    assert d.causes == ["sensor_delay"], (d.causes, d.notes)
    kept = d.detail.causes[0]
    assert set(kept.params) == {"delay"}
    # held, smooth inputs sampled at points lag half a sample (1 ms) less: 14.0 ms here, said in a note
    assert kept.params["delay"] == pytest.approx(0.015, abs=1.3e-3)


def test_lag_words_say_late_early_and_on_time():
    from tire_start_ros.analysis.report.verdict import _lag_words

    assert _lag_words("x1", 3.01) == "x1 3.01 ms late"
    assert _lag_words("x2", -11.03) == "x2 11.03 ms early (the inputs lag it)"
    assert _lag_words("x2", -0.06, 0.042) == "x2 on time"  # within 2σ of none
    assert _lag_words("x2", -0.06) == "x2 0.06 ms early (the inputs lag it)"


def test_one_sensor_late_beside_another_cause_keeps_its_own_delay():
    """x1 10 ms late beside an asymmetric damper (found from outside, session 26: one common delay
    of 8.77 ms, the per-output form chosen alone against the recalibration and not tried again once
    the damper was kept). The damper is the generator's; x1 is then moved two whole samples later,
    a delay that needs no delay model to make."""
    from tire_start_ros.testing import synth

    syn = synth.generate("damper_asymmetry", 1.0, seed=5, duration=20.0, rate=200.0, params=NORMAL)
    data = syn.data
    data.x1 = np.concatenate([np.zeros(2), data.x1[:-2]])
    d = diagnose(data, NORMAL)
    assert sorted(d.causes) == ["damper_asymmetry", "sensor_delay"], (d.causes, d.notes)
    by_id = {k.effect: k for k in d.detail.causes}
    delay = by_id["sensor_delay"].describe
    assert delay["x1_delay_ms"] == pytest.approx(10.0, abs=0.3), delay
    assert delay["x2_delay_ms"] == pytest.approx(0.0, abs=0.3), delay
    ratio = by_id["damper_asymmetry"].params["rebound_compression_ratio"]
    assert ratio == pytest.approx(syn.truth["ratio"], rel=0.01)
    assert any("per-output form" in n for n in d.notes), d.notes
