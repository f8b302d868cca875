"""A transient that has nearly run its course before the validation part begins: said, not hidden.

The validation part of a single record is its end (:mod:`.prepare`). A transient fitted on the fit
data (the tire's warm-up: its temperature rise; the flat spot: its dip, fading as the tire warms)
shows on the validation data only by what is left of it; when that is little, the criterion there
can neither confirm nor refute it, and a verdict without it is what the validation data support,
not proof that it is absent (measured: the sweep's warm-up under a sensor delay, named the delay
alone in 3 of 10 records with 90-93 % of the rise done before the validation part; the harmonic
flat spot fading in 20 s, `none` in 2 of 3). This module writes the notes that say so.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.prepare import Prepared
from tire_start_ros.analysis.diagnosis.result import Candidate
from tire_start_ros.analysis.diagnosis.select import Kept
from tire_start_ros.analysis.effects.registry import get_effect
from tire_start_ros.analysis.effects.tire_track import flat_spot_fade, warmup_trajectory

# The share of a fitted transient's course (the warm-up's temperature rise, the flat spot's depth
# energy) done before the validation part from which the validation data are said to see only its
# tail (an assumption: its last fifth or less).
FADED_SHARE = 0.8
MIN_RISE_K = 0.5  # a smaller rise is no warm-up worth a note


def faded_notes(candidates: Sequence[Candidate], kept: Sequence[Kept],
                prep: Prepared) -> list[tuple[str, str]]:
    """A note for each transient effect (the tire's warm-up, the flat spot) that is distinguishable
    from none on the fit data but not named, and that had run ``FADED_SHARE`` or more of its
    course before the validation part of the same record began (none for separate validation
    data). The notes speak of the test's power, not of the effect being there: a candidate can be
    distinguishable because it absorbs another effect's structure (the caller also asks that it
    explain part of what the named causes leave on the fit data). (effect id, note) each."""
    start = prep.validation_slice.start
    named = {k.effect for k in kept}
    out = []
    for c in candidates:
        if start == 0 or c.effect in named or not c.determined or c.effect not in _COURSE:
            continue
        try:
            course = _COURSE[c.effect](c, prep.record)
        except ValueError:  # no ambient or speed in the record: nothing to say
            continue
        if course is None:
            continue
        what, done_by = course
        done = float(done_by[start - 1])
        if done >= FADED_SHARE:
            out.append((c.effect, (
                f"{c.effect} could not be tested on the validation data: as fitted on the fit data "
                f"({_fitted(c)}), {100 * done:.0f} % of {what} comes before the validation part "
                f"begins (t ≥ {start * prep.record.dt:.1f} s), so the verdict says nothing about "
                "it either way; validate on the start of another drive (--validate) to test it")))
    return out


def _warmup_course(c: Candidate, record: Dataset) -> tuple[str, np.ndarray] | None:
    """(what, share of it done by each sample): the fitted temperature rise."""
    rise = warmup_trajectory(record, float(c.params.get("heat_capacity_factor", 1.0)))["rise"]
    total = float(rise[-1])
    if not total >= MIN_RISE_K:
        return None
    return f"its {total:.1f} K temperature rise", rise / total


def _flat_spot_course(c: Candidate, record: Dataset) -> tuple[str, np.ndarray] | None:
    """(what, share of it done by each sample): the fitted dip's fading, in energy (the depth
    squared: 1 − fade²), whatever the speed does to how often the dip passes."""
    rise = get_effect("flat_spot").prepare(record, None)["rise"]
    fade = flat_spot_fade(rise, c.params["recovery_rise"], c.params.get("fade_exponent", 1.0))
    return "its depth's energy (fading as the tire warms)", 1.0 - fade**2


_COURSE = {"tire_warmup": _warmup_course, "flat_spot": _flat_spot_course}


def _fitted(c: Candidate) -> str:
    return ", ".join(f"{k} {v:.3g}" for k, v in c.params.items())
