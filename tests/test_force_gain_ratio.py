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
