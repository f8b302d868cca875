"""Causes must explain the structure they are named for (issue 13, choose.EXPLAINED_SHARE).

Found by the sweep: a third mass at 3 Hz (an effect outside the library) was named ``sensor_gain``
in 4 of 10 records, an x2 gain of 0.9965 with z = 18 that lowered the criterion by 11 and removed
9 % of the input-related residual. The input-related power of a residual (a least-squares FIR of
the inputs over all lags, less chance) says how much of the structure a cause removed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.diagnosis import choose, diagnose
from tire_start_ros.analysis.diagnosis.result import MovedConstant, Recalibration
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")


def test_input_related_power_measures_the_fir_part_and_not_chance():
    rng = np.random.default_rng(3)
    n = 4000
    u = rng.standard_normal(n)
    fir = np.convolve(u, [0.0, 0.5, 0.3, -0.2], mode="full")[:n]  # input-related, lags 1-3
    noise = 0.4 * rng.standard_normal(n)
    p_fir = float(np.mean(fir**2))
    measured = stats.input_related_power(fir + noise, [u], maxlag=10)
    assert measured == pytest.approx(p_fir, rel=0.05)
    # white noise: what chance explains is taken off, so nearly nothing is left
    assert stats.input_related_power(noise, [u], maxlag=10) < 0.01 * float(np.mean(noise**2))
    # an input delayed beyond maxlag explains nothing: the lags are bounded
    late = np.concatenate([np.zeros(30), u[:-30]])
    assert stats.input_related_power(late, [u], maxlag=10) < 0.02 * float(np.mean(late**2))


def test_input_related_power_on_a_short_record_and_a_broken_residual():
    """A short validation part shrinks the window instead of switching the measure off (it gave 0,
    "nothing to remove", for N ≤ 162 with two inputs); a residual that is not finite gives NaN, and
    so does the share built from it: the rule is then not applied, and a note says so."""
    rng = np.random.default_rng(5)
    n = 150
    u, road = rng.standard_normal(n), rng.standard_normal(n)
    fir = np.convolve(u, [0.0, 0.8, 0.4], mode="full")[:n]
    measured = stats.input_related_power(fir + 0.2 * rng.standard_normal(n), [u, road], maxlag=40)
    assert measured == pytest.approx(float(np.mean(fir**2)), rel=0.3)
    broken = fir.copy()
    broken[7] = np.nan
    assert math.isnan(stats.input_related_power(broken, [u, road], maxlag=40))
    assert math.isnan(choose.explained_share(float("nan"), 0.1))
    assert math.isnan(choose.explained_share(0.3, float("nan")))


def test_explained_share():
    assert choose.explained_share(2.0, 0.2) == pytest.approx(0.9)
    assert choose.explained_share(0.0, 0.1) == 1.0  # nothing to remove
    assert choose.explained_share(1.0, 1.5) == pytest.approx(-0.5)  # the causes added structure
    assert choose.explains(0.5) and not choose.explains(0.1) and not choose.explains(-0.5)


@pytest.fixture(scope="module")
def third_mass() -> synth.Synthetic:
    """The sweep's record (seed 31017): a third mass of 10 % of the body at 3 Hz."""
    return synth.generate(effects=[("third_mass", 1.0, {"frequency_hz": 3.0})], seed=31017,
                          duration=60.0, rate=200.0, params=NORMAL)


def test_a_candidate_that_trims_an_unknown_mode_is_not_named(third_mass):
    d = diagnose(third_mass.data, NORMAL)
    assert d.cause == "unexplained", d.cause
    assert d.causes == []
    detail = d.detail.to_json()
    # the candidate that passed the criterion is the evidence, with the small share it removed
    assert detail["trimmed_by"] == ["sensor_gain"]
    assert 0.0 <= detail["explained_share"] < choose.EXPLAINED_SHARE
    assert "trim" in detail["reason"]
    assert "the best candidate (sensor_gain) passes the test but removes only" in detail["reason"]
    # the same keys as the other unexplained detail, so a reader of the JSON finds them in both
    assert detail["moved"] == choose.moved_constants(d.recalibrated)
    assert isinstance(detail["fit_below_noise_floor"], dict)
    sg = next(c for c in d.candidates if c.effect == "sensor_gain")
    assert sg.significant and sg.determined  # it passed the test alone: only the share refused it
    # (that pairs that are there still explain their structure: test_diagnose_verdicts' pair tests)



def _recal(changes: dict[str, tuple[float, float]]) -> Recalibration:
    moved = {n: MovedConstant(nominal=1.0, fitted=1.0 + c / 100.0, change_percent=c, uncertainty_percent=u,
                              z=math.log1p(c / 100.0) / (u / 100.0)) for n, (c, u) in changes.items()}
    return Recalibration(params=NORMAL, fit_percent={}, moved=moved, offsets={}, criterion=0.0,
                         delta_criterion_vs_nominal=-100.0, residual_power_ratio_vs_nominal=0.8, at_bound=[])


def test_a_rescaled_car_is_said_to_be_a_force_gain_too():
    """The sweep's wheel-force gain of 0.8: five constants +23.7..24.5 % (±0.5 %), the tire damping
    undetermined; scaling the car that way is exactly a force gain of 1/f (the road's response
    depends on the constants' ratios only)."""
    scaled = _recal({"wheel_mass": (24.5, 0.43), "body_mass": (23.7, 0.51), "tire_stiffness": (24.4, 0.43),
                     "suspension_stiffness": (23.7, 0.51), "tire_damping": (181.5, 27.3),
                     "suspension_damping": (23.7, 0.52)})
    note = choose.common_scale_note(scaled, ["force"])
    assert note is not None and "0.80" in note and "force" in note and "tire_damping" not in note
    assert note.endswith("read parameter_mismatch here as either"), note
    beside = choose.common_scale_note(scaled, ["force"], choose.UNEXPLAINED)  # helped, structure left
    assert beside.endswith("the recalibration, not enough alone here, may be either"), beside
    assert choose.common_scale_note(scaled, []) is None  # no force measured: no force gain to mimic
    # a force-only gain of 0.7 at 500 Hz (session 23): a scale left a little uneven is one still
    uneven = _recal({"wheel_mass": (43.7, 0.07), "body_mass": (41.1, 0.72), "tire_stiffness": (42.9, 0.01),
                     "suspension_stiffness": (41.1, 0.72), "tire_damping": (350.0, 46.0),
                     "suspension_damping": (41.0, 0.73)})
    assert "a gain of 0.7" in (choose.common_scale_note(uneven, ["force"]) or "")
    half = _recal({"wheel_mass": (43.7, 0.07), "body_mass": (20.0, 0.72), "tire_stiffness": (42.9, 0.01),
                   "suspension_stiffness": (41.1, 0.72), "tire_damping": (350.0, 46.0),
                   "suspension_damping": (41.0, 0.73)})
    assert choose.common_scale_note(half, ["force"]) is None  # the body off the common factor
    # one constant off (a heavier body only) is a parameter mismatch and nothing else
    one = _recal({"wheel_mass": (0.1, 0.4), "body_mass": (30.0, 0.5), "tire_stiffness": (0.2, 0.4),
                  "suspension_stiffness": (-0.1, 0.5), "tire_damping": (5.0, 30.0),
                  "suspension_damping": (0.3, 0.5)})
    assert choose.common_scale_note(one, ["force"]) is None
