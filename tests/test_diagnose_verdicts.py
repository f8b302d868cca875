"""Honest verdicts (issue 13): the colour-aware correlation test, the plausibility prior, the choice
between ``none``, ``parameter_mismatch``, ``unexplained`` and named effects, and what is left.

The end-to-end cases build their out-of-library data by hand from the generator's clean record
(coloured sensor noise added; the road height dropped from the data), so they do not depend on the
generator knowing those cases.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.diagnosis import choose, diagnose, fit, transients
from tire_start_ros.analysis.diagnosis import result as R
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES
from tire_start_ros.testing import synth
from tire_start_ros.testing.truth import truth_simulate

NORMAL = load_model_params("normal")
# The end-to-end records: 20 s at 100 Hz name the same causes as 40 s at 200 Hz at a quarter of the cost.
DURATION, RATE = 20.0, 100.0


def _lowpassed(rng: np.random.Generator, n: int) -> np.ndarray:
    return signal.lfilter(*signal.butter(2, 0.05), rng.standard_normal(n))


def _ar1(rng: np.random.Generator, n: int, pole: float = 0.95) -> np.ndarray:
    return signal.lfilter([1.0], [1.0, -pole], rng.standard_normal(n))


# --- the correlation test ------------------------------------------------------------------------
def test_colour_aware_bound_holds_its_level_where_the_white_bound_fails():
    """Coloured noise against a low-passed input: the white 99 % bound 'finds' structure almost
    always, the colour-aware family-wise bound at most rarely."""
    rng = np.random.default_rng(0)
    n, ml = 4000, 40
    tests = (2 * ml + 1) * 2
    coloured = white = 0
    for _ in range(100):
        u, e = _lowpassed(rng, n), _ar1(rng, n)
        r = float(np.max(np.abs(stats.ccf(u, e, ml))))
        coloured += r > stats.ccf_bound(u, e, tests)
        white += r > stats.correlation_bound(n)
    assert coloured <= 3
    assert white >= 50


def test_colour_aware_bound_still_sees_an_input_in_the_residual():
    rng = np.random.default_rng(1)
    n, ml = 4000, 40
    u = _lowpassed(rng, n)
    e = 0.3 * np.roll(u, 5) / np.std(u) + _ar1(rng, n) / 3.0
    r = float(np.max(np.abs(stats.ccf(u, e, ml))))
    assert r > 1.5 * stats.ccf_bound(u, e, (2 * ml + 1) * 2)


def test_white_series_bound_is_the_bonferroni_normal_quantile():
    rng = np.random.default_rng(2)
    n = 20000
    b = stats.ccf_bound(rng.standard_normal(n), rng.standard_normal(n), tests=100, alpha=0.01)
    from scipy.stats import norm

    assert b == pytest.approx(norm.isf(0.01 / 200) / math.sqrt(n), rel=0.1)


# --- the choice, on hand-made numbers --------------------------------------------------------------
def _structure(excess: float) -> R.Structure:
    return R.Structure({"x1": 0.5}, {"x1": {"force": 0.1 * excess}}, {"x1": {"force": 0.1}})


def _recal(delta: float, ratio: float, fit_pct: float = 99.0) -> R.Recalibration:
    moved = {n: R.MovedConstant(1.0, 1.0, 0.0, 1.0, 0.0) for n in MODEL_PARAMETER_NAMES}
    moved["body_mass"] = R.MovedConstant(400.0, 480.0, 20.0, 1.0, 18.0)
    return R.Recalibration(NORMAL, {"x1": fit_pct}, moved, {"x1": 0.0}, -1000.0, delta, ratio)


def _candidate(effect: str, delta: float, z: float) -> R.Candidate:
    c = R.Candidate(effect, "", {"p": 1.0}, {"p": ""}, {"p": 1.0 / max(z, 1e-9)}, NORMAL, -1000.0 + delta,
                    delta, 0.5, {"x1": 99.0}, 0.1, R.Signature.failed(effect, "test"), departure_z=z)
    return c


@pytest.mark.parametrize(
    ("recal_delta", "baseline_excess", "recal_excess", "baseline_fit", "recal_fit", "want"),
    [
        (0.0, 0.5, 0.5, 99.0, 99.0, "none"),  # nothing helps, nothing left
        (-500.0, 3.0, 0.5, 90.0, 99.0, "parameter_mismatch"),  # the refit removes the structure
        (-500.0, 3.0, 2.0, 90.0, 95.0, "unexplained"),  # the refit helps but structure is left
        (0.0, 3.0, 3.0, 90.0, 90.0, "unexplained"),  # nothing helps, structure left
        (0.0, 0.5, 0.5, 10.0, 10.0, "unexplained"),  # no input correlation, but far too large for noise
    ],
)
def test_verdict_without_a_kept_effect(recal_delta, baseline_excess, recal_excess, baseline_fit, recal_fit,
                                       want):
    cands = [_candidate("sensor_delay", 5.0, 0.3)]
    choose.rank(cands)
    cause, detail = choose.choose(cands, [], _recal(recal_delta, 0.5 if recal_delta else 1.0, recal_fit),
                                  _structure(baseline_excess), _structure(recal_excess), {"x1": baseline_fit})
    assert cause == want
    if want == "unexplained":
        assert isinstance(detail, R.UnexplainedCause) and detail.reason
        assert ("too large to be noise" in detail.reason) == (baseline_fit < choose.NOISE_FIT_FLOOR)


def test_unexplained_says_when_a_recalibration_too_small_for_the_test_clears_the_structure():
    """Found from outside (session 28): the seed model's residual beyond its bound, a recalibration
    that removes it but passes no test, and the verdict `unexplained` beside "no structure left" for
    the final model, with nothing to say why. The reason now says it; where the recalibration does
    not clear the structure, it does not."""
    cands = [_candidate("sensor_delay", 5.0, 0.3)]
    choose.rank(cands)
    small = _recal(-4.0, 0.99)
    cause, detail = choose.choose(cands, [], small, _structure(1.9), _structure(0.6), {"x1": 99.0})
    assert cause == "unexplained"
    assert "a recalibration too small to pass that test (criterion -4.0, residual power × 0.990) leaves no " \
           "such structure" in detail.reason, detail.reason
    cause, detail = choose.choose(cands, [], small, _structure(1.9), _structure(1.5), {"x1": 99.0})
    assert cause == "unexplained" and "too small to pass" not in detail.reason, detail.reason


def test_an_effect_whose_size_is_not_determined_is_never_eligible():
    """Significant by the criterion, but its parameter is within 2 σ of neutral (the issue's
    ``tire_warmup`` scale of 8.0 ± 1238): ranked behind, not significant-and-determined."""
    vague = _candidate("tire_warmup", -300.0, 8.0 / 1238.0)
    clear = _candidate("sensor_delay", -50.0, 40.0)
    cands = [vague, clear]
    choose.rank(cands)
    assert vague.significant and not vague.determined
    assert cands[0] is clear


def test_remaining_says_structure_is_left_against_the_reference():
    ref = R.Reference({"x1": 92.0}, "state-space, order 4", 4, 0.1)
    left = choose.remaining(_structure(0.5), {"x1": 85.0}, ref)
    assert left.verdict.startswith("structure remains") and left.below_reference["x1"] == pytest.approx(7.0)
    clean = choose.remaining(_structure(0.5), {"x1": 91.5}, ref)
    assert clean.verdict.startswith("no structure left")
    # a clean residual from constants at their bound: not "no structure left"
    pushed = choose.remaining(_structure(0.5), {"x1": 91.5}, ref, ["tire_damping"])
    assert pushed.verdict == ("structure remains: it needs tire damping at the bound of the refit range "
                              "(0.01..100 × nominal)"), pushed.verdict


# --- the prior -------------------------------------------------------------------------------------
def test_prior_penalty_is_zero_at_nominal_and_weighted_by_the_recalibration():
    syn = synth.generate("none", 0.0, 4, 20.0, 100.0, NORMAL)
    prob = fit.Problem(NORMAL, syn.data, ["x1", "x2"])
    assert prob.prior_penalty(np.zeros(8)) == 0.0
    assert prob.prior_penalty(np.r_[math.log(1.5), np.zeros(7)]) == pytest.approx(1.0)
    _, recal = fit.recalibrate(prob)
    assert prob.prior_weight > 0.0
    # the prior's rows are part of the residual the least squares sees
    assert len(prob.residual(recal, recal.x)) == 2 * syn.data.n + 6


def test_an_effect_parameter_at_the_end_of_its_range_is_flagged_but_not_at_its_null():
    """A cubic tire spring beyond the library's b3 <= 0.5 (an outside tester's 1.12) stops at the
    limit: flagged, the value is a bound. At the null (0) or inside the range: not flagged."""
    from tire_start_ros.analysis.effects.nonlinear import ProgressiveStiffnessEffect

    syn = synth.generate("none", 0.0, 4, 5.0, 100.0, NORMAL)
    prob = fit.Problem(NORMAL, syn.data, ["x1", "x2"])
    eff = ProgressiveStiffnessEffect()
    first = prob.first_effect_index

    def model(quadratic: float, cubic: float) -> fit.Model:
        return fit.Model(eff.id, eff, np.r_[np.zeros(first), quadratic, cubic], first + 2)

    assert fit.effect_at_bound(prob, model(0.2, 0.5)) == ["cubic"]
    assert fit.effect_at_bound(prob, model(1.0, -0.5)) == ["quadratic", "cubic"]
    assert fit.effect_at_bound(prob, model(0.2, 0.3)) == []
    assert fit.effect_at_bound(prob, model(0.0, 0.0)) == []  # the null: no effect, not a bound
    m = model(0.2, 0.47)
    m.cov = np.diag(np.r_[np.zeros(first), 1e-4, 0.04**2])  # 1σ 0.04: 0.47 is within 1σ of 0.5
    assert fit.effect_at_bound(prob, m) == ["cubic"]


# --- end to end, out of the library ----------------------------------------------------------------
@pytest.fixture(scope="module")
def clean_record():
    return synth.generate("none", 0.0, 5, DURATION, RATE, NORMAL).data


def test_coloured_sensor_noise_alone_is_none(clean_record):
    """Ljung–Box rejects whiteness (p = 0), but the residual does not correlate with the inputs."""
    rng = np.random.default_rng(7)
    d = clean_record

    def noisy(x):
        e = _ar1(rng, len(x), 0.97)
        return x + 0.05 * np.std(x) * e / np.std(e)

    diag = diagnose(replace(d, x1=noisy(d.x1), x2=noisy(d.x2)), NORMAL)
    assert min(diag.baseline.whiteness_p.values()) < 1e-6
    assert diag.cause == "none", diag.detail.to_json()
    assert diag.causes == []
    assert not diag.remaining.structure.left


def test_an_unmeasured_road_is_unexplained_not_none(clean_record):
    """The car rolls over a road the data do not hold: the residual is as large as the signal."""
    d = clean_record
    diag = diagnose(replace(d, road_height=np.zeros(d.n)), NORMAL)
    assert diag.cause == "unexplained", (diag.cause, diag.detail.to_json())
    assert "too large to be noise" in diag.detail.reason
    assert diag.remaining.verdict.startswith("structure remains")
    doc = diag.to_json()
    assert doc["unexplained"]["verdict"] == diag.remaining.verdict and doc["causes"] == []


def test_a_zero_offset_of_a_sensor_is_none_with_a_note(clean_record):
    """x2 read 0.3 × its RMS high: the seed model (no offsets) fits it below the noise floor, every
    fitted model (one offset per output, a nuisance parameter) to the noise. Found from outside
    (session 14): `unexplained`, "too large to be noise", beside a final model at 98.6 %."""
    d = clean_record
    offset = 0.3 * float(np.std(d.x2))
    diag = diagnose(replace(d, x2=d.x2 + offset), NORMAL)
    assert diag.baseline.fit_percent["x2"] < choose.NOISE_FIT_FLOOR  # what made it `unexplained`
    assert diag.cause == "none", (diag.cause, diag.detail.to_json())
    note = next(n for n in diag.notes if n.startswith("the measurements are offset"))
    assert "x2 +" in note and "x1" not in note
    assert diag.recalibrated.offsets["x2"] == pytest.approx(offset, rel=0.05)


# --- edges and pairs, blind, through diagnose() ------------------------------------------------------
EDGES = ["sensor_delay_-30ms", "input_gain_actuator_sign", "damper_asymmetry_ratio_3"]


@pytest.mark.parametrize("case", EDGES)
def test_an_effect_at_the_edge_of_its_range_is_named_and_fitted_like_the_truth(case):
    """The generator's edge cases (synth.EDGE_CASES: physical values, not strengths), 20 s records:
    the right cause, and the extended model within 1 point of the true model's fit."""
    effect, values = synth.EDGE_CASES[case]
    syn = synth.generate(effect, 1.0, 11, DURATION, RATE, NORMAL, effect_params=values)
    diag = diagnose(syn.data, NORMAL)
    assert diag.cause == effect, (case, diag.cause, diag.detail.to_json())
    for o in ("x1", "x2"):
        # the true model's fit on the validation part: only the white sensor noise is left
        y = diag.predictions.of(o, "measured")
        true_fit = 100.0 * (1.0 - syn.truth["noise_sd"][o] * math.sqrt(len(y)) / np.linalg.norm(y - y.mean()))
        assert diag.extended.fit_percent[o] >= true_fit - 1.0, (case, o, diag.extended.fit_percent, true_fit)


def test_two_hidden_effects_are_both_named():
    """A sensor delay and dry friction at once (synth: effects=[...]): forward selection keeps both."""
    syn = synth.generate(effects=[("sensor_delay", 1.0), ("damper_friction", 1.5)], seed=12,
                         duration=DURATION, rate=RATE, params=NORMAL)
    diag = diagnose(syn.data, NORMAL)
    assert set(diag.causes) == {"sensor_delay", "damper_friction"}, (diag.causes, diag.cause)
    assert diag.cause == diag.causes[0] and diag.extended.effect == "+".join(diag.causes)
    assert [k.effect for k in diag.detail.causes] == diag.causes
    assert all(k.departure_z > choose.DETERMINED_Z for k in diag.detail.causes)


def test_a_warm_up_over_before_the_validation_part_is_said_to_be_untested():
    """The warm-up under a sensor delay in a short record: nearly all of its rise comes before the
    validation part (the record's last 30 %), so the validation data cannot test it and the delay
    alone is named; the notes say that the verdict says nothing about a warm-up (transients.py).
    A warm-up that is named gets no such note."""
    syn = synth.generate(effects=[("tire_warmup", 1.0), ("sensor_delay", 1.0)], seed=1, duration=DURATION,
                         rate=RATE, params=NORMAL)
    diag = diagnose(syn.data, NORMAL)
    assert diag.causes == ["sensor_delay"], diag.causes
    note = next((n for n in diag.notes if n.startswith("tire_warmup could not be tested")), None)
    assert note is not None, diag.notes
    share = float(re.search(r"\), (\d+) % of its", note).group(1))
    assert share >= 100 * transients.FADED_SHARE and "t ≥ 14.0 s" in note
    named = diagnose(synth.generate("tire_warmup", 1.0, 1, DURATION, RATE, NORMAL).data, NORMAL)
    assert "tire_warmup" in named.causes
    assert not any(n.startswith("tire_warmup could not be tested") for n in named.notes)


def test_a_tire_that_stiffens_as_it_warms_is_a_warm_up_of_the_opposite_trend():
    """An all-pneumatic tire (c1 ∝ the measured gauge pressure, no rubber softening: not the law's
    shape) stiffens as it warms, the law's net change runs the other way and is smaller: a scale
    below −1, inside the range that reaches that tire (coefficients.pneumatic_scale), not at it."""
    # the generator's warm-up at scale 0: its fast-warming tire's TPMS, c1 and k1 constant
    syn = synth.generate("tire_warmup", 1.0, 4, DURATION, RATE, NORMAL, tpms=True,
                         effect_params={"scale": 0.0})
    d = syn.data
    pressure = np.asarray(d.tire_pressure_pa, float)
    c1 = NORMAL.c1 * pressure / np.mean(pressure)
    assert np.ptp(c1) / NORMAL.c1 > 0.02  # the record warms: c1 rises by more than 2 %
    y = truth_simulate(NORMAL, d.dt, d.inputs, {}, c1=c1)
    noise = np.random.default_rng(4).standard_normal(y.shape) * 0.01 * np.std(y, axis=0)
    diag = diagnose(d.with_signals(x1=y[:, 0] + noise[:, 0], x2=y[:, 1] + noise[:, 1]), NORMAL)
    assert diag.causes == ["tire_warmup"], (diag.causes, diag.notes)
    scale = diag.detail.causes[0].params["scale"]
    assert scale < -1.1, scale
    assert "scale" not in diag.extended.effect_params_at_bound


def test_a_flat_spot_that_fades_before_the_validation_part_is_said_to_be_untested():
    """transients.faded_notes on a 20 s record, validation from 14 s: a fitted dip that fades within
    the first seconds (recovery after 0.2 K of warming) gets the note with its share; one that
    lasts (recovery after 1000 K) gets none; nor does a named, an undetermined one, or a
    candidate judged on separate validation data."""
    from types import SimpleNamespace

    record = synth.generate("none", 0.0, 3, DURATION, RATE, NORMAL).data
    prep = SimpleNamespace(record=record, validation_slice=slice(int(0.7 * record.n), record.n))

    def flat(recovery: float, determined: bool = True) -> SimpleNamespace:
        return SimpleNamespace(effect="flat_spot", determined=determined, params={
            "amplitude": 5e-4, "recovery_rise": recovery, "width_factor": 1.0, "fade_exponent": 1.0,
            "phase": 0.0})

    notes = [n for _, n in transients.faded_notes([flat(0.2)], [], prep)]
    assert len(notes) == 1 and notes[0].startswith("flat_spot could not be tested"), notes
    assert "t ≥ 14.0 s" in notes[0] and "% of its depth's energy" in notes[0]
    assert transients.faded_notes([flat(1000.0)], [], prep) == []
    assert transients.faded_notes([flat(0.2)], [SimpleNamespace(effect="flat_spot")], prep) == []
    assert transients.faded_notes([flat(0.2, determined=False)], [], prep) == []
    separate = SimpleNamespace(record=record, validation_slice=slice(0, record.n))
    assert transients.faded_notes([flat(0.2)], [], separate) == []


def test_an_effect_masked_by_a_stronger_one_is_found_on_top_of_it():
    """A progressive tire under an asymmetric damper: alone the progressive fit is not significant
    (the damper's residual swamps it), on top of the damper it removes most of what is left, so
    forward selection must try it there (select.py: any sign alone, then MASKED_RATIO on top)."""
    syn = synth.generate(effects=[("progressive_stiffness", 1.0), ("damper_asymmetry", 1.0)], seed=12,
                         duration=DURATION, rate=RATE, params=NORMAL)
    diag = diagnose(syn.data, NORMAL)
    alone = {c.effect: c for c in diag.candidates}
    assert alone["damper_asymmetry"].significant and not alone["progressive_stiffness"].significant
    assert diag.causes == ["damper_asymmetry", "progressive_stiffness"], (diag.causes, diag.cause)
    assert all(k.departure_z > choose.DETERMINED_Z for k in diag.detail.causes)


def test_fit_and_validation_records_that_disagree_are_said_to_disagree():
    """Fitted on a record with a 15 ms sensor delay, validated on one without: whatever is named,
    the notes say the records disagree (the fitted model is far below the seed model there)."""
    delayed = synth.generate("sensor_delay", 1.0, 21, DURATION, RATE, NORMAL,
                             effect_params={"delay": 0.015}).data
    clean = synth.generate("none", 0.0, 22, DURATION, RATE, NORMAL).data
    d = diagnose(delayed, NORMAL, validate=clean)
    note = next((n for n in d.notes if n.startswith("the data disagree")), None)
    assert note is not None, d.notes
    assert "does worse on the validation data than the seed model" in note
    same = diagnose(clean, NORMAL, validate=synth.generate("none", 0.0, 23, DURATION, RATE, NORMAL).data)
    assert not any(n.startswith("the data disagree") for n in same.notes)


def test_an_input_without_signal_gets_no_gain_and_a_near_tie_is_said():
    """Found from outside: a road height of ~1e-12 m got a 'determined' gain of 3.0 ± 4e-13 (the
    input carries nothing to fit a gain to), and a reversed force and reversed sensors, which fit
    within 3.6 of each other, were told apart without a word."""
    from types import SimpleNamespace

    from tire_start_ros.analysis.diagnosis.run import _close_runner_up
    from tire_start_ros.analysis.effects.calibration import InputGainEffect

    syn = synth.generate("none", 0.0, 5, DURATION, RATE, NORMAL)
    data = syn.data
    assert [q.name for q in InputGainEffect().parameters(data)] == ["force_gain", "road_height_gain"]
    flat = replace(data, road_height=1e-12 * np.sin(np.arange(len(data.t))))
    assert [q.name for q in InputGainEffect().parameters(flat)] == ["force_gain"]

    def cand(effect, delta):
        return SimpleNamespace(effect=effect, delta_criterion=delta, significant=True, determined=True)

    kept = [SimpleNamespace(effect="input_gain")]
    note = _close_runner_up([cand("input_gain", -356.2), cand("sensor_gain", -352.6)], kept)
    assert note and note.startswith("sensor_gain explains the data almost as well as input_gain")
    assert _close_runner_up([cand("input_gain", -356.2), cand("sensor_gain", -300.0)], kept) is None
    assert _close_runner_up([cand("input_gain", -356.2)], []) is None


def test_a_bump_stop_hit_rarely_is_found():
    """Found from outside (session 22): a stop beyond 2 cm that the travel passed 0.4-0.7 % of the
    time was `unexplained` (its candidate ended at no stop); the generator's stop passed 0.5 % of
    the time (seed 2) was `none` with x2 at 88.8 %. The starts of the stop's clearance reached 2
    RMS travels; a rarely hit stop lies near 3 (for a normal travel, 0.5 % beyond is 2.8 σ), so the
    starts now include 1.5 and 3 with a stiffness ratio of 10."""
    p = synth.generate(effects=[("bump_stop", 1.0, {"exceed_fraction": 0.005, "stiffness_factor": 10.0})],
                       seed=2, duration=60.0, rate=200.0, params=NORMAL)
    d = diagnose(p.data, NORMAL)
    assert d.causes == ["bump_stop"], (d.cause, d.causes)
    assert min(d.extended.fit_percent.values()) > 98.0, d.extended.fit_percent


def test_none_reports_the_seed_model_as_its_final_model():
    """`none` says the seed's model explains the data, so the extended fit, its structure and the
    predictions are the seed model's (found: a `none` reported the recalibration's fit, x2 71.8 %
    against the seed model's 84.8 %, with "structure remains" beside it). That the recalibration
    did worse on the validation data stays a note."""
    d = diagnose(synth.generate("none", 0.0, 5, 20.0, 200.0, NORMAL).data, NORMAL)
    assert d.cause == "none", d.cause
    assert d.extended.fit_percent == d.baseline.fit_percent
    assert d.extended.constants == NORMAL and d.extended.at_bound == []
    p = d.predictions
    np.testing.assert_array_equal(p.x1_extended, p.x1_baseline)
    np.testing.assert_array_equal(p.x2_extended, p.x2_baseline)
    assert d.recalibrated.fit_percent != d.baseline.fit_percent  # the two differ: the test can fail
