"""Step 4a of the diagnosis: forward selection of several causes at once.

The best candidate that is significant and determined against the recalibration is kept. Every
other candidate that alone showed any sign of itself is then fitted *on top of* the kept ones (all
jointly, :func:`fit.fit_addition`) and scored against the model with the kept ones only; the best
that passes joins them. This repeats until none passes or ``choose.MAX_CAUSES`` are kept.

A sign of itself: significant alone, or alone it lowered the criterion at all, or the residual
power by ``MIN_IMPROVEMENT``. Effects with none of these are not tried on top (each trial costs a
joint fit), except one with a ``level_constant``: its sign alone can be hidden by the level the
recalibration left (speed-dependent tire damping under a bump stop: the tire damping stayed near
nominal, where the speed shape has no gradient; alone it lowered nothing, on top, with the level
scanned, it removed 30-43 % of what the stop left; the sweep had missed it in 10 of 10 records).
The joint fit on top starts from the kept model with the new effect null, so a trial never fits
worse than the kept model, and weighs the prior against the kept model's residual
(fit.fit_addition); the kept model is refit the same way before every round (:func:`_refined`).

The test on top is the single effects' test (significant, size determined), a model that
stays physical (:func:`fit.unphysical`: an addition after which a mass or a spring must leave the
plausibility prior's 2σ, pinned there by the data, is not kept, while the kept model did not need
that; found on the Quanser rig, run3 → run1: the actuator's sign and a dry friction keep every
constant inside, a 6 ms lag on top of them needs the wheel at 0.44 × its mass, beyond the 0.444 of
2σ, and session 11's three causes, with a body sensor scale, 0.443 ×; the whole answer was then
`unexplained`), and for a
candidate that was *not* significant alone also ``MASKED_RATIO``: it must remove at least a fifth
of the residual power the kept effects leave. Why: a weaker effect hidden under a stronger one
(a tire warm-up under a 15 ms sensor delay, a progressive tire under an asymmetric damper) is
there all along and shows once the stronger one is modelled (it then removed 35-85 % of what was
left in the pairs of the sweep), whereas an effect that could not stand alone and only trims the
kept model's misfit by a few percent is more likely absorbing that misfit (a sensor delay on top
of a bump stop removed 13 % where the truth had speed-dependent damping; it is not named).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import choose, fit, score
from tire_start_ros.analysis.diagnosis.result import Candidate, Kept, Recalibration
from tire_start_ros.analysis.effects import Combination, Effect, combined

# A candidate that was not significant alone joins on top only if it leaves at most this share of
# the kept model's residual power (module docstring).
MASKED_RATIO = 0.8
FIT_ERRORS = (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError)


def forward(
    prob: fit.Problem,
    val: score.Validation,
    candidates: list[Candidate],
    fitted: dict[str, tuple[Effect, fit.Model, np.ndarray]],
    recal: Recalibration,
    notes: list[str],
    progress: Callable[[float], None],
    forms: Callable[[Effect], list[tuple[Effect, fit.Model]]] | None = None,
) -> tuple[list[Kept], fit.Model | None, np.ndarray | None]:
    """(the kept effects, the model with all of them, its validation outputs); ([], None, None)
    when no candidate passes. ``candidates`` must be ranked (:func:`choose.rank`). ``forms``: an
    effect's other forms (Effect.variants) with each one's own fit, tried in the joint model
    (:func:`_other_forms`)."""
    eligible = [c for c in candidates if c.significant and c.determined and c.effect in fitted]
    if not eligible:
        return [], None, None
    first = eligible[0]
    _, model, y = fitted[first.effect]
    crit, power = first.criterion, val.power(val.residuals(y))
    deltas = {first.effect: first.delta_criterion}
    alone = {c.effect: c.significant for c in candidates}
    pool = [c.effect for c in candidates if c.effect != first.effect and c.effect in fitted
            and (_shows(c) or fitted[c.effect][0].level_constant is not None)]
    refused: dict[str, tuple[str, dict[str, float]]] = {}  # additions that passed but need another car
    while pool and len(deltas) < choose.MAX_CAUSES:
        model, y, crit, power = _refined(prob, val, model, y, crit, power, notes)
        physical = not fit.unphysical(prob, model)
        best = None
        for k, eff_id in enumerate(pool):
            progress(k / len(pool))
            eff, single, _ = fitted[eff_id]
            try:
                m = fit.fit_addition(prob, model, single, eff)
                y_m, e_m, c_m, delta, ratio = _trial(val, m, crit, power)
            except FIT_ERRORS as exc:
                notes.append(f"{eff_id} on top of {model.name} skipped: {exc}")
                continue
            z = _parts(prob, m)[-1].departure_z
            passes = (choose.significant(delta, ratio) and choose.determined(z)
                      and (alone[eff_id] or ratio <= MASKED_RATIO))
            needs = fit.unphysical(prob, m) if passes and physical else {}
            if needs:
                refused[eff_id] = (model.name, needs)
            elif passes and (best is None or delta < best[0]):
                best = (delta, eff_id, m, y_m, c_m, val.power(e_m))
        if best is None:
            break
        refused.pop(best[1], None)
        delta, eff_id, model, y, crit, power = best
        deltas[eff_id] = delta
        pool.remove(eff_id)
    progress(1.0)
    for eff_id, (below, needs) in refused.items():
        notes.append(_refused_note(eff_id, below, needs))
    if forms is not None:
        model, y, crit, power = _other_forms(prob, val, model, y, crit, power, forms, notes)
    model, y = _backward(prob, val, model, y, crit, power, notes)
    kept = _parts(prob, model)
    for k in kept:
        k.delta_criterion = deltas[k.effect]
    return kept, model, y


def _other_forms(prob: fit.Problem, val: score.Validation, model: fit.Model, y: np.ndarray, crit: float,
                 power: float, forms: Callable[[Effect], list[tuple[Effect, fit.Model]]],
                 notes: list[str]) -> tuple[fit.Model, np.ndarray, float, float]:
    """Each kept effect of a joint model in its other forms, refit with the others
    (:func:`fit.fit_form`); a form replaces the kept one when it passes the test an addition
    passes (significant, its parameters beyond the kept form's determined, physical). Alone, an
    effect's form was chosen against the recalibration (run._best_variant), where a second cause's
    misfit can hide what the form adds. Found from outside: x1 alone 10 ms late beside an
    asymmetric damper got one common delay of 8.77 ms, the per-output form not tried again once the
    damper was kept."""
    if not isinstance(model.effect, Combination):
        return model, y, crit, power
    physical = not fit.unphysical(prob, model)
    j = 0
    while j < len(_effects(model)):
        kept_form = _effects(model)[j]
        for other, single in forms(kept_form):
            try:
                m = fit.fit_form(prob, model, j, single, other)
                if m is None:
                    continue
                y_m, e_m, c_m, delta, ratio = _trial(val, m, crit, power)
            except FIT_ERRORS as exc:
                notes.append(f"{other.id} in its {other.variant} form with {model.name} skipped: {exc}")
                continue
            part = _parts(prob, m)[j]
            z = extra_departure(other, prob.fit, part.params, part.uncertainty,
                                {q.name for q in kept_form.parameters(prob.fit)})
            if not (choose.significant(delta, ratio) and choose.determined(z)):
                continue
            if physical and fit.unphysical(prob, m):
                continue
            notes.append(f"{other.id} in its {other.variant.replace('_', '-')} form: with "
                         f"{' + '.join(e.id for e in _effects(m) if e is not other)} kept, it lowers the "
                         f"criterion by {-delta:.1f} against the {kept_form.variant or 'common'} form")
            model, y, crit, power = m, y_m, c_m, val.power(e_m)
            break
        j += 1
    return model, y, crit, power


def extra_departure(form: Effect, data: Dataset, params: dict[str, float], uncertainty: dict[str, float],
                    known: set[str]) -> float:
    """How many σ ``form``'s magnitude parameters beyond ``known`` (those of the form it would
    replace) stand from their null: what a later form adds must be determined (0 without a finite σ)."""
    null = dict(zip((q.name for q in form.parameters(data)), form.null(data), strict=True))
    return max((abs(params[q.name] - float(null[q.name])) / uncertainty[q.name] for q in form.parameters(data)
                if q.magnitude and q.name not in known and math.isfinite(uncertainty.get(q.name, math.nan))
                and uncertainty[q.name] > 0.0), default=0.0)


def _trial(val: score.Validation, m: fit.Model, crit: float, power: float
           ) -> tuple[np.ndarray, score.Residuals, float, float, float]:
    """m's validation outputs and residual, its criterion, the criterion's change against ``crit``
    and its residual power as a share of ``power``."""
    y_m, e_m = val.simulate(m)
    c_m = val.criterion(e_m, m.k, m.x)
    return y_m, e_m, c_m, c_m - crit, val.power(e_m) / max(power, 1e-300)


def _backward(prob: fit.Problem, val: score.Validation, model: fit.Model, y: np.ndarray, crit: float,
              power: float, notes: list[str]) -> tuple[fit.Model, np.ndarray]:
    """The kept effects checked again in the final joint model: one whose size the joint fit no
    longer tells from none (``choose.determined``) and without which the criterion rises by less than
    ``choose.SIGNIFICANCE`` (the model of the others with the kept constants, not refit: an upper
    bound of what a refit gives) is dropped, and the others are refit. Found from outside: a lift-off
    with a 4 ms delay was headlined ``progressive_stiffness``, kept first alone, whose size in the final
    model with the lift-off and the delay was 1.9 σ from none."""
    while isinstance(model.effect, Combination):
        parts = _parts(prob, model)
        weak = [(j, k) for j, k in enumerate(parts) if not choose.determined(k.departure_z)]
        dropped = None
        for j, k in weak:
            without = _without(prob, model, j)
            y_w, e_w = val.simulate(without)
            c_w = val.criterion(e_w, without.k, without.x)
            if c_w - crit < choose.SIGNIFICANCE and (dropped is None or c_w < dropped[0]):
                dropped = (c_w, k, without, y_w, e_w)
        if dropped is None:
            break
        c_w, k, without, y_w, e_w = dropped
        rise = c_w - crit
        others = " + ".join(e.id for e in _effects(without))
        change = (f"is {-rise:.1f} lower" if rise < 0 else
                  f"rises by only {rise:.1f} (less than {choose.SIGNIFICANCE:g})")
        notes.append(f"{k.effect} dropped from the causes: in the joint model with {others} its size is "
                     f"{k.departure_z:.1f} σ from none, and without it the criterion {change}")
        model, y, crit, power = _refined(prob, val, without, y_w, c_w, val.power(e_w), notes)
    return model, y


def _refused_note(eff_id: str, kept: str, needs: dict[str, float]) -> str:
    what = ", ".join(f"{n.replace('_', ' ')} at {f:.3g} × nominal" for n, f in needs.items())
    return (f"{eff_id} on top of {kept} passed the test but needs {what}, outside "
            f"{fit.UNPHYSICAL_SIGMAS:g} σ of the plausibility prior and pinned there by the data: "
            "not kept (the causes kept do not need another car)")


def _effects(m: fit.Model) -> tuple[Effect, ...]:
    return m.effect.effects if isinstance(m.effect, Combination) else (m.effect,)


def _without(prob: fit.Problem, m: fit.Model, j: int) -> fit.Model:
    """m's model of its effects but the j-th, with m's constants, offsets and other parameters."""
    effects = _effects(m)
    first = prob.first_effect_index
    sizes = [len(e.parameters(prob.fit)) for e in effects]
    starts = np.cumsum([0, *sizes])
    keep = [i for i in range(len(effects)) if i != j]
    rows = np.concatenate([np.arange(first), *[first + np.arange(starts[i], starts[i + 1]) for i in keep]])
    x = m.x[rows]
    cov = m.cov[np.ix_(rows, rows)] if m.cov is not None else None  # the others' marginal covariance
    parts = [m.ctx["parts"][i] for i in keep]
    if len(keep) == 1:
        eff, ctx = effects[keep[0]], parts[0]
    else:
        eff = combined([effects[i] for i in keep])
        ctx = {"parts": parts}
    return fit.Model(eff.id, eff, x, m.k - sizes[j], ctx, cov)


def _shows(c: Candidate) -> bool:
    """Any sign of the effect alone: significant, or a lower criterion, or less residual power."""
    return bool(c.significant or c.delta_criterion < 0
                or c.residual_power_ratio <= 1.0 - choose.MIN_IMPROVEMENT)


def _refined(prob: fit.Problem, val: score.Validation, model: fit.Model, y: np.ndarray, crit: float,
             power: float, notes: list[str]) -> tuple[fit.Model, np.ndarray, float, float]:
    """The kept model refit once more (fit.refine) when that lowers its criterion: the trials on top
    are measured against it (without, every effect on top of a bump stop trimmed 11-15 %)."""
    try:
        r = fit.refine(prob, model)
        y_r, e_r = val.simulate(r)
    except FIT_ERRORS as exc:
        notes.append(f"{model.name} not refined: {exc}")
        return model, y, crit, power
    c_r = val.criterion(e_r, r.k, r.x)
    return (r, y_r, c_r, val.power(e_r)) if c_r < crit else (model, y, crit, power)


def _parts(prob: fit.Problem, m: fit.Model) -> list[Kept]:
    """Each effect of m with its parameters and 1σ from m's (joint) fit."""
    theta, unc = fit.effect_estimates(prob, m)
    cov = fit.effect_covariance(prob, m)
    effects = m.effect.effects if isinstance(m.effect, Combination) else (m.effect,)
    out, j = [], 0
    for e in effects:
        ps = e.parameters(prob.fit)
        th = np.asarray(theta[j : j + len(ps)], float)
        block = None if cov is None else cov[j : j + len(ps), j : j + len(ps)]
        prefix = f"{e.id}." if len(effects) > 1 else ""
        u = {q.name: unc.get(prefix + q.name, float("nan")) for q in ps}
        out.append(Kept(
            effect=e.id,
            params={q.name: float(v) for q, v in zip(ps, th, strict=True)},
            uncertainty=u,
            units={q.name: q.unit for q in ps},
            describe=score.describe(e, prob.fit, th),
            departure_z=score.departure_z(e, prob.fit, th, u, block),
            delta_criterion=float("nan"),
        ))
        j += len(ps)
    return out
