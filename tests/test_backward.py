"""The kept effects checked again in the final joint model (forward selection's backward step).

Found from outside: a lift-off with a 4 ms sensor delay was headlined ``progressive_stiffness``,
the best single candidate, although in the final model with the lift-off and the delay its size
was 1.9 σ from none (below the tool's own rule for naming an effect) and the lift-off was worth a
criterion of 3302 there. Here a progressive tire, fitted first and the true delay on top of it, on
data with the delay alone: the backward step drops it and keeps the delay.
"""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.analysis.diagnosis import choose, fit, prepare, score, select
from tire_start_ros.analysis.effects import Combination
from tire_start_ros.analysis.effects.registry import get_effect
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")


@pytest.fixture(scope="module")
def setting():
    data = synth.generate("sensor_delay", 1.0, seed=7, duration=30.0, rate=200.0, params=NORMAL).data
    prep = prepare.prepare(data, NORMAL, None, lambda d, outputs: 0.0)
    prob = fit.Problem(NORMAL, prep.fit, prep.outputs, prep.windows)
    nom, recal = fit.recalibrate(prob)
    val = score.Validation(prob, prep)
    val.set_effective_samples(val.simulate(recal)[1])
    delay_eff, prog_eff = get_effect("sensor_delay"), get_effect("progressive_stiffness")
    delay = fit.fit_candidate(prob, delay_eff, recal, nom)
    prog = fit.fit_candidate(prob, prog_eff, recal, nom)
    both = fit.fit_addition(prob, prog, delay, delay_eff)  # the progressive tire first, the delay on top
    return prob, val, both


def test_an_effect_the_joint_model_does_not_determine_is_dropped_and_the_others_kept(setting):
    prob, val, both = setting
    assert isinstance(both.effect, Combination)
    parts = {k.effect: k for k in select._parts(prob, both)}
    assert not choose.determined(parts["progressive_stiffness"].departure_z), parts  # the case itself
    assert choose.determined(parts["sensor_delay"].departure_z)
    y, e = val.simulate(both)
    notes: list[str] = []
    crit = val.criterion(e, both.k, both.x)
    model, y_final = select._backward(prob, val, both, y, crit, val.power(e), notes)
    assert model.effect.id == "sensor_delay" and model.k == both.k - 2
    (kept,) = select._parts(prob, model)
    assert choose.determined(kept.departure_z) and np.isfinite(kept.uncertainty["delay"])
    assert kept.params["delay"] == pytest.approx(parts["sensor_delay"].params["delay"], rel=0.05)
    assert any(n.startswith("progressive_stiffness dropped from the causes: in the joint model with "
                            "sensor_delay its size is") for n in notes), notes
    # the model without it is no worse than the joint model by the criterion's own test
    e_final = val.residuals(y_final)
    assert val.criterion(e_final, model.k, model.x) < val.criterion(e, both.k, both.x) + choose.SIGNIFICANCE


def test_a_single_kept_effect_is_left_as_it_is(setting):
    prob, val, both = setting
    only_delay = select._without(prob, both, 0)  # the delay alone, with the joint model's numbers
    assert only_delay.effect.id == "sensor_delay" and only_delay.cov is not None
    y, e = val.simulate(only_delay)
    notes: list[str] = []
    model, _ = select._backward(prob, val, only_delay, y, val.criterion(e, only_delay.k, only_delay.x),
                                val.power(e), notes)
    assert model is only_delay and notes == []  # one effect: nothing to check against
