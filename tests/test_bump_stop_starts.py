"""A stop passed often: the grid of starts reaches its clearance (session 23).

The fit error of a stop passed often is sharp in its clearance and stiffness (every pass moves the
whole trajectory after it), so the local fit only reaches the truth from a start near it: the
generator's stop at the travel the linear car exceeds 20 % of the time each way (0.7 RMS travels of
the recalibrated model), 10 x c2, was fitted from starts of 1 travel and more at a ratio of 3.5
(validation x2 85 % against the truth's 98.9 %). Measured on four such records (60 s at 200 Hz,
seeds 3 and 4; 90 s at 500 Hz, seed 3; 60 s at 500 Hz, seed 5): found 0 of 4 with session 22's
starts (x2 67-85 %), 3 of 4 with the close starts added (within 0.1 mm and 0.3 % of the ratio;
seed 3 at 200 Hz still in a local minimum, x2 67 % against 99.0 %). This test is seed 4 at 200 Hz.
"""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.analysis.diagnosis import fit, prepare, run
from tire_start_ros.analysis.effects import get_effect
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")


def test_a_stop_passed_often_is_fitted_at_its_clearance_and_stiffness():
    syn = synth.generate("bump_stop", 1.0, 4, 60.0, 200.0, NORMAL,
                         effect_params={"exceed_fraction": 0.2, "stiffness_factor": 10.0, "rebound": True})
    prep = prepare.prepare(syn.data, NORMAL, None, lambda d, outs: fit.quick_mode_hz(NORMAL, d, outs))
    front = run._front(prep, NORMAL, run._silent)
    prob, eff = front.prob, get_effect("bump_stop")
    m = front.fit_candidate(eff)
    first = prob.first_effect_index
    compression, extension, ratio = prob.effect_theta(eff, prob.fit, m.x[first:])
    clearance = syn.truth["clearance"]
    assert compression == pytest.approx(clearance, rel=0.03)
    assert extension == pytest.approx(clearance, rel=0.03)
    assert ratio == pytest.approx(10.0, rel=0.05)
    theta = prob.effect_internal(eff, prob.fit, np.array([clearance, clearance, 10.0]))
    truth = fit.Model(eff.id, eff, np.concatenate([front.nominal_offsets.x[:first], theta]), m.k, m.ctx)
    fitted, true = (front.val.fit_percent(front.val.simulate(x)[0]) for x in (m, truth))
    assert all(fitted[o] > true[o] - 1.0 for o in true), (fitted, true)


def test_a_stop_the_offsets_absorbed_is_fitted_from_the_seed_model():
    """Found by session 24's full sweep: three of 60 generator stops (seeds 1593, 1814, 1933) were
    `none` or `unexplained`. The nominal-with-offsets start carried an x2 offset that had taken the
    stop's lift of the body's mean travel (0.14 of x2's scale), and from there the joint fit ended
    with the wheel mass and the tire stiffness 17 % low, at 8x the truth's cost (13.4 against 1.73),
    fitting x1 worse than the linear recalibration: the criterion then refused a stop that removed
    98 % of the residual power. From the seed model itself (nominal, no offsets) it reaches the
    truth. This is seed 1593, as the sweep draws it."""
    from tire_start_ros.analysis.diagnosis import diagnose
    from tire_start_ros.analysis.stats import fit_percent

    syn = synth.generate("bump_stop", 1.0, 1593, 60.0, 200.0, NORMAL)
    d = diagnose(syn.data, NORMAL)
    assert d.causes == ["bump_stop"], (d.cause, d.causes)
    assert d.detail.params["compression_clearance"] == pytest.approx(syn.truth["clearance"], rel=0.03)
    eff, data = get_effect("bump_stop"), syn.data
    theta = np.array([syn.truth["clearance"], eff.parameters(data)[1].upper, 5.0])  # 110 kN/m = 5 x c2
    y = eff.simulate(NORMAL, data, theta, eff.prepare(data, NORMAL))
    v0 = len(d.predictions.t)  # the validation part is the record's last samples
    true = {o: fit_percent(getattr(data, o)[-v0:], y[-v0:, j]) for j, o in enumerate(("x1", "x2"))}
    assert all(d.extended.fit_percent[o] > true[o] - 1.0 for o in true), (d.extended.fit_percent, true)
