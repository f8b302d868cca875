"""A wheel force logged with another gain beside a correct actuator force (found from outside).

An outside simulator's record with the wheel force logged at 0.85× the truth, the actuator force
right, was named ``sensor_delay`` of −0.25 ms (with a road) and −0.27 ms (without): the
``input_gain`` candidate fitted the criterion better by 77 and 680 and found gains whose ratio was
the truth's (1.10 and 0.936: 1.176), but each gain alone stood under 1σ from 1, because both
forces' gains trade with the six constants' common scale, so it was not "determined". Its size is
now also measured by that ratio (``InputGainEffect.departure_z``). The truth here is scipy's lsim
of smooth inputs sampled at points, not this package's simulator.
"""

from __future__ import annotations

import pytest
from test_input_hold import NORMAL, smooth_record

from tire_start_ros.analysis.diagnosis import diagnose


@pytest.mark.parametrize("road", [True, False], ids=["with_road", "no_road"])
def test_a_wheel_force_gain_beside_a_correct_actuator_is_an_input_gain_not_a_delay(road):
    gain = 1.2  # the wheel force acting is 1.2x the one logged
    fit_data, validation = (smooth_record(seed, seconds, NORMAL, rate=250.0, force_gain=gain, road=road,
                                          actuator=True) for seed, seconds in ((11, 15.0), (12, 10.0)))
    d = diagnose(fit_data, NORMAL, validation)
    assert d.cause == "input_gain" and "sensor_delay" not in d.causes, (d.cause, d.causes, d.notes)
    kept = d.detail.causes[0]
    ratio = kept.describe["force_to_actuator_gain_ratio"]
    assert ratio == pytest.approx(gain, rel=0.02), kept.describe
    assert kept.departure_z > 2.0, kept


def test_a_force_gain_beside_a_named_cause_is_said_to_be_one_scale_of_the_car():
    """Found from outside (session 27): a logged force 0.8 x true beside an x1 delay was the delay,
    with five constants -18..-20 % "a parameter mismatch as well" and no word that this is what a
    force gain of 1.25 does (the note a `parameter_mismatch` answer gets)."""
    from tire_start_ros.testing import synth

    syn = synth.generate(effects=[("input_gain", 1.0, {"input": "wheel_force", "gain": 1.25}),
                                  ("sensor_delay", 1.0, {"delay": 0.01})],
                         seed=3, duration=20.0, rate=200.0, params=NORMAL)
    d = diagnose(syn.data, NORMAL)
    assert d.causes and d.causes[0] == "sensor_delay", (d.causes, d.notes)
    scale = [n for n in d.notes if "one scale of the car" in n]
    assert len(scale) == 1, d.notes
    assert "a gain of 1.25" in scale[0] and "on force" in scale[0], scale


def test_one_constant_moved_beside_a_cause_is_no_scale_of_the_car():
    from tire_start_ros.analysis.diagnosis import choose

    heavier = {"body_mass": (20.0, 0.8)}  # a body 20 % heavier beside a delay: the note stays silent
    assert choose.beside_scale_note(heavier, ["force"]) is None
    uneven = {"wheel_mass": (-20.0, 0.4), "body_mass": (-20.0, 0.7), "tire_stiffness": (-5.0, 0.4),
              "suspension_stiffness": (-20.0, 0.7)}
    assert choose.beside_scale_note(uneven, ["force"]) is None
    even = {n: (-20.0, 0.5) for n in ("wheel_mass", "body_mass", "tire_stiffness", "suspension_stiffness")}
    assert "a gain of 1.250 on force" in choose.beside_scale_note(even, ["force"])
    assert choose.beside_scale_note(even, []) is None  # no force input: a road alone cannot show a scale
