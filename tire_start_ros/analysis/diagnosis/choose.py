"""Step 4 of the diagnosis: the causes and the verdict, from the criterion on the validation data.

An effect is *significant* when it beats the model below it by more than ``SIGNIFICANCE`` (Δ < −10,
"very strong" evidence on Kass & Raftery's scale) *and* lowers the validation residual power by
≥ ``MIN_IMPROVEMENT`` (2 %; with long records the criterion alone resolves tiny formulation errors,
e.g. of decimation, that are not worth naming); it is *determined* when its size stands more than
``DETERMINED_Z`` σ from its neutral value (a parameter whose uncertainty exceeds its value is never
named). Only effects that are both can be causes. Forward selection (run.py) keeps the best and
tests every other significant one on top of it, while one passes the same test.

The verdict, when no effect is kept:

* ``parameter_mismatch`` when the recalibrated model beats the nominal one (with offsets)
  significantly and leaves no structure (its residual is uncorrelated with the inputs within the
  colour-aware bound, and it fits at least ``NOISE_FIT_FLOOR``);
* ``unexplained`` when structure is left, by the seed's model or by the recalibrated one, and no
  candidate removes it;
* ``none`` when neither the recalibration nor any effect helps and the seed model's residual shows
  no input-correlated structure and is small: the baseline explains the data up to (possibly
  coloured) noise.

A residual uncorrelated with the measured inputs can still be far too large to be noise: the
response to an input nobody measured (a road under a car whose road height is not logged). A fit
below ``NOISE_FIT_FLOOR`` (75 %: residual RMS above a quarter of the output's variation; an
assumption, displacement sensors on a suspension are far better than that) is therefore never called
noise: the answer is then ``unexplained``, with that evidence.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.diagnosis.result import (
    Candidate,
    Detail,
    EffectCause,
    Kept,
    MismatchCause,
    NoCause,
    PerOutput,
    Recalibration,
    Reference,
    Remaining,
    Structure,
    UnexplainedCause,
)

SIGNIFICANCE = 10.0
MIN_IMPROVEMENT = 0.02
DETERMINED_Z = 2.0
MAX_CAUSES = 3
# A constant counts as moved in ``parameter_mismatch``'s detail beyond this many σ and percent.
MOVED_Z = 3.0
MOVED_PERCENT = 2.0
# The extended model counts as reaching the reference within this many fit-% points.
REFERENCE_MARGIN = 1.0
NOISE_FIT_FLOOR = 75.0  # fit % below which a residual is not called noise (module docstring)
NONE = "none"
PARAMETER_MISMATCH = "parameter_mismatch"
UNEXPLAINED = "unexplained"
VERDICTS = (NONE, PARAMETER_MISMATCH, UNEXPLAINED)


def significant(delta: float, ratio: float) -> bool:
    """Criterion lower by more than SIGNIFICANCE and residual power by at least MIN_IMPROVEMENT."""
    return delta < -SIGNIFICANCE and ratio <= 1.0 - MIN_IMPROVEMENT


def determined(z: float) -> bool:
    return bool(np.isfinite(z) and z > DETERMINED_Z)


def rank(candidates: list[Candidate]) -> None:
    """Mark the significant and determined candidates; sort those first, then by delta criterion."""
    for c in candidates:
        c.significant = significant(c.delta_criterion, c.residual_power_ratio)
        c.determined = determined(c.departure_z)
    candidates.sort(key=lambda c: (not (c.significant and c.determined), c.delta_criterion))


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


def choose(
    candidates: list[Candidate],
    kept: list[Kept],
    recal: Recalibration,
    baseline: Structure,
    recalibrated: Structure,
    baseline_fit: PerOutput,
) -> tuple[str, Detail]:
    """The cause and its detail; ``candidates`` ranked (:func:`rank`), ``kept`` from the forward
    selection (empty: no effect passed)."""
    best = candidates[0] if candidates else None
    best_effect = best.effect if best else None
    best_delta = best.delta_criterion if best else None
    if kept:
        first = next(c for c in candidates if c.effect == kept[0].effect)
        others = [c for c in candidates if c.effect != first.effect]
        runner_up = others[0] if others else None
        k0 = kept[0]
        return k0.effect, EffectCause(
            effect=k0.effect,
            summary=first.summary,
            params=k0.params,
            uncertainty=k0.uncertainty,
            units=k0.units,
            delta_criterion=first.delta_criterion,
            runner_up=runner_up.effect if runner_up else None,
            runner_up_delta_criterion=runner_up.delta_criterion if runner_up else None,
            describe=k0.describe,
            departure_z=k0.departure_z,
            causes=kept,
        )
    recal_helps = significant(recal.delta_criterion_vs_nominal, recal.residual_power_ratio_vs_nominal)
    low = below_floor(recal.fit_percent if recal_helps else baseline_fit)
    if recal_helps and not recalibrated.left and not low:
        names = moved_constants(recal)
        return PARAMETER_MISMATCH, MismatchCause(
            parameters=names,
            moved={n: recal.moved[n] for n in names},
            delta_criterion=recal.delta_criterion_vs_nominal,
            best_effect=best_effect,
            best_effect_delta_criterion=best_delta,
        )
    left = recalibrated if recal_helps else baseline
    if left.left or low:
        what = []
        if left.left:
            what.append(f"the residual still correlates with the inputs beyond the colour-aware bound "
                        f"({_worst(left)})")
        if low:
            what.append("the residual is too large to be noise (fit " + ", ".join(
                f"{o} {v:.1f} %" for o, v in low.items()) + f", below {NOISE_FIT_FLOOR:g} %) although "
                + ("it is uncorrelated with the measured inputs: an input that is not measured, or a "
                   "sensor far noisier than usual" if not left.left else "part of it is input-related"))
        return UNEXPLAINED, UnexplainedCause(
            reason=(
                ("the recalibrated constants beat the nominal ones but " if recal_helps else "")
                + "; ".join(what) + "; and no candidate, alone or with others, passes the test (criterion "
                f"lower by {SIGNIFICANCE:g}, residual power by {MIN_IMPROVEMENT:.0%}, parameters more than "
                f"{DETERMINED_Z:g} σ from neutral)"
            ),
            evidence={"recalibration_significant": recal_helps,
                      "moved": moved_constants(recal) if recal_helps else [],
                      "excess": left.excess,
                      "fit_below_noise_floor": low},
            best_effect=best_effect,
            best_effect_delta_criterion=best_delta,
        )
    return NONE, NoCause(
        reason="neither a recalibration nor any effect beats the nominal model significantly "
        f"(threshold: criterion lower by {SIGNIFICANCE:g}, residual power by {MIN_IMPROVEMENT:.0%}), and "
        "the seed model's residual is uncorrelated with the inputs within the colour-aware bound",
        delta_criterion_recalibration=recal.delta_criterion_vs_nominal,
        best_effect=best_effect,
        best_effect_delta_criterion=best_delta,
    )


def below_floor(fp: PerOutput) -> PerOutput:
    """The outputs whose fit % is below NOISE_FIT_FLOOR (NaN counts as below)."""
    return {o: v for o, v in fp.items() if not (math.isfinite(v) and v >= NOISE_FIT_FLOOR)}


def _worst(st: Structure) -> str:
    pairs = [(r, o, i) for o, d in st.excess.items() for i, r in d.items()]
    if not pairs:
        return "no input"
    r, o, i = max(pairs)
    return (f"{o} against {i}: |r| = {st.cross_correlation_max[o][i]:.3f}, "
            f"{r:.1f} × its bound {st.cross_correlation_bounds[o][i]:.3f}")


def remaining(structure: Structure, extended: PerOutput, reference: Reference | None) -> Remaining:
    """What the extended model leaves, in numbers and in words."""
    below = {}
    if reference is not None:
        ref = reference.fit_percent
        below = {o: ref[o] - v for o, v in extended.items()
                 if o in ref and math.isfinite(v) and math.isfinite(ref[o])}
    short = {o: d for o, d in below.items() if d > REFERENCE_MARGIN}
    parts = []
    if structure.left:
        parts.append(f"its residual still correlates with the inputs ({_worst(structure)})")
    low = below_floor(extended)
    if low:
        parts.append("its fit is below what noise explains (" + ", ".join(
            f"{o} {v:.1f} %" for o, v in low.items()) + f" < {NOISE_FIT_FLOOR:g} %)")
    if short:
        parts.append("the black-box linear reference fits better (" + ", ".join(
            f"{o} {extended[o]:.1f} % against {reference.fit_percent[o]:.1f} %" for o in short) + ")")
    if parts:
        verdict = "structure remains: " + "; ".join(parts)
    else:
        verdict = ("no structure left: the residual is uncorrelated with the inputs within the "
                   "colour-aware bound" + (", and the model fits at least as well as the black-box "
                                           "reference" if reference is not None else ""))
    return Remaining(structure=structure, below_reference=below, verdict=verdict)


def criterion_note(n_eff: dict[str, float], n_val: int) -> str:
    return (
        f"significance: also >= {MIN_IMPROVEMENT:.0%} less validation residual power and the effect's "
        f"size > {DETERMINED_Z:g} σ from neutral; criterion: BIC on the validation data with effective "
        f"sample sizes { {o: round(v) for o, v in n_eff.items()} } of {n_val}, plus the constants' "
        f"plausibility prior; an effect must lower it by more than {SIGNIFICANCE:g} against the model "
        "below it"
    )
