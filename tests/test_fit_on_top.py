"""The fits on top of a kept model (forward selection, issue 13).

Speed-dependent tire damping under a bump stop was missed in 10 of 10 sweep records: on top of the
stop its fit stayed at no effect. Three causes, each checked here on a short record: a joint fit
on top could end *worse* than the kept model (no start at the kept model itself), the prior was
weighed against the recalibration's residual (inflated by the missing stop) instead of the kept
model's, and the tire damping stayed near nominal, where the speed shape has no gradient (the
level scan of ``Effect.level_constant``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tire_start_ros.analysis.diagnosis import diagnose, fit
from tire_start_ros.analysis.effects.registry import get_effect
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")
SEED = 12


@pytest.fixture(scope="module")
def pair() -> synth.Synthetic:
    return synth.generate(effects=[("speed_damping", 1.0), ("bump_stop", 1.0)], seed=SEED,
                          duration=40.0, rate=100.0, params=NORMAL)


@pytest.fixture(scope="module")
def kept(pair: synth.Synthetic) -> tuple[fit.Problem, fit.Model, fit.Model]:
    """(problem, recalibration, the bump stop fitted alone) on the pair's record."""
    prob = fit.Problem(NORMAL, pair.data, ["x1", "x2"])
    nom, recal = fit.recalibrate(prob)
    stop = fit.fit_candidate(prob, get_effect("bump_stop"), recal, nom)
    return prob, recal, stop


def test_a_fit_on_top_never_ends_worse_than_the_kept_model(kept):
    """Every effect on top of the stop: the joint fit's cost (at the prior's weight it was fitted
    with, the kept model's) is at most the kept model's; the prior's weight is restored after."""
    prob, recal, stop = kept
    before = prob.prior_weight
    weight = fit.prior_weight(prob, stop)
    assert 0.0 < weight < before  # the stop leaves less than the recalibration: a lighter prior
    for eff_id in ("damper_asymmetry", "sensor_delay", "damper_friction", "speed_damping"):
        eff = get_effect(eff_id)
        single = fit.fit_candidate(prob, eff, recal)
        on_top = fit.fit_addition(prob, stop, single, eff)
        assert prob.prior_weight == before
        prob.prior_weight = weight
        try:
            assert prob.cost(on_top) <= prob.cost(stop) * (1.0 + 1e-9), eff_id
        finally:
            prob.prior_weight = before


def test_the_level_scan_finds_the_tire_damping_the_speed_shape_needs(pair, kept):
    """From the stop's tire damping (near nominal 10 N·s/m) the scan over the whole bound moves it to
    the level the truth's speed-dependent damping has (≈ 500 N·s/m at 15 m/s; a factor √10 grid).
    With the recalibration's heavier prior it stays at nominal: why the weight matters too."""
    prob, recal, stop = kept
    assert prob.params(stop.x).tire_damping < 50.0
    eff = get_effect("speed_damping")
    single = fit.fit_candidate(prob, eff, recal)
    combo = fit.fit_addition(prob, stop, single, eff)  # a model of the right shape to scan with
    base = np.concatenate([stop.x, [1.0]])
    before = prob.prior_weight
    prob.prior_weight = fit.prior_weight(prob, stop)  # as fit_addition weighs it
    try:
        x = fit.level_scan(prob, combo, "tire_damping", [base])
    finally:
        prob.prior_weight = before
    level = prob.params(x).tire_damping
    assert 100.0 < level < 3000.0, level
    k1 = pair.truth["effects"][0]["tire_damping_at_15_mps"]
    assert abs(math.log(level / k1)) < math.log(10.0)
    assert prob.params(fit.level_scan(prob, combo, "tire_damping", [base])).tire_damping < 50.0


def test_refine_does_not_raise_the_cost_and_keeps_the_weight(kept):
    prob, _, stop = kept
    before = prob.prior_weight
    prob.prior_weight = fit.prior_weight(prob, stop)
    cost = prob.cost(stop)
    prob.prior_weight = before
    refined = fit.refine(prob, stop)
    assert prob.prior_weight == before
    prob.prior_weight = fit.prior_weight(prob, stop)
    try:
        assert prob.cost(refined) <= cost * (1.0 + 1e-9)
    finally:
        prob.prior_weight = before


def test_speed_damping_under_a_bump_stop_is_named_beside_it(pair):
    """Blind, end to end: both causes; alone the speed dependence is not significant (masked), so it
    is found only on top (the level scan lets it be tried there)."""
    d = diagnose(pair.data, NORMAL)
    alone = {c.effect: c for c in d.candidates}
    assert not alone["speed_damping"].significant
    assert d.causes == ["bump_stop", "speed_damping"], (d.causes, d.cause)
    assert get_effect("speed_damping").level_constant == "tire_damping"
