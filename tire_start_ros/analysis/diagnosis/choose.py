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

Causes must explain the structure they are named for: when the recalibrated model leaves
input-correlated structure, the kept effects together must remove at least ``EXPLAINED_SHARE`` of
its input-related power (:meth:`Validation.input_related`); otherwise the verdict is
``unexplained``, with the effects that helped a little as evidence. An effect outside the library
is often mimicked in part by a candidate with the same kind of freedom (found from outside: a third
mass at 3 Hz was named ``sensor_gain``, an x2 gain of 0.9965, z 18, that removed 9 % of the
input-related residual and left the rest), while an effect that is there removes most of it
(76-100 % over a subset of the sweep's singles, pairs and edges; a drifting sensor gain, named as a
constant one, 68-79 %; the Quanser rig's actuator sign 51 % and 86 %). A quarter is the
assumption, between the two: less than that does not explain the structure, it trims it.

Causes must also fit with this car: when the final model needs a mass or a spring outside the
plausibility prior's 2σ (0.44-2.25 × nominal), pinned there by the data (``fit.unphysical``), the
answer is ``unexplained``, with the effects and the constants they needed as evidence (found from
outside: a damper lagging its velocity by 10 ms was named ``sensor_delay`` + ``sensor_gain`` with
the body at 0.133 × its mass; no named cause of 141 sweep and outside records needed more than
0.93 σ). An effect added on top of kept ones is refused by the forward selection when it alone
would make the car unphysical (select.py), so this rule is left for a first cause that needs
another car (session 22: on the rig, run3 → run1, a lag on top of the sign and a friction needed
the wheel at 0.44 × and turned a physical two-cause answer into ``unexplained``).

A residual uncorrelated with the measured inputs can still be far too large to be noise: the
response to an input nobody measured (a road under a car whose road height is not logged). A fit
below ``NOISE_FIT_FLOOR`` (75 %: residual RMS above a quarter of the output's variation; an
assumption, displacement sensors on a suspension are far better than that) is therefore never called
noise: the answer is then ``unexplained``, with that evidence.
"""

from __future__ import annotations

import math

import numpy as np

from tire_start_ros.analysis.diagnosis.fit import (
    IMPLAUSIBLE_SIGMAS,
    PRIOR_LOG_SD,
    UNPHYSICAL_SIGMAS,
    factor_ranges,
)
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
# Beside named causes, constants of the final model moved by more than this and MOVED_Z are noted.
MOVED_NOTE_PERCENT = 10.0
# The extended model counts as reaching the reference within this many fit-% points.
REFERENCE_MARGIN = 1.0
NOISE_FIT_FLOOR = 75.0  # fit % below which a residual is not called noise (module docstring)
COMMON_SCALE_MIN = 4  # constants moved by one factor for common_scale_note
EXPLAINED_SHARE = 0.25  # of the input-related residual power the causes must remove (module docstring)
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


def explained_share(before: float, after: float) -> float:
    """The share of the input-related residual power (``before``: the recalibrated model's) that the
    causes removed (``after``: the extended model's): negative when they added structure, 1 when
    there was none to remove, NaN when either could not be measured (the rule is not applied)."""
    if not (math.isfinite(before) and math.isfinite(after)):
        return float("nan")
    if not before > 0.0:
        return 1.0
    return 1.0 - after / before


def explains(share: float) -> bool:
    return share >= EXPLAINED_SHARE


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
    nominal_fit: PerOutput,
    trimmed: tuple[list[Kept], float] | None = None,
    unphysical: tuple[list[Kept], dict[str, float]] | None = None,
) -> tuple[str, Detail]:
    """The cause and its detail; ``candidates`` ranked (:func:`rank`), ``kept`` from the forward
    selection (empty: no effect passed). ``nominal_fit``: the fit % of the nominal constants with
    the outputs' offsets (nuisance parameters of every model), for the noise floor when the
    recalibration does not help (found from outside: a pure x2 offset of 0.3 × its RMS left the
    seed model at 73 % and was called too large to be noise beside models at 98.6 %).
    ``trimmed``: the effects the forward selection kept, with the share of the structure they
    removed, when that share was too small (:func:`explains`).
    ``unphysical``: the effects the forward selection kept, with the constants their model needs
    beyond belief (``fit.unphysical``)."""
    best = candidates[0] if candidates else None
    best_effect = best.effect if best else None
    best_delta = best.delta_criterion if best else None
    if trimmed is not None:
        effects, share = trimmed
        names = " + ".join(k.effect for k in effects)
        they = (f"the best candidate ({names}) passes" if len(effects) == 1
                else f"the best candidates together ({names}) pass")
        removed = f"only {share:.0%}" if share > 0.0 else "none"
        return UNEXPLAINED, _passed_but_unexplained(
            effects, recal, recalibrated, nominal_fit,
            reason=(f"the residual still correlates with the inputs beyond the colour-aware bound "
                    f"({_worst(recalibrated)}); {they} the test but remove{'s' if len(effects) == 1 else ''} "
                    f"{removed} of its input-related power, less than the {EXPLAINED_SHARE:.0%} that "
                    "counts as explaining it: trimming the structure, not explaining it (an effect "
                    "outside the library, e.g. a missing mode)"),
            trimmed_by=[k.effect for k in effects], explained_share=share)
    if unphysical is not None:
        effects, needs = unphysical
        return UNEXPLAINED, _unphysical_cause(effects, needs, recal, recalibrated, nominal_fit)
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
    low = below_floor(recal.fit_percent if recal_helps else nominal_fit)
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
            what.append(f"the {'recalibrated' if recal_helps else 'seed'} model's residual still correlates "
                        f"with the inputs beyond the colour-aware bound ({_worst(left)})")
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
                + (_small_recalibration_clears(recal) if left.left and not recal_helps and not
                   recalibrated.left else "")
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


def _small_recalibration_clears(recal: Recalibration) -> str:
    """Where the seed model's structure is what a recalibration too small for the test removes:
    say so, so that the verdict and the final model's "no structure left" agree (found from
    outside: a clean record with a 0.65 % input-averaging error, `unexplained` beside "no structure
    left" for the final model)."""
    return ("; a recalibration too small to pass that test (criterion "
            f"{recal.delta_criterion_vs_nominal:+.1f}, residual power × "
            f"{recal.residual_power_ratio_vs_nominal:.3f}) leaves no such structure: the constants may "
            "be slightly off, by less than the data can name")


def _unphysical_cause(effects: list[Kept], needs: dict[str, float], recal: Recalibration,
                      recalibrated: Structure, nominal_fit: PerOutput) -> UnexplainedCause:
    """``unexplained`` because the causes that passed fit only with a car that is not this one."""
    names = " + ".join(k.effect for k in effects)
    they = f"the best candidate ({names}) fits" if len(effects) == 1 else f"the best candidates ({names}) fit"
    what = ", ".join(f"{n.replace('_', ' ')} at {f:.3g} × nominal" for n, f in needs.items())
    return _passed_but_unexplained(
        effects, recal, recalibrated, nominal_fit,
        reason=(f"{they} the data only with {what}, outside {UNPHYSICAL_SIGMAS:g} σ of the plausibility "
                f"prior ({believable(list(needs), UNPHYSICAL_SIGMAS)} × nominal) and pinned there by the "
                "data: a car that is not this one, so no physical explanation (an effect outside the "
                "library, e.g. a damper whose force lags its velocity)"),
        unphysical_fit_by=[k.effect for k in effects], unphysical_constants=needs)


def _passed_but_unexplained(effects: list[Kept], recal: Recalibration, recalibrated: Structure,
                            nominal_fit: PerOutput, reason: str, **why: object) -> UnexplainedCause:
    """``unexplained`` although ``effects`` passed the test; ``why``: the evidence against them."""
    recal_helps = significant(recal.delta_criterion_vs_nominal, recal.residual_power_ratio_vs_nominal)
    return UnexplainedCause(
        reason=reason,
        evidence={"recalibration_significant": recal_helps,
                  "moved": moved_constants(recal) if recal_helps else [],
                  "excess": recalibrated.excess,
                  "fit_below_noise_floor": below_floor(recal.fit_percent if recal_helps else nominal_fit),
                  **why},
        best_effect=effects[0].effect,
        best_effect_delta_criterion=effects[0].delta_criterion,
    )


def common_scale_note(recal: Recalibration, force_inputs: list[str], verdict: str = PARAMETER_MISMATCH
                      ) -> str | None:
    """A note when the recalibration scaled the whole car: at least ``COMMON_SCALE_MIN`` of the
    constants determined to 10 % moved, all by one factor f (their log factors within 3σ of their
    mean, plus a tenth of ln f or 1 %, whichever is more: a scale the fit leaves a little uneven,
    as the sampling's own error did to a force-only gain of 0.7, wheel mass +43.7 % beside the
    others' +41.0..42.9 %, is still a scale). Scaling the masses, springs and dampers together
    leaves the road's response (it depends on their ratios) and divides every force's by f:
    exactly what force inputs with a gain of 1/f do, so `parameter_mismatch` and `input_gain` on
    the forces are one answer there and the data cannot tell them apart (found by the sweep's edge
    of a wheel-force gain of 0.8, named `parameter_mismatch` with five constants +23.7..24.5 %).
    ``verdict``: said beside `unexplained` too, where the recalibration helped but left structure
    (found from outside: a force-only gain of 0.7, every constant x1.42, the residual at 1.2 x its
    bound)."""
    logs = [(n, math.log(v.fitted / v.nominal), v.uncertainty_percent / 100.0)
            for n, v in recal.moved.items()
            if v.nominal > 0 and v.fitted > 0 and math.isfinite(v.uncertainty_percent)
            and v.uncertainty_percent < 10.0]
    f = _common_factor(logs) if force_inputs else None
    if f is None:
        return None
    return (f"the recalibration scaled the car: {', '.join(n for n, _, _ in logs)} all moved by x{f:.3f}; "
            + _scale_reading(f, force_inputs) + ": "
            + ("read parameter_mismatch here as either" if verdict == PARAMETER_MISMATCH
               else "the recalibration, not enough alone here, may be either"))


def beside_scale_note(moved: dict[str, tuple[float, float]], force_inputs: list[str]) -> str | None:
    """:func:`common_scale_note` for the constants a model with causes moved (``fit.moved_beside``:
    change %, 1σ %). Found from outside: a logged force 0.8 × true beside an x1 delay was the delay
    with five constants -18..-20 % "a parameter mismatch as well", without the word the same scale
    gets when it is the whole answer."""
    logs = [(n, math.log1p(c / 100.0), u / 100.0) for n, (c, u) in moved.items() if c > -100.0 and u < 10.0]
    f = _common_factor(logs) if force_inputs else None
    if f is None:
        return None
    return (f"those constants all moved by x{f:.3f}, one scale of the car: " + _scale_reading(f, force_inputs)
            + ", beside the causes as alone")


def _common_factor(logs: list[tuple[str, float, float]]) -> float | None:
    """The factor f all of ``logs`` (name, log factor, its 1σ) moved by, or None: at least
    ``COMMON_SCALE_MIN`` of them, off nominal by more than MOVED_PERCENT, each within 3σ of their
    mean plus a tenth of ln f or 1 %, whichever is more (:func:`common_scale_note`)."""
    if len(logs) < COMMON_SCALE_MIN:
        return None
    mean = float(np.mean([lf for _, lf, _ in logs]))
    if abs(mean) < math.log1p(MOVED_PERCENT / 100.0):
        return None
    if any(abs(lf - mean) > 3.0 * sd + max(0.01, 0.1 * abs(mean)) for _, lf, sd in logs):
        return None
    return math.exp(mean)


def _scale_reading(f: float, force_inputs: list[str]) -> str:
    return (f"that is what a gain of {1.0 / f:.3f} on {' and '.join(force_inputs)} does with the constants "
            "at nominal (the road's response depends only on the constants' ratios), so the data cannot "
            "tell a rescaled car from a force calibration error")


def believable(names: list[str], sigmas: float = IMPLAUSIBLE_SIGMAS) -> str:
    """The constants' ranges within ``sigmas`` of the prior: "0.3..3.38, ..." (factors of nominal)."""
    return ", ".join(f"{math.exp(-sigmas * PRIOR_LOG_SD[n]):.2g}..{math.exp(sigmas * PRIOR_LOG_SD[n]):.3g}"
                     for n in names)


def implausible_note(far: dict[str, float]) -> str:
    """The final model's constants beyond the prior's believable range (``fit.implausible``)."""
    needs = ", ".join(f"{n.replace('_', ' ')} at {f:.3g} × nominal" for n, f in far.items())
    return (f"the final model needs {needs}, beyond {IMPLAUSIBLE_SIGMAS:g} σ of the plausibility prior "
            f"({believable(list(far))} × nominal): read them as what this model needs to fit the data, "
            "not as measured values (an effect the library lacks, or constants the data do not pin "
            "down, e.g. a common scale of the body's mass, spring and damper)")


def moved_beside_note(moved: dict[str, tuple[float, float]]) -> str:
    """The constants the model with the causes moved from nominal (``fit.moved_beside``)."""
    what = ", ".join(f"{n.replace('_', ' ')} {c:+.1f} % (± {u:.1f} %)" for n, (c, u) in moved.items())
    return (f"beside the causes, the final model moves {what} from nominal: a parameter mismatch as "
            "well, or what the causes' fit needs of the constants (found from outside: a sensor delay "
            "beside a body 20 % heavier named the delay only)")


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


def remaining(structure: Structure, extended: PerOutput, reference: Reference | None,
              at_bound: list[str] | None = None) -> Remaining:
    """What the extended model leaves, in numbers and in words. ``at_bound``: the final model's
    constants at the bound of their refit range (the explanation needs one the data push past
    what the range allows: the model is not the data's, even where its residual looks clean)."""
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
    if at_bound:
        parts.append("it needs " + ", ".join(n.replace("_", " ") for n in at_bound)
                     + " at the bound of the refit range (" + factor_ranges(at_bound) + " × nominal)")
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
