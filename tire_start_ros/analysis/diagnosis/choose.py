"""Step 4 of the diagnosis: the cause, from the criterion on the validation data.

An effect is named when it beats the recalibrated model by more than ``SIGNIFICANCE`` (Δ < −10,
"very strong" evidence on Kass & Raftery's scale) *and* lowers the validation residual power by
≥ ``MIN_IMPROVEMENT`` (2 %; with long records the criterion alone resolves tiny formulation errors,
e.g. of decimation, that are not worth naming); else ``parameter_mismatch`` when the recalibrated
model beats the nominal one (with offsets) by as much; else ``none``. Candidates are ranked
significant first, then by their criterion.
"""

from __future__ import annotations

import numpy as np

from tire_start_ros.analysis.diagnosis.result import (
    Candidate,
    Detail,
    EffectCause,
    MismatchCause,
    NoCause,
    Recalibration,
)

SIGNIFICANCE = 10.0
MIN_IMPROVEMENT = 0.02
# A constant counts as moved in ``parameter_mismatch``'s detail beyond this many σ and percent.
MOVED_Z = 3.0
MOVED_PERCENT = 2.0
NONE = "none"
PARAMETER_MISMATCH = "parameter_mismatch"


def significant(delta: float, ratio: float) -> bool:
    """Criterion lower by more than SIGNIFICANCE and residual power by at least MIN_IMPROVEMENT."""
    return delta < -SIGNIFICANCE and ratio <= 1.0 - MIN_IMPROVEMENT


def rank(candidates: list[Candidate]) -> None:
    """Mark the significant candidates and sort: significant first, then by delta criterion."""
    for c in candidates:
        c.significant = significant(c.delta_criterion, c.residual_power_ratio)
    candidates.sort(key=lambda c: (not c.significant, c.delta_criterion))


def moved_constants(recal: Recalibration) -> list[str]:
    """The constants the recalibration moved significantly, the most significant first."""
    return sorted(
        (
            n
            for n, v in recal.moved.items()
            if np.isfinite(v.z) and abs(v.z) > MOVED_Z and abs(v.change_percent or 0) > MOVED_PERCENT
        ),
        key=lambda n: -abs(recal.moved[n].z),
    )


def choose(candidates: list[Candidate], recal: Recalibration) -> tuple[str, Detail]:
    """The cause and its detail; ``candidates`` must be ranked (:func:`rank`)."""
    best = candidates[0] if candidates else None
    if best is not None and best.significant:
        runner_up = candidates[1] if len(candidates) > 1 else None
        return best.effect, EffectCause(
            effect=best.effect,
            summary=best.summary,
            params=best.params,
            uncertainty=best.uncertainty,
            units=best.units,
            delta_criterion=best.delta_criterion,
            runner_up=runner_up.effect if runner_up else None,
            runner_up_delta_criterion=runner_up.delta_criterion if runner_up else None,
        )
    best_effect = best.effect if best else None
    best_delta = best.delta_criterion if best else None
    if significant(recal.delta_criterion_vs_nominal, recal.residual_power_ratio_vs_nominal):
        names = moved_constants(recal)
        return PARAMETER_MISMATCH, MismatchCause(
            parameters=names,
            moved={n: recal.moved[n] for n in names},
            delta_criterion=recal.delta_criterion_vs_nominal,
            best_effect=best_effect,
            best_effect_delta_criterion=best_delta,
        )
    return NONE, NoCause(
        reason="neither a recalibration nor any effect beats the nominal model significantly "
        f"(threshold: criterion lower by {SIGNIFICANCE:g}, residual power by {MIN_IMPROVEMENT:.0%})",
        delta_criterion_recalibration=recal.delta_criterion_vs_nominal,
        best_effect=best_effect,
        best_effect_delta_criterion=best_delta,
    )


def criterion_note(n_eff: dict[str, float], n_val: int) -> str:
    return (
        f"significance: also >= {MIN_IMPROVEMENT:.0%} less validation residual power; "
        f"criterion: BIC on the validation data with effective sample sizes "
        f"{ {o: round(v) for o, v in n_eff.items()} } of {n_val}; an effect must lower it by "
        f"more than {SIGNIFICANCE:g} against the recalibrated model"
    )
