"""A transient that has nearly run its course before the validation part begins: said, not hidden.

The validation part of a single record is its end (:mod:`.prepare`). The tire's warm-up fitted on
the fit data shows on the validation data only by what is left of its temperature rise; when
that is little, the criterion there can neither confirm nor refute it, and a verdict without the
warm-up is what the validation data support, not proof that there is none (measured: the sweep's
warm-up under a sensor delay, named the delay alone in 3 of 10 records, each with about 93 % of
the rise done before the validation part). This module writes the note that says so.
"""

from __future__ import annotations

from collections.abc import Sequence

from tire_start_ros.analysis.diagnosis.prepare import Prepared
from tire_start_ros.analysis.diagnosis.result import Candidate
from tire_start_ros.analysis.diagnosis.select import Kept
from tire_start_ros.analysis.effects.tire_track import warmup_trajectory

# The share of the fitted warm-up's temperature rise done before the validation part from which
# the validation data are said to see only its tail (an assumption: the tail's last fifth).
FADED_SHARE = 0.8
MIN_RISE_K = 0.5  # a smaller rise is no warm-up worth a note


def faded_warmup_note(candidates: Sequence[Candidate], kept: Sequence[Kept],
                      prep: Prepared) -> str | None:
    """The note when the warm-up, distinguishable from none on the fit data but not named, was
    nearly over before the validation part of the same record began (None otherwise, and for
    separate validation data). It speaks of the test's power, not of a warm-up being there: a
    candidate can be distinguishable because it absorbs another effect's structure (seen beside
    speed damping and a tire lift-off)."""
    start = prep.validation_slice.start
    if start == 0 or any(k.effect == "tire_warmup" for k in kept):
        return None
    warm = next((c for c in candidates if c.effect == "tire_warmup" and c.determined), None)
    if warm is None:
        return None
    h = float(warm.params.get("heat_capacity_factor", 1.0))
    try:
        rise = warmup_trajectory(prep.record, h)["rise"]
    except ValueError:  # no ambient or speed: the candidate was not fitted from them
        return None
    total = float(rise[-1])
    if not total >= MIN_RISE_K:
        return None
    done = float(rise[start - 1]) / total
    if done < FADED_SHARE:
        return None
    return (f"tire_warmup could not be tested on the validation data: as fitted on the fit data "
            f"(scale {warm.params['scale']:.3g}"
            + (f", heat capacity ×{h:.3g}" if "heat_capacity_factor" in warm.params else "")
            + f"), {100 * done:.0f} % of its {total:.1f} K temperature rise comes before the validation "
            f"part begins (t ≥ {start * prep.record.dt:.1f} s), so the verdict says nothing about a "
            "warm-up either way; validate on the start of another drive (--validate) to test it")
