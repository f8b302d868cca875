"""``diagnose()``: the steps of the diagnosis in order (prepare, reference, fit, score, select, choose)."""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import blackbox, choose, fit, prepare, score, select, transients
from tire_start_ros.analysis.diagnosis.result import (
    Baseline,
    Candidate,
    Diagnosis,
    Extended,
    InputHold,
    Kept,
    Recalibration,
    ResidualAnalysis,
)
from tire_start_ros.analysis.effects import EFFECTS, Effect, get_effect
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import FIRST_ORDER, MIDPOINT, ZERO_ORDER
from tire_start_ros.tire.parameters import WarmupParams

Progress = Callable[[str, float], None]


# The final model this many points below the seed model on the validation data: the fit and
# validation records disagree (found from outside: a delayed fit bag validated on an undelayed one
# was called `none` beside a final x1 of -0.5 %, with no word that the two differ).
DISAGREE_POINTS = 10.0
# A named sensor delay within this many samples of minus half a sample is taken as what held
# inputs make of inputs sampled at points (to first order in dt they are the same model; second-
# order terms and noise moved it up to 0.21 samples in the records that found it: assumption).
HALF_SAMPLE_TOLERANCE = 0.25
# For a `none`: an output's offset alone costing the seed model this many points of fit is noted.
OFFSET_NOTE_POINTS = 10.0


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """OpenBLAS on one thread while diagnosing, restored afterwards.

    The model's matrices are 4x4 to 7x7: BLAS worker threads only add overhead (2-3x slower here),
    as tire_start_ros.cli.main says. Best effort through ctypes on the OpenBLAS builds bundled with
    numpy and scipy; a no-op where they are not found.
    """
    restore = []
    for mod in (np, importlib.import_module("scipy")):
        libdir = Path(mod.__file__).resolve().parent.parent / f"{mod.__name__}.libs"
        for lib in sorted(libdir.glob("*openblas*.so*")) if libdir.is_dir() else []:
            try:
                handle = ctypes.CDLL(str(lib))
            except OSError:
                continue
            for stem in (
                "scipy_openblas_{}_num_threads64_",
                "scipy_openblas_{}_num_threads",
                "openblas_{}_num_threads",
            ):
                getter = getattr(handle, stem.format("get"), None)
                setter = getattr(handle, stem.format("set"), None)
                if getter is not None and setter is not None:
                    n = int(getter())
                    setter(1)
                    restore.append((setter, n))
                    break
    try:
        yield
    finally:
        for setter, n in restore:
            setter(n)


def diagnose(
    fit_data: Dataset,
    params: QuarterCarParams,
    validate: Dataset | None = None,
    progress: Progress | None = None,
    *,
    warmup: WarmupParams | None = None,
    soak_hours: float | None = None,
) -> Diagnosis:
    """How far the seed's model is from the measurements, which effect explains it, the gain.

    ``warmup``/``soak_hours``, when given, replace the data's own (:attr:`Dataset.warmup`,
    :attr:`Dataset.soak_hours`): the warm-up settings the effects simulate the tire with.
    """
    if warmup is not None or soak_hours is not None:
        fit_data = _with_settings(fit_data, warmup, soak_hours)
        validate = None if validate is None else _with_settings(validate, warmup, soak_hours)
    with single_thread_blas():
        return _diagnose(fit_data, params, validate, progress or (lambda stage, fraction: None))


def _close_runner_up(candidates: list[Candidate], kept: list) -> str | None:
    """A note when the next candidate explains the data almost as well as the first cause: its
    criterion within choose.SIGNIFICANCE of it (found from outside: a force with its sign reversed
    and both sensors reversed fit within 3.6 of each other, and one was named without a word)."""
    if not kept:
        return None
    first = next((c for c in candidates if c.effect == kept[0].effect), None)
    others = [c for c in candidates if c.effect != kept[0].effect and c.significant and c.determined]
    if first is None or not others:
        return None
    runner = min(others, key=lambda c: c.delta_criterion)
    gap = runner.delta_criterion - first.delta_criterion
    if gap >= choose.SIGNIFICANCE:
        return None
    return (f"{runner.effect} explains the data almost as well as {first.effect} (criterion only "
            f"{gap:.1f} higher, less than the {choose.SIGNIFICANCE:g} that counts as evidence): the data "
            f"barely tell them apart; {first.effect} is named as the better, not as the certain one")


@dataclass
class _Front:
    """The steps before the candidates, on one preparation of the data (one input hold)."""

    prep: prepare.Prepared
    prob: fit.Problem
    val: score.Validation
    y_nom: np.ndarray
    baseline: Baseline
    residual_analysis: ResidualAnalysis
    nominal_offsets: fit.Model
    recal_model: fit.Model
    recal: Recalibration
    y_rec: np.ndarray
    e_rec: score.Residuals
    nominal_fit: dict[str, float]  # fit % of the nominal constants with the outputs' offsets
    fits: dict[str, fit.Model | Exception] = field(default_factory=dict)

    def fit_candidate(self, eff: Effect) -> fit.Model:
        """``fit.fit_candidate`` of ``eff`` on this recalibration, computed once: the hold
        comparison and the candidates both fit the sensor delay, with the same arguments."""
        key = f"{eff.id}/{eff.variant}" if eff.variant else eff.id
        hit = self.fits.get(key)
        if hit is None:
            try:
                hit = fit.fit_candidate(self.prob, eff, self.recal_model, self.nominal_offsets)
            except _FIT_ERRORS as exc:
                hit = exc
            self.fits[key] = hit
        if isinstance(hit, Exception):
            raise hit
        return hit


_FIT_ERRORS = select.FIT_ERRORS


def _front(prep: prepare.Prepared, params: QuarterCarParams, report: Callable[[str, float], None]) -> _Front:
    """Baseline and recalibration of ``prep``."""
    prob = fit.Problem(params, prep.fit, prep.outputs, prep.windows)
    val = score.Validation(prob, prep)
    report("baseline", 0.03)
    y_nom, e_nom = val.simulate(fit.nominal_model(prob))
    baseline, residual_analysis = val.baseline(y_nom, e_nom)
    report("recalibrating the six constants", 0.05)
    nom_off, recal_model = fit.recalibrate(prob)
    recal, y_rec, e_rec, nominal_fit = score.recalibration(val, params, recal_model, nom_off)
    return _Front(prep, prob, val, y_nom, baseline, residual_analysis, nom_off, recal_model, recal, y_rec,
                  e_rec, nominal_fit)


def _hold_score(front: _Front, common: score.Validation) -> float:
    """The validation criterion (with ``common``'s effective sizes and prior, so that two holds
    compare) of the better of the recalibrated model and it with a sensor delay fitted.

    The delay is free because a held input is, to first order in dt, the linear one half a sample
    late: without it, point-sampled data with a true lag of half a sample or more would look held
    (measured: a lag of 5 ms at 500 Hz was then fitted as 3.99 ms); with it the two holds differ by
    their second-order terms, which the data decide."""
    recal = front.recal_model
    best = common.criterion(front.e_rec, recal.k, recal.x)
    delay = get_effect("sensor_delay")
    if delay.unavailable(front.prep.fit) or delay.unavailable(front.prep.record):
        return best
    try:
        m = front.fit_candidate(delay)
        _, e = front.val.simulate(m)
    except _FIT_ERRORS:
        return best
    return min(best, common.criterion(e, m.k, m.x))


def _best_variant(front: _Front, eff: Effect, first: tuple[fit.Model, np.ndarray, Candidate],
                  recal: Recalibration, rec_power: float) -> tuple[Effect, fit.Model, np.ndarray, Candidate]:
    """The effect's candidate: its first form (``first``: model, validation outputs, scored
    candidate), or a later one of :meth:`Effect.variants` that passes against it the test an added
    effect passes (criterion lower by ``choose.SIGNIFICANCE``, residual power by
    ``choose.MIN_IMPROVEMENT``, and its parameters beyond the first form's determined)."""
    m, y, cand = first
    best = (eff, m, y, cand)
    power = cand.residual_power_ratio
    for other in eff.variants(front.prep.fit)[1:]:
        try:
            m_v = front.fit_candidate(other)
            y_v, e_v = front.val.simulate(m_v)
        except _FIT_ERRORS:
            continue
        c_v = score.candidate(other, front.val, m_v, y_v, e_v, recal, rec_power)
        z = select.extra_departure(other, front.prep.fit, c_v.params, c_v.uncertainty, set(cand.params))
        ratio = c_v.residual_power_ratio / max(power, 1e-300)
        if choose.significant(c_v.criterion - best[3].criterion, ratio) and choose.determined(z):
            best, power = (other, m_v, y_v, c_v), c_v.residual_power_ratio
    return best


def _other_forms(front: _Front, eff: Effect) -> list[tuple[Effect, fit.Model]]:
    """``eff``'s other forms with each one's own fit (cached on ``front``), for the joint model."""
    out = []
    for other in eff.variants(front.prep.fit)[1:]:
        try:
            out.append((other, front.fit_candidate(other)))
        except _FIT_ERRORS:
            continue
    return out


def _gains_on_fit_data(prob: fit.Problem, base: fit.Model,
                       single: tuple[Effect, fit.Model, np.ndarray]) -> bool:
    """Whether the effect, added to ``base`` (the final model, or the recalibration when nothing
    is named), leaves at least ``choose.MIN_IMPROVEMENT`` less simulation error on the fit data:
    a transient worth a note explains part of what the named causes leave where it can be seen
    (beside a bump stop or dry friction, a flat spot that fades at once gained nothing there)."""
    eff, alone, _ = single
    try:
        m = alone if base.effect is None else fit.fit_addition(prob, base, alone, eff)
    except _FIT_ERRORS:
        return False
    return _fit_error(prob, m) <= (1.0 - choose.MIN_IMPROVEMENT) * _fit_error(prob, base)


def _offset_note(prob: fit.Problem, nominal_offsets: fit.Model, seed_fit: dict[str, float],
                 nominal_fit: dict[str, float]) -> str | None:
    """For a `none`: say so where an output's zero offset alone costs the seed model
    OFFSET_NOTE_POINTS or more of fit: every model fits the offsets as nuisance parameters, so an
    offset is no cause (beside a named effect the mean may be the effect's, as a bump stop's; found
    from outside: x2 0.3 × its RMS off, the seed model at 73 %, the nominal constants with the
    offset at 98.6 %)."""
    parts = []
    for j, o in enumerate(prob.outputs):
        seed, with_offset = seed_fit.get(o, math.nan), nominal_fit.get(o, math.nan)
        if math.isfinite(seed) and math.isfinite(with_offset) and with_offset - seed >= OFFSET_NOTE_POINTS:
            offset = float(nominal_offsets.x[6 + j] * prob.scale[o])
            parts.append(f"{o} {1e3 * offset:+.3g} mm (the seed model's fit {seed:.1f} %, "
                         f"{with_offset:.1f} % with it)")
    if not parts:
        return None
    return ("the measurements are offset: " + "; ".join(parts) + ". Every model fits one offset per output "
            "as a nuisance parameter, so a sensor's zero offset is not named as a cause")


def _fit_error(prob: fit.Problem, m: fit.Model) -> float:
    """Sum of the squared scaled simulation errors of m on the fit data (no prior rows)."""
    return float(np.sum(prob.residual(m, m.x)[: prob.n_out * prob.n_rows] ** 2))


def _ambiguous_hold_note(kept: list, prep: prepare.Prepared, delta: float) -> str | None:
    """A named delay when the data barely tell the two holds apart: it is then known only up to
    about the half sample by which they differ (found: a 5 ms lag of point-sampled data at 500 Hz
    fitted 3.99 ms with the inputs held, 5.00 ms linear, criteria 6 apart)."""
    delay = next((k for k in kept if k.effect == "sensor_delay"), None)
    if delay is None or abs(delta) >= choose.SIGNIFICANCE or prep.hold == MIDPOINT:
        return None
    linear = prep.hold == FIRST_ORDER
    taken = "linear between samples" if linear else "held"
    # half the inputs' own sample, in ms (found from outside: 1 kHz inputs under 300 Hz outputs
    # gave the other way with half the outputs' sample)
    shift = 0.5e3 * (prep.input_dt or prep.source_dt) * (-1.0 if linear else 1.0)
    taus = [1e3 * t for t in _cause_delays(delay)]  # ms: one, or each output's own

    def said(offset: float) -> str:
        ms = [f"{t + offset:.2f} ms" for t in taus]
        return ms[0] if len(ms) == 1 else f"x1 {ms[0]} and x2 {ms[1]}"

    return (f"the data barely tell held inputs from inputs sampled at points (criteria {abs(delta):.1f} "
            f"apart): the delay is {said(0.0)} with the inputs {taken}, about {said(shift)} the other way "
            "(half a sample)")


def _cause_delays(cause: Kept) -> tuple[float, ...]:
    """A kept ``sensor_delay``'s delay (s): (τ,) for the common form, (τ1, τ2) = τ ∓ Δ/2 for the
    form with a delay of each output's own."""
    delay = float(cause.params["delay"])
    if "delay_difference" not in cause.params:
        return (delay,)
    half = 0.5 * float(cause.params["delay_difference"])
    return delay - half, delay + half


def _named_delays(answer: Diagnosis) -> tuple[float, float] | None:
    """The named sensor delay (s) of x1 and of x2 (the same for a common delay), None when none
    is named."""
    kept = getattr(answer.detail, "causes", None) or []
    cause = next((k for k in kept if k.effect == "sensor_delay"), None)
    if cause is None or "delay" not in cause.params:
        return None
    taus = _cause_delays(cause)
    return taus[0], taus[-1]


def _half_sample_delay(answer: Diagnosis, dt: float) -> float | None:
    """The named sensor delay (s) when it is minus half a sample, within a quarter of one
    (``HALF_SAMPLE_TOLERANCE``): what inputs sampled at points look like when held, to first order
    in dt, rather than a lag of the sensors; None otherwise. With a delay of each output's own,
    that of an output which is so: the midpoint hold is the held model with both outputs half a
    sample early, so under it that output has no delay of its own (found: x1 8 ms late of smooth
    inputs at 250 Hz, held, x1 6.0 and x2 −2.1 ms)."""
    delays = _named_delays(answer)
    return next((tau for tau in delays or () if abs(tau + 0.5 * dt) <= HALF_SAMPLE_TOLERANCE * dt), None)


def _delay_words(answer: Diagnosis, tau: float) -> str:
    """``a sensor delay of -0.98 ms`` (on x2, when the outputs' delays differ)."""
    delays = _named_delays(answer) or (tau, tau)
    which = "" if delays[0] == delays[1] else f" on {'x1' if delays[0] == tau else 'x2'}"
    return f"a sensor delay of {1e3 * tau:.2f} ms{which}"


def _hold_note(hold: InputHold, half_sample: bool, held_causes: list[str] | None = None,
               linear_causes: list[str] | None = None, held_delay: str | None = None,
               half_of: str = "half a sample") -> str | None:
    """Say which hold was taken when the linear one was tried with the causes, and why it was tried.
    ``held_causes``, ``linear_causes``: each pass's causes; where they differ and the held inputs
    stay for the fit data's error, the note names both (found: an outside bump stop whose linear
    pass dropped the stop, so its fit-data error was higher; "the records disagree" was not it).
    ``held_delay``: the held pass's delay of minus half a sample that led to the midpoint hold, in
    words (:func:`_delay_words`); ``half_of``: of which sample (the grid's, or the inputs' own where
    they were logged faster)."""
    with_causes = hold.delta_criterion_with_causes
    if with_causes is None:
        return None
    first = hold.delta_criterion_first_order
    recal = (f"{-first:.1f} lower" if first < 0.0 else f"{first:.1f} higher") + " for the recalibrated model"
    final = f"{-with_causes:.1f} lower" if with_causes < 0.0 else f"{with_causes:.1f} higher"
    half = ""
    if half_sample and held_delay is not None:
        half = (f"held over each step, the model needed {held_delay}, minus "
                f"{half_of}: how inputs sampled at points look held, and how inputs stamped half a "
                "sample late look (the data cannot tell the two apart), so that half sample is taken as "
                "the hold, not as a cause")
    if hold.hold == FIRST_ORDER:
        than = " than with the inputs held over the half steps around each sample" if half else ""
        return (f"inputs taken as linear between their samples (first-order hold: a logger that sampled "
                f"smooth signals at points), not held over each step: the criterion is {recal} (a "
                f"sensor delay free under both) and {-with_causes:.1f} lower for the final model{than}"
                + (f"; {half}" if half else "; every model here is simulated so (held, such inputs show "
                   "as a sensor delay of about minus half a sample)"))
    differ = (held_causes is not None and linear_causes is not None and held_causes != linear_causes)
    this = "midpoint" if hold.hold == MIDPOINT else "held"
    names = (f"the two holds name different causes ({this}: {', '.join(held_causes or []) or 'none'}; "
             f"linear: {', '.join(linear_causes or []) or 'none'}), and the linear one fits the fit data "
             "worse") if differ else "the fit and validation data do not agree on it"
    if hold.hold == MIDPOINT:
        why = (f"taken as linear between samples the criterion is {final}"
               + (f", yet its error on the fit data is not lower: {names}" if with_causes < 0.0 else ""))
        return (f"inputs taken as samples at points, each held over the half steps either side of its stamp "
                f"(the midpoint rule: for smooth signals half the error of linear interpolation): {half}; "
                f"{why}")
    if first < -choose.SIGNIFICANCE:
        tried = ""
    else:
        tried = (" (tried because a sensor delay was named and the recalibrations are less than "
                 f"{choose.SIGNIFICANCE:g} apart: such inputs, held, look like a delay)")
    if with_causes >= -choose.SIGNIFICANCE:
        why = f"with the causes it is {final}, not lower by the {choose.SIGNIFICANCE:g} that counts"
    else:
        why = (f"with the causes it is {-with_causes:.1f} lower too, yet its error on the fit data is not "
               f"lower: {names}")
    # "but" only where the recalibrated model's criterion was lower (found from outside: "0.0 higher
    # for the recalibrated model, but with the causes it is 0.0 higher" read as a contradiction)
    return (f"inputs held over each step (the convention): taken as linear between samples{tried} the "
            f"criterion was {recal}, {'but' if first < 0.0 else 'and'} {why}")


def _with_settings(d: Dataset, warmup: WarmupParams | None, soak_hours: float | None) -> Dataset:
    return replace(d, notes=list(d.notes), warmup=d.warmup if warmup is None else warmup,
                   soak_hours=d.soak_hours if soak_hours is None else float(soak_hours))


def _diagnose(
    data: Dataset, params: QuarterCarParams, validate: Dataset | None, progress: Progress
) -> Diagnosis:
    def report(stage: str, frac: float) -> None:
        progress(stage, float(min(max(frac, 0.0), 1.0)))

    report("checking data", 0.0)
    prep = prepare.prepare(data, params, validate, lambda d, outs: fit.quick_mode_hz(params, d, outs))
    held = _front(prep, params, report)
    report("input hold", 0.12)
    linear = _front(prepare.with_hold(prep, params, FIRST_ORDER), params, _silent)
    first_delta = _hold_score(linear, held.val) - _hold_score(held, held.val)
    answer, (e, m) = _explain(held, params, report, first_delta)
    hold = InputHold(ZERO_ORDER, first_delta, None)
    # The linear hold with the causes too: when it looks better for the recalibrated model, or when
    # the recalibrations cannot tell the holds apart and the held answer is what point-sampled
    # inputs, held, look like: a sensor delay (about minus half a source sample, or hidden by an
    # effect the recalibration lacks), or constants off with no effect named. Found: an RK4
    # lift-off at 200 Hz named `sensor_delay` -2.5 ms and `tire_liftoff`, the recalibrations 4-8
    # apart; an outside simulator's clean, coloured-noise and friction records named a delay of
    # -dt/2 within 0.2 samples; its clean 2 kHz records were `parameter_mismatch` (body mass,
    # spring and damper -12 %, criteria 8.5 apart): `none` with the inputs linear.
    named = answer.causes
    tau = _half_sample_delay(answer, prep.source_dt) if "sensor_delay" in named else None
    half_of = "half a sample"
    input_dt = prep.input_dt
    if tau is None and "sensor_delay" in named and input_dt:
        # Inputs logged faster than the grid are held from their own stamps: sampled at points, they
        # lag half their own sample (found from outside: 1 kHz inputs under 200 Hz outputs, clean
        # records named a delay of -0.5 ms); the midpoint hold takes their values at the grid instants.
        tau = _half_sample_delay(answer, input_dt)
        half_of = f"half the inputs' own sample ({1e3 * input_dt:.3g} ms: logged faster than the outputs)"
    half_sample = tau is not None
    held_delay = _delay_words(answer, tau) if tau is not None else None
    looks_like_hold = answer.cause != "none" and (not named or "sensor_delay" in named)
    ambiguous = abs(first_delta) < choose.SIGNIFICANCE and looks_like_hold
    base = held
    if half_sample:
        # Held, the model needed minus half a sample of delay: the midpoint hold is that model with
        # the half sample as the convention instead of a cause, one parameter fewer. Inputs sampled
        # at points of smooth signals look so (the midpoint rule, half the linear hold's error);
        # so do inputs stamped half a sample late, and the data cannot tell the two apart. Found
        # from outside (session 22): an RK4 simulator's AR(1)-noise record and a 0.7 force gain
        # with no road were named `sensor_delay` -0.95 and -0.98 ms at 500 Hz.
        base = _front(prepare.with_hold(prep, params, MIDPOINT), params, _silent)
        answer, (e, m) = _explain(base, params, _silent, first_delta)
        hold = InputHold(MIDPOINT, first_delta, None)
    held_causes = linear_causes = None
    if first_delta < -choose.SIGNIFICANCE or ambiguous or half_sample:
        other, (e_lin, m_lin) = _explain(linear, params, _silent, first_delta)
        held_causes, linear_causes = list(answer.causes), list(other.causes)
        with_causes = held.val.criterion(e_lin, m_lin.k, m_lin.x) - held.val.criterion(e, m.k, m.x)
        hold.delta_criterion_with_causes = with_causes
        # The held inputs, the convention, win unless the linear hold is lower by SIGNIFICANCE; the
        # midpoint hold, which is no convention, unless it is lower at all. And on the fit data too
        # (found: a delayed fit record validated on a clean one chose the linear hold by the
        # validation criterion alone, and hid that the two records disagree).
        lower = with_causes < (0.0 if half_sample else -choose.SIGNIFICANCE)
        if lower and _fit_error(linear.prob, m_lin) < _fit_error(base.prob, m):
            answer, hold.hold = other, FIRST_ORDER
    note = _hold_note(hold, half_sample, held_causes, linear_causes, held_delay, half_of)
    if note:
        answer.notes.insert(len(prep.notes), note)
    answer.input_hold = hold
    report("done", 1.0)
    return answer


def _silent(stage: str, frac: float) -> None:
    """The progress of a second pass, which the user's progress bar does not show."""


def _explain(front: _Front, params: QuarterCarParams, report: Callable[[str, float], None],
             hold_delta: float) -> tuple[Diagnosis, tuple[score.Residuals, fit.Model]]:
    """The diagnosis on one preparation (one input hold) from its recalibration on, and the final
    model with its validation residual (to compare two holds by)."""
    prep, prob, val = front.prep, front.prob, front.val
    baseline, residual_analysis = front.baseline, front.residual_analysis
    report("black-box reference", 0.13)
    ref = blackbox.reference(prep, val)
    recal_model, recal, y_rec, e_rec, y_nom = (front.recal_model, front.recal, front.y_rec, front.e_rec,
                                               front.y_nom)
    notes = list(prep.notes)
    if recal.at_bound:
        notes.append(score.at_bound_note(recal.at_bound))

    candidates: list[Candidate] = []
    fitted: dict[str, tuple[Effect, fit.Model, np.ndarray]] = {}
    usable = []
    for eff in EFFECTS:
        why = eff.unavailable(prep.fit) or eff.unavailable(prep.record)
        if why:
            notes.append(why)
        else:
            usable.append(eff)
    rec_power = val.power(e_rec)
    for k, eff in enumerate(usable):
        report(f"fitting {eff.id}", 0.15 + 0.6 * k / max(len(usable), 1))
        try:
            m = front.fit_candidate(eff)
            y_c, e_c = val.simulate(m)
        except _FIT_ERRORS as exc:
            notes.append(f"{eff.id} skipped: {exc}")
            continue
        cand = score.candidate(eff, val, m, y_c, e_c, recal, rec_power)
        eff, m, y_c, cand = _best_variant(front, eff, (m, y_c, cand), recal, rec_power)
        fitted[eff.id] = (eff, m, y_c)
        candidates.append(cand)

    report("choosing", 0.75)
    choose.rank(candidates)
    kept, model, y_ext = select.forward(prob, val, candidates, fitted, recal, notes,
                                        lambda f: report("testing effects together", 0.75 + 0.2 * f),
                                        lambda eff: _other_forms(front, eff))
    recal_structure = val.structure(e_rec)
    trimmed = None
    if kept and recal_structure.left:
        share = choose.explained_share(val.input_related(e_rec), val.input_related(val.residuals(y_ext)))
        if not math.isfinite(share):
            notes.append("the share of the structure the causes remove could not be measured (a residual "
                         "not finite, or a validation part too short): the causes are kept untested by it")
        elif not choose.explains(share):
            trimmed = (kept, share)
            kept, model, y_ext = [], None, None
    unphysical = None  # the causes, when their model needs a car that is not this one
    needs = fit.unphysical(prob, model) if kept and model is not None else {}
    if needs:
        unphysical = (kept, needs)
        kept, model, y_ext = [], None, None
    e_ext = val.residuals(y_ext if model is not None else y_rec)
    nominal_fit = front.nominal_fit
    cause, detail = choose.choose(candidates, kept, recal, baseline.structure, recal_structure,
                                  nominal_fit, trimmed, unphysical)
    if model is None:
        y_ext = y_rec
    e_final = e_ext  # the final model's (with no cause, the recalibration's): the holds compare these
    if cause == choose.NONE:  # the seed's model explains the data: it is the reported model too
        y_ext = y_nom  # (found: a `none` reported the recalibration's fit and "structure remains")
        e_ext = val.residuals(y_ext)
    offset_note = (_offset_note(prob, front.nominal_offsets, baseline.fit_percent, nominal_fit)
                   if cause == choose.NONE else None)
    if offset_note:
        notes.append(offset_note)
    recal_unexplained = cause == choose.UNEXPLAINED and bool(getattr(detail, "evidence", {}).get(
        "recalibration_significant"))
    if cause == choose.PARAMETER_MISMATCH or recal_unexplained:
        scaled = choose.common_scale_note(recal, [n for n in ("force", "actuator_force") if n in val.inputs],
                                          cause)
        if scaled:
            notes.append(scaled)
    residual_analysis.acf_extended = val.acf(e_ext)
    extended = Extended(
        effect="+".join(k.effect for k in kept) or cause,
        fit_percent=val.fit_percent(y_ext),
        whiteness_p=val.whiteness_p(e_ext),
        constants=(prob.params(model.x) if model is not None
                   else params if cause == choose.NONE else recal.params),
        at_bound=(fit.at_bound(prob, model) if model is not None
                  else [] if cause == choose.NONE else recal.at_bound),
        effect_params_at_bound=fit.effect_at_bound(prob, model) if model is not None else [],
    )
    far = fit.implausible(model if model is not None else recal_model, extended.at_bound)
    if far:
        notes.append(choose.implausible_note(far))
    beside = (fit.moved_beside(model, [*extended.at_bound, *far], choose.MOVED_NOTE_PERCENT, choose.MOVED_Z)
              if model is not None else {})
    if beside:
        notes.append(choose.moved_beside_note(beside))
        scaled = choose.beside_scale_note(beside, [n for n in ("force", "actuator_force") if n in val.inputs])
        if scaled:
            notes.append(scaled)
    if extended.effect_params_at_bound:
        notes.append("at the end of its range: " + ", ".join(extended.effect_params_at_bound)
                     + " (the fit would go on past it; the value is a bound of the true one, not an "
                     "estimate, and the effect may be stronger or of another shape than the library's)")
    fitted_fit = extended.fit_percent if model is not None else recal.fit_percent  # what was fitted
    worse = {o: (b, fitted_fit[o]) for o, b in baseline.fit_percent.items()
             if o in fitted_fit and fitted_fit[o] < b - DISAGREE_POINTS}
    if worse:  # what was fitted does not carry over: the two records disagree
        notes.append("the data disagree: the model fitted on the fit data does worse on the validation "
                     "data than the seed model (" + ", ".join(f"{o} {e:.1f} % against {b:.1f} %"
                                                               for o, (b, e) in worse.items())
                     + "): another car or setup, or an effect present in one record only")
    close = _close_runner_up(candidates, kept)
    if close:
        notes.append(close)
    ambiguous = _ambiguous_hold_note(kept, prep, hold_delta)
    if ambiguous:
        notes.append(ambiguous)
    notes += [note for eff_id, note in transients.faded_notes(candidates, kept, prep)
              if _gains_on_fit_data(prob, model if model is not None else recal_model, fitted[eff_id])]
    remaining = choose.remaining(val.structure(e_ext), extended.fit_percent, ref, extended.at_bound)
    notes.append(choose.criterion_note(val.n_eff, val.n))
    final = model if model is not None else recal_model
    return Diagnosis(
        baseline=baseline,
        recalibrated=recal,
        cause=cause,
        detail=detail,
        candidates=candidates,
        extended=extended,
        validation=prep.validation,
        predictions=val.predictions(y_nom, y_ext),
        residual_analysis=residual_analysis,
        notes=notes,
        causes=[k.effect for k in kept],
        reference=ref,
        remaining=remaining,
    ), (e_final, final)
