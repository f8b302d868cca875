"""Step 3 of the diagnosis: every fitted model scored on the validation data.

Pure simulation over the validation record (from its start), fit % per output (contract §5),
Ljung–Box whiteness and input–residual cross-correlation, the latter against a bound that allows
for the colour of input and residual and for the number of lags tested (:func:`stats.ccf_bound`):
:meth:`Validation.structure` says whether a model leaves structure the inputs explain. BIC with
effective sample sizes plus the constants' prior penalty (:func:`stats.criterion`; the effective
sizes are the recalibrated model's, so every candidate is scored on the same scale), the residual
power, each candidate's signature and how far its size stands from neutral.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.fit import (
    Model,
    Problem,
    at_bound,
    effect_at_bound,
    effect_covariance,
    effect_estimates,
    factor_ranges,
    sd,
)
from tire_start_ros.analysis.diagnosis.prepare import INPUT_NAMES, OUTPUT_NAMES, Prepared
from tire_start_ros.analysis.diagnosis.result import (
    Baseline,
    Candidate,
    MovedConstant,
    PerOutput,
    Predictions,
    Recalibration,
    ResidualAnalysis,
    Signature,
    Structure,
)
from tire_start_ros.analysis.effects import Effect
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES, QuarterCarParams

MAX_LAG = 40  # samples of the (decimated) validation grid
LJUNG_BOX_LAGS = 20
CCF_ALPHA = 0.01  # family-wise level of the input–residual correlation test over all lags

Residuals = dict[str, np.ndarray]


class Validation:
    """The validation part of the record and the scores of a model on it."""

    def __init__(self, prob: Problem, prep: Prepared):
        self.prob = prob
        self.record = prep.record
        self.part = prep.validation_slice
        self.outputs = prep.outputs
        self.cols = prob.cols
        # the measured samples of the validation part (every one, or every output_every-th)
        self.rows = self.record.measured_rows(self.part.start, self.part.stop)
        self.y = {o: np.asarray(getattr(self.record, o), float)[self.rows] for o in self.outputs}
        self.n = len(next(iter(self.y.values())))
        # the inputs present (an all-zero input has no correlation to show), at the measured samples
        self.inputs = {
            nm: getattr(self.record, nm)[self.rows]
            for nm in INPUT_NAMES
            if np.any(getattr(self.record, nm) != 0.0)
        }
        self.maxlag = int(min(MAX_LAG, self.n // 4))
        self.bound = stats.correlation_bound(self.n)
        self.n_eff: dict[str, float] = {}  # set from the recalibrated model's residual

    def simulate(self, m: Model) -> tuple[np.ndarray, Residuals]:
        """(N_val, 2) outputs of m on the validation part, and the residual per measured output."""
        y = self.prob.predict(m, self.record)[self.rows]
        return y, self.residuals(y)

    def residuals(self, y: np.ndarray) -> Residuals:
        return {o: self.y[o] - y[:, self.cols[j]] for j, o in enumerate(self.outputs)}

    def power(self, e: Residuals) -> float:
        """Mean over the outputs of the residual power relative to the output's variance."""
        return float(np.mean([np.mean(e[o] ** 2) / (np.var(self.y[o]) or 1.0) for o in self.outputs]))

    def fit_percent(self, y: np.ndarray) -> dict[str, float]:
        return {o: stats.fit_percent(self.y[o], y[:, self.cols[j]]) for j, o in enumerate(self.outputs)}

    def whiteness_p(self, e: Residuals) -> dict[str, float]:
        return {o: stats.ljung_box(e[o], LJUNG_BOX_LAGS)[1] for o in self.outputs}

    def set_effective_samples(self, e: Residuals) -> None:
        self.n_eff = {o: stats.effective_samples(e[o]) for o in self.outputs}

    def criterion(self, e: Residuals, k: int, x: np.ndarray | None = None) -> float:
        """BIC with effective sizes, plus the prior penalty of the constants at x (when given)."""
        penalty = self.prob.prior_penalty(x) if x is not None and self.prob.prior_weight else 0.0
        return stats.criterion(e, k, self.n_eff) + penalty

    def input_related(self, e: Residuals) -> float:
        """The residual's input-related power (:func:`stats.input_related_power`) relative to each
        output's variance, summed over the outputs: the structure a cause is to remove."""
        u = list(self.inputs.values())
        return float(sum(stats.input_related_power(e[o], u, self.maxlag) / (np.var(self.y[o]) or 1.0)
                         for o in self.outputs))

    def structure(self, e: Residuals) -> Structure:
        """Whiteness and the input–residual correlation against its colour-aware bound."""
        ml = self.maxlag
        tests = max((2 * ml + 1) * len(self.inputs) * len(self.outputs), 1)
        cmax, bounds = {}, {}
        for o in self.outputs:
            cmax[o], bounds[o] = {}, {}
            for nm, u in self.inputs.items():
                cmax[o][nm] = float(np.max(np.abs(stats.ccf(u, e[o], ml))))
                bounds[o][nm] = stats.ccf_bound(u, e[o], tests, CCF_ALPHA)
        return Structure(
            whiteness_p=self.whiteness_p(e),
            cross_correlation_max=cmax,
            cross_correlation_bounds=bounds,
        )

    def baseline(self, y: np.ndarray, e: Residuals) -> tuple[Baseline, ResidualAnalysis]:
        """The seed model's scores and its residual correlations."""
        ml = self.maxlag
        lb = {o: stats.ljung_box(e[o], LJUNG_BOX_LAGS) for o in self.outputs}
        st = self.structure(e)
        baseline = Baseline(
            fit_percent=self.fit_percent(y),
            whiteness_p={o: lb[o][1] for o in self.outputs},
            ljung_box_q={o: lb[o][0] for o in self.outputs},
            cross_correlation_max=st.cross_correlation_max,
            cross_correlation_bound=self.bound,
            cross_correlation_bounds=st.cross_correlation_bounds,
        )
        analysis = ResidualAnalysis(
            lags=np.arange(0, ml + 1),
            ccf_lags=np.arange(-ml, ml + 1),
            acf={o: stats.acf(e[o], ml) for o in self.outputs},
            ccf={o: {nm: stats.ccf(u, e[o], ml) for nm, u in self.inputs.items()} for o in self.outputs},
            bound=self.bound,
            ccf_bounds=st.cross_correlation_bounds,
        )
        return baseline, analysis

    def acf(self, e: Residuals) -> dict[str, np.ndarray]:
        return {o: stats.acf(e[o], self.maxlag) for o in self.outputs}

    def predictions(self, y_baseline: np.ndarray, y_extended: np.ndarray) -> Predictions:
        nan = np.full(self.n, np.nan)
        cols: dict[str, np.ndarray] = {}
        for c, o in enumerate(OUTPUT_NAMES):
            present = o in self.outputs
            cols[f"{o}_measured"] = self.y[o] if present else nan.copy()
            cols[f"{o}_baseline"] = y_baseline[:, c] if present else nan.copy()
            cols[f"{o}_extended"] = y_extended[:, c] if present else nan.copy()
        return Predictions(t=self.record.t[self.rows], **cols)


def recalibration(
    val: Validation, nominal: QuarterCarParams, recal: Model, nominal_offsets: Model
) -> tuple[Recalibration, np.ndarray, Residuals, PerOutput]:
    """The recalibrated model's scores (its residual sets the effective sample sizes), its
    validation outputs and residuals, and the fit % of the nominal constants with the offsets."""
    prob = val.prob
    y_rec, e_rec = val.simulate(recal)
    y_noff, e_noff = val.simulate(nominal_offsets)
    val.set_effective_samples(e_rec)
    crit_rec = val.criterion(e_rec, recal.k, recal.x)
    crit_noff = val.criterion(e_noff, nominal_offsets.k, nominal_offsets.x)
    p_rec = prob.params(recal.x)
    moved = {}
    for i, name in enumerate(MODEL_PARAMETER_NAMES):
        s = sd(recal, i)
        nv, fv = getattr(nominal, name), getattr(p_rec, name)
        moved[name] = MovedConstant(
            nominal=nv,
            fitted=fv,
            change_percent=100.0 * (fv / nv - 1.0) if nv else None,
            uncertainty_percent=100.0 * s,
            z=recal.x[i] / s if s and s > 0 else float("nan"),
        )
    result = Recalibration(
        params=p_rec,
        fit_percent=val.fit_percent(y_rec),
        moved=moved,
        offsets={o: float(recal.x[6 + j] * prob.scale[o]) for j, o in enumerate(prob.outputs)},
        criterion=crit_rec,
        delta_criterion_vs_nominal=crit_rec - crit_noff,
        residual_power_ratio_vs_nominal=val.power(e_rec) / max(val.power(e_noff), 1e-300),
        at_bound=at_bound(prob, recal),
    )
    return result, y_rec, e_rec, val.fit_percent(y_noff)


def at_bound_note(names: list[str]) -> str:
    return (
        "recalibration: "
        + ", ".join(names)
        + " at the bound of its range (factor "
        + factor_ranges(names)
        + " of nominal): the data do not pin it down (e.g. a common scale of masses, springs and "
        "dampers is only fixed by a force input), or the nominal value is far off"
    )


def signature(
    eff: Effect, val: Validation, params: QuarterCarParams, theta: np.ndarray, y: np.ndarray, e: Residuals
) -> Signature:
    """The effect's evidence: over the whole record where the effect has such, else on the
    validation part from the candidate's residual."""
    resid = np.full((val.n, 2), np.nan)
    for j, o in enumerate(val.outputs):
        resid[:, val.cols[j]] = e[o]
    part = replace(val.record.map_signals(lambda a: a[val.rows]), output_every=1)
    try:
        sig = eff.record_signature(val.record, params, theta, val.prob.fit) or eff.signature(
            part, resid, y, params, theta)
    except (ValueError, IndexError, FloatingPointError) as exc:
        return Signature.failed(eff.id, str(exc))
    return Signature.from_effect(eff.id, sig)


def candidate(
    eff: Effect,
    val: Validation,
    m: Model,
    y: np.ndarray,
    e: Residuals,
    recal: Recalibration,
    rec_power: float,
) -> Candidate:
    """A fitted candidate (``y``, ``e``: its validation outputs and residuals, from
    :meth:`Validation.simulate`) scored, with its signature."""
    prob = val.prob
    crit = val.criterion(e, m.k, m.x)
    ps = eff.parameters(prob.fit)
    theta, unc = effect_estimates(prob, m)
    constants = prob.params(m.x)
    return Candidate(
        effect=eff.id,
        summary=eff.summary,
        params={q.name: float(v) for q, v in zip(ps, theta, strict=True)},
        units={q.name: q.unit for q in ps},
        uncertainty=unc,
        constants=constants,
        criterion=crit,
        delta_criterion=crit - recal.criterion,
        residual_power_ratio=val.power(e) / max(rec_power, 1e-300),
        fit_percent=val.fit_percent(y),
        fit_seconds=m.fit_seconds,
        signature=signature(eff, val, constants, theta, y, e),
        departure_z=departure_z(eff, prob.fit, theta, unc, effect_covariance(prob, m)),
        describe=describe(eff, prob.fit, theta),
        params_at_bound=effect_at_bound(prob, m),
    )


def departure_z(eff: Effect, data: Dataset, theta: np.ndarray, unc: dict[str, float],
                cov: np.ndarray | None = None) -> float:
    """How many σ the effect's size stands from its null (:meth:`Effect.departure_z`; ``cov``:
    θ's covariance); NaN where the effect cannot say (a parameter vector it does not accept)."""
    try:
        return float(eff.departure_z(data, theta, unc, cov))
    except (ValueError, KeyError, ZeroDivisionError, IndexError):
        return float("nan")


def describe(eff: Effect, data: Dataset, theta: np.ndarray) -> dict:
    """The effect's own summary at ``theta`` (:meth:`Effect.describe`); empty where it cannot say."""
    try:
        return dict(eff.describe(data, theta))
    except (ValueError, KeyError, IndexError):
        return {}
