"""A record that does not start at rest: a drive logged from its middle.

Every model is simulated from rest at the record's first sample, so the start of a record cut
from a drive holds a transient no model has: an effect can absorb it (until session 21 the
generator's clean record cut 5 s into its drive was named `flat_spot`, a speed-dependent damping
cut 20 s in `parameter_mismatch`, a progressive tire stiffness or a damper friction cut 30 s in
`unexplained`). The diagnosis now asks first whether the record starts at rest
(analysis/diagnosis/start.py) and, when not, leaves the first burn-in out of the fit's count (and
out of a separate validation record's score).
"""

from __future__ import annotations

import pytest

from tire_start_ros.analysis.diagnosis import diagnose
from tire_start_ros.analysis.diagnosis import fit as fit_step
from tire_start_ros.analysis.diagnosis import prepare as prepare_step
from tire_start_ros.analysis.diagnosis.start import NOT_AT_REST_SHARE, start_test
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")


def _cut(d, seconds: float):
    return d.slice(int(round(seconds / d.dt)), d.n)


def _prepared(d, validate=None):
    def modes(dd, outs):
        return fit_step.quick_mode_hz(NORMAL, dd, outs)

    return prepare_step.prepare(d, NORMAL, validate, modes)


def test_a_clean_record_cut_from_the_middle_of_a_drive_is_none():
    d = synth.generate("none", 0.0, 2, 30.0, 200.0, NORMAL).data
    result = diagnose(_cut(d, 5.0), NORMAL)
    assert result.cause == "none", (result.cause, result.causes)
    assert any("does not start at rest" in n for n in result.notes), result.notes


@pytest.mark.parametrize(("effect", "seed", "cut", "named_before"),
                         [("speed_damping", 1000, 20.0, "parameter_mismatch"),
                          ("progressive_stiffness", 1011, 30.0, "unexplained"),
                          ("damper_friction", 1011, 30.0, "unexplained")])
def test_an_effect_in_a_record_cut_from_a_drive_is_named(effect: str, seed: int, cut: float,
                                                         named_before: str):
    """All three were named wrong (``named_before``) while the start's transient was counted."""
    d = synth.generate(effect, 1.0, seed, 60.0, 200.0, NORMAL).data
    result = diagnose(_cut(d, cut), NORMAL)
    assert result.causes == [effect], (result.cause, result.causes)


@pytest.mark.parametrize(("effect", "cut_is_seen"), [("none", True), ("flat_spot", True),
                                                     ("damper_asymmetry", False), ("unmeasured_road", False)])
def test_the_start_test_tells_a_cut_record_from_the_same_drive_from_rest(effect: str, cut_is_seen: bool):
    """The effects whose at-rest starts came closest to the threshold (session 21's 102 records).

    The cut is missed where the nominal model is far from the car (an asymmetric damper) or the
    start hides in a road nobody measured: a miss leaves the record counted as before.
    """
    d = synth.generate(effect, 1.0, 1001, 60.0, 200.0, NORMAL).data
    from_rest, cut = _prepared(d), _prepared(_cut(d, 30.0))
    burn_in = prepare_step.burn_in_samples(NORMAL, from_rest.fit.dt)
    rest = start_test(from_rest.fit, NORMAL, from_rest.outputs, burn_in)
    assert rest.at_rest and max(rest.shares.values()) < NOT_AT_REST_SHARE, rest.shares
    assert from_rest.windows[0][1] == 0
    if cut_is_seen:
        moving = start_test(cut.fit, NORMAL, cut.outputs, burn_in)
        assert not moving.at_rest, moving.shares
        assert cut.windows[0][:2] == (0, burn_in)


def test_a_validation_record_cut_from_a_drive_is_scored_after_its_burn_in():
    fit_part = synth.generate("none", 0.0, 3, 40.0, 200.0, NORMAL).data
    drive = synth.generate("none", 0.0, 4, 60.0, 200.0, NORMAL).data
    at_rest = _prepared(fit_part, drive)
    cut = _prepared(fit_part, _cut(drive, 25.0))
    assert at_rest.validation_slice.start == 0
    assert cut.validation_slice.start == prepare_step.burn_in_samples(NORMAL, cut.record.dt)
    assert any(n.startswith("validation data: the record does not start at rest") for n in cut.notes)
    assert not any("does not start at rest" in n for n in at_rest.notes)


def test_long_fit_parts_count_their_first_window_after_the_burn_in():
    n, burn_in = 100_000, 700
    rest = prepare_step.fit_windows(n, burn_in)
    moving = prepare_step.fit_windows(n, burn_in, skip_start=True)
    assert rest[0] == (0, 0, 10_000) and moving[0] == (0, 700, 10_700)
    assert moving[-1][2] == n and rest[-1] == moving[-1]
    assert prepare_step.fit_windows(5000, burn_in, skip_start=True) == [(0, 700, 5000)]
