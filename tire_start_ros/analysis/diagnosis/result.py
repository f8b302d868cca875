"""What a diagnosis found, as objects that hold numbers (python-control's ``timeresp`` style).

The report and the command line walk these objects; :meth:`Diagnosis.to_json` gives the contract §5
document (and the fields beside it that ``tire-start diagnose --json`` has always printed). No text
for a reader is made here except the few sentences the document itself carries (``validation``,
``detail.reason``, ``notes``): the plot titles and axis labels are in
:mod:`tire_start_ros.analysis.report.plots`.

Per-output numbers are dicts keyed by the output's name (``"x1"``, ``"x2"``), holding only the
outputs that were measured.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tire_start_ros.model.params import QuarterCarParams

OUTPUTS = ("x1", "x2")
PerOutput = dict[str, float]


def json_safe(x: Any) -> Any:
    """numpy scalars and arrays to Python numbers and lists; NaN/Inf to None (JSON has neither)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


@dataclass
class Baseline:
    """The seed's model with the nominal constants, on the validation data (contract §5 step 1)."""

    fit_percent: PerOutput
    whiteness_p: PerOutput  # Ljung–Box p of the residual (20 lags)
    ljung_box_q: PerOutput
    cross_correlation_max: dict[str, PerOutput]  # output -> input -> max |r| over all lags tested
    cross_correlation_bound: float  # 99 % bound of |r| at one lag for a white residual
    # output -> input -> the colour-aware bound over all lags tested (stats.ccf_bound)
    cross_correlation_bounds: dict[str, PerOutput] = field(default_factory=dict)

    @property
    def structure(self) -> Structure:
        return Structure(self.whiteness_p, self.cross_correlation_max, self.cross_correlation_bounds)

    def to_json(self) -> dict[str, Any]:
        return {
            "fit_percent": self.fit_percent,
            "whiteness_p": self.whiteness_p,
            "ljung_box_q": self.ljung_box_q,
            "cross_correlation_max": self.cross_correlation_max,
            "cross_correlation_bound": self.cross_correlation_bound,
            "cross_correlation_bounds": self.cross_correlation_bounds,
            "structure_left": self.structure.left,
        }


@dataclass
class Structure:
    """What a model's validation residual still shows: whiteness and the input–residual correlation
    against its colour-aware bound. ``left``: some input explains part of the residual (the test
    that tells model error from coloured noise; whiteness alone cannot)."""

    whiteness_p: PerOutput
    cross_correlation_max: dict[str, PerOutput]
    cross_correlation_bounds: dict[str, PerOutput]

    @property
    def excess(self) -> dict[str, PerOutput]:
        """|r| max over its bound, per output and input (> 1: outside)."""
        return {
            o: {i: v / self.cross_correlation_bounds[o][i] for i, v in d.items()
                if self.cross_correlation_bounds.get(o, {}).get(i)}
            for o, d in self.cross_correlation_max.items()
        }

    @property
    def left(self) -> bool:
        return any(r > 1.0 for d in self.excess.values() for r in d.values())

    def to_json(self) -> dict[str, Any]:
        return {
            "residual_whiteness_p": self.whiteness_p,
            "cross_correlation_max": self.cross_correlation_max,
            "cross_correlation_bounds": self.cross_correlation_bounds,
            "structure_left": self.left,
        }


@dataclass
class MovedConstant:
    """One of the six constants before and after the recalibration."""

    nominal: float
    fitted: float
    change_percent: float | None  # None when the nominal value is 0
    uncertainty_percent: float  # 1σ of the log factor, in percent (NaN: not determined)
    z: float  # the log factor over its 1σ

    def to_json(self) -> dict[str, Any]:
        return {
            "nominal": self.nominal,
            "fitted": self.fitted,
            "change_percent": self.change_percent,
            "uncertainty_percent": self.uncertainty_percent,
            "z": self.z,
        }


@dataclass
class Recalibration:
    """The six constants refit (with one offset per output) on the fit data, scored on validation."""

    params: QuarterCarParams
    fit_percent: PerOutput
    moved: dict[str, MovedConstant]  # by parameter name, in the order of MODEL_PARAMETER_NAMES
    offsets: PerOutput  # m
    criterion: float
    delta_criterion_vs_nominal: float  # against the nominal constants with offsets
    residual_power_ratio_vs_nominal: float
    at_bound: list[str] = field(default_factory=list)  # constants that stopped at their refit bound

    def to_json(self) -> dict[str, Any]:
        return {
            "params": self.params.as_dict(),
            "fit_percent": self.fit_percent,
            "moved": {n: m.to_json() for n, m in self.moved.items()},
            "offsets": self.offsets,
            "criterion": self.criterion,
            "delta_criterion_vs_nominal": self.delta_criterion_vs_nominal,
            "residual_power_ratio_vs_nominal": self.residual_power_ratio_vs_nominal,
        }


@dataclass
class Signature:
    """An effect's evidence in the data: points (x, y), optional lines over them, and the numbers
    the plot's text needs (``facts``). Labelled by the plotting code from ``effect`` and ``kind``.

    ``error`` says why an effect has none (its signature failed on this data).
    """

    effect: str
    x: np.ndarray
    y: np.ndarray
    lines: dict[str, np.ndarray] = field(default_factory=dict)  # y_model, y_fit, y_reference
    facts: dict[str, Any] = field(default_factory=dict)
    error: str | None = None

    LINE_KEYS = ("y_fit", "y_model", "y_reference")

    @classmethod
    def from_effect(cls, effect: str, sig: Any) -> Signature:
        """From what an effect's ``signature``/``record_signature`` returns: a mapping (or an object
        with the same attributes) with ``x``, ``y``, optional lines and any other facts."""
        items = dict(sig) if isinstance(sig, dict) else dict(vars(sig)) if sig is not None else {}
        x = np.asarray(items.pop("x", []), dtype=float)
        y = np.asarray(items.pop("y", []), dtype=float)
        lines = {k: np.asarray(items.pop(k), dtype=float) for k in cls.LINE_KEYS if items.get(k) is not None}
        return cls(effect, x, y, lines, items)

    @classmethod
    def failed(cls, effect: str, why: str) -> Signature:
        return cls(effect, np.zeros(0), np.zeros(0), error=why)

    @property
    def empty(self) -> bool:
        """No points to plot."""
        return len(self.x) == 0

    @property
    def present(self) -> bool:
        """The effect returned a signature (or its failure), possibly without points."""
        return self.error is not None or not (self.empty and not self.lines and not self.facts)

    def to_json(self) -> dict[str, Any]:
        if self.error is not None:  # the document's form of a failed signature, as it always was
            return {"title": self.effect, "xlabel": "", "ylabel": "", "x": [], "y": [],
                    "note": f"no signature: {self.error}"}
        if not self.present:
            return {}
        return {**self.facts, "x": self.x, "y": self.y, **self.lines}


@dataclass
class Candidate:
    """One effect fitted as an extension of the recalibrated model, scored on the validation data."""

    effect: str
    summary: str
    params: dict[str, float]  # the effect's own parameters, by name
    units: dict[str, str]
    uncertainty: dict[str, float]  # 1σ, in the parameters' units
    constants: QuarterCarParams  # the six constants refit with the effect
    criterion: float
    delta_criterion: float  # against the recalibrated model (< 0: better)
    residual_power_ratio: float  # validation residual power against the recalibrated model's
    fit_percent: PerOutput
    fit_seconds: float
    signature: Signature
    significant: bool = False
    departure_z: float = float("nan")  # the effect's size over its 1σ (Effect.departure_z)
    describe: dict[str, Any] = field(default_factory=dict)  # the effect's own summary (detail)
    determined: bool = False  # departure_z above choose.DETERMINED_Z: distinguishable from neutral
    params_at_bound: list[str] = field(default_factory=list)  # effect parameters at a range limit

    def to_json(self, label: Callable[[Signature], dict[str, Any]] | None = None) -> dict[str, Any]:
        return {
            "effect": self.effect,
            "summary": self.summary,
            "params": self.params,
            "units": self.units,
            "uncertainty": self.uncertainty,
            "constants": self.constants.as_dict(),
            "criterion": self.criterion,
            "delta_criterion": self.delta_criterion,
            "residual_power_ratio": self.residual_power_ratio,
            "fit_percent": self.fit_percent,
            "fit_seconds": self.fit_seconds,
            "signature": (label or Signature.to_json)(self.signature),
            "significant": self.significant,
            "departure_z": self.departure_z,
            "determined": self.determined,
            "describe": self.describe,
            "params_at_bound": self.params_at_bound,
        }


@dataclass
class EffectCause:
    """``detail`` when an effect is named."""

    effect: str
    summary: str
    params: dict[str, float]
    uncertainty: dict[str, float]
    units: dict[str, str]
    delta_criterion: float
    runner_up: str | None
    runner_up_delta_criterion: float | None
    describe: dict[str, Any] = field(default_factory=dict)
    departure_z: float = float("nan")
    causes: list[Kept] = field(default_factory=list)  # every kept effect, fitted together

    def to_json(self) -> dict[str, Any]:
        return {
            "effect": self.effect,
            "summary": self.summary,
            "params": self.params,
            "uncertainty": self.uncertainty,
            "units": self.units,
            "delta_criterion": self.delta_criterion,
            "runner_up": self.runner_up,
            "runner_up_delta_criterion": self.runner_up_delta_criterion,
            **self.describe,
            "departure_z": self.departure_z,
            "causes": [k.to_json() for k in self.causes],
        }


@dataclass
class Kept:
    """One effect of the extended model, its parameters from the joint fit of all kept effects."""

    effect: str
    params: dict[str, float]
    uncertainty: dict[str, float]
    units: dict[str, str]
    describe: dict[str, Any]
    departure_z: float
    delta_criterion: float  # what adding it lowered the criterion by (the first: against the recalibration)

    def to_json(self) -> dict[str, Any]:
        return {"effect": self.effect, "params": self.params, "uncertainty": self.uncertainty,
                "units": self.units, **self.describe, "departure_z": self.departure_z,
                "delta_criterion": self.delta_criterion}


@dataclass
class MismatchCause:
    """``detail`` of ``parameter_mismatch``: the constants that moved significantly, most first."""

    parameters: list[str]
    moved: dict[str, MovedConstant]
    delta_criterion: float
    best_effect: str | None
    best_effect_delta_criterion: float | None

    def to_json(self) -> dict[str, Any]:
        return {
            "parameters": self.parameters,
            "moved": {n: m.to_json() for n, m in self.moved.items()},
            "delta_criterion": self.delta_criterion,
            "best_effect": self.best_effect,
            "best_effect_delta_criterion": self.best_effect_delta_criterion,
        }


@dataclass
class NoCause:
    """``detail`` of ``none``."""

    reason: str
    delta_criterion_recalibration: float
    best_effect: str | None
    best_effect_delta_criterion: float | None

    def to_json(self) -> dict[str, Any]:
        return {
            "reason": self.reason,
            "delta_criterion_recalibration": self.delta_criterion_recalibration,
            "best_effect": self.best_effect,
            "best_effect_delta_criterion": self.best_effect_delta_criterion,
        }


@dataclass
class UnexplainedCause:
    """``detail`` of ``unexplained``: structure is left and no candidate, alone or together, passes
    the test, or those that pass remove too little of it (``trimmed_by``, ``explained_share``)."""

    reason: str
    evidence: dict[str, Any]
    best_effect: str | None
    best_effect_delta_criterion: float | None

    def to_json(self) -> dict[str, Any]:
        return {"reason": self.reason, **self.evidence, "best_effect": self.best_effect,
                "best_effect_delta_criterion": self.best_effect_delta_criterion}


Detail = EffectCause | MismatchCause | NoCause | UnexplainedCause


@dataclass
class Reference:
    """The black-box linear model (contract §5 ``reference``), fitted on the fit data and scored on
    the validation data like every other model."""

    fit_percent: PerOutput
    model: str  # what it is (order, method)
    order: int
    seconds: float
    note: str | None = None  # why it is missing, when it could not be identified

    def to_json(self) -> dict[str, Any]:
        out = {"fit_percent": self.fit_percent, "model": self.model, "order": self.order,
               "seconds": self.seconds}
        return {**out, "note": self.note} if self.note else out


@dataclass
class Remaining:
    """How much the extended model leaves (contract §5 ``unexplained``): its residual's structure,
    its distance to the black-box reference, and the verdict in words."""

    structure: Structure
    below_reference: PerOutput  # reference fit % minus extended fit % (> 0: the reference does better)
    verdict: str

    def to_json(self) -> dict[str, Any]:
        return {**self.structure.to_json(), "below_reference_percent": self.below_reference,
                "verdict": self.verdict}


@dataclass
class Extended:
    """The final model (the kept effects together, else the recalibrated one) on the validation data."""

    effect: str  # the kept effects joined by "+", or the cause when none is kept
    fit_percent: PerOutput
    whiteness_p: PerOutput
    constants: QuarterCarParams | None = None
    at_bound: list[str] = field(default_factory=list)  # constants that stopped at their refit bound
    effect_params_at_bound: list[str] = field(default_factory=list)  # fit.effect_at_bound

    def to_json(self) -> dict[str, Any]:
        out = {"effect": self.effect, "fit_percent": self.fit_percent, "whiteness_p": self.whiteness_p,
               "at_bound": self.at_bound, "effect_params_at_bound": self.effect_params_at_bound}
        return {**out, "constants": self.constants.as_dict()} if self.constants is not None else out


@dataclass
class ResidualAnalysis:
    """Correlations of the residuals on the validation data (plotted, not in the document)."""

    lags: np.ndarray  # 0..maxlag, samples of the validation grid
    ccf_lags: np.ndarray  # -maxlag..maxlag
    acf: dict[str, np.ndarray]  # the seed model's residual, by output
    ccf: dict[str, dict[str, np.ndarray]]  # output -> input -> r_ue at ccf_lags
    bound: float  # white residual, one lag (shaded)
    acf_extended: dict[str, np.ndarray] = field(default_factory=dict)
    ccf_bounds: dict[str, PerOutput] = field(default_factory=dict)  # colour-aware, all lags (Structure)


@dataclass
class Predictions:
    """The contract's predictions on the validation data, m (absent outputs: NaN)."""

    t: np.ndarray
    x1_measured: np.ndarray
    x2_measured: np.ndarray
    x1_baseline: np.ndarray
    x2_baseline: np.ndarray
    x1_extended: np.ndarray
    x2_extended: np.ndarray

    COLUMNS = ("t", "x1_measured", "x2_measured", "x1_baseline", "x2_baseline", "x1_extended", "x2_extended")

    def of(self, output: str, kind: str) -> np.ndarray:
        """``of("x1", "baseline")``: one output of one model (kind: measured, baseline, extended)."""
        return getattr(self, f"{output}_{kind}")

    def measured_outputs(self) -> list[str]:
        return [o for o in OUTPUTS if np.any(np.isfinite(self.of(o, "measured")))]


@dataclass
class InputHold:
    """How the inputs are taken between their samples (:attr:`Dataset.hold`), chosen by the data."""

    # "zero_order" (held over each step), "first_order" (linear to the next sample) or "midpoint"
    # (held over the half steps around each sample: tried when held needed a delay of -dt/2)
    hold: str
    # the recalibrated model's criterion (a sensor delay free) with the inputs linear, less held
    delta_criterion_first_order: float
    # the final model's with the inputs linear, less the held (or midpoint) one's (None: not tried)
    delta_criterion_with_causes: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {"hold": self.hold, "delta_criterion_first_order": self.delta_criterion_first_order,
                "delta_criterion_with_causes": self.delta_criterion_with_causes}


@dataclass
class Diagnosis:
    """The whole answer: how far the seed's model is, the cause, the gain, and the evidence."""

    baseline: Baseline
    recalibrated: Recalibration
    cause: str  # "none", "parameter_mismatch", "unexplained" or an effect id (the first of causes)
    detail: Detail
    candidates: list[Candidate]  # significant first, then by delta criterion
    extended: Extended
    validation: str  # which data the fit % was measured on
    predictions: Predictions
    residual_analysis: ResidualAnalysis
    notes: list[str] = field(default_factory=list)  # loader notes (prefixed) then the method's
    causes: list[str] = field(default_factory=list)  # every kept effect, best first (contract §5)
    reference: Reference | None = None
    remaining: Remaining | None = None
    input_hold: InputHold | None = None

    def candidate(self, effect: str) -> Candidate | None:
        return next((c for c in self.candidates if c.effect == effect), None)

    @property
    def strongest(self) -> Candidate | None:
        """The named effect's candidate, else the best ranked one (None when none was fitted)."""
        return self.candidate(self.cause) or (self.candidates[0] if self.candidates else None)

    def to_json(self, label: Callable[[Signature], dict[str, Any]] | None = None) -> dict[str, Any]:
        """The ``--json`` document (without the command's own ``data`` section).

        ``label``: the signatures' document form with their texts (the command passes
        :func:`tire_start_ros.analysis.report.plots.labelled_signature`); default: numbers only.
        """
        return json_safe(
            {
                "baseline": self.baseline.to_json(),
                "cause": self.cause,
                "detail": self.detail.to_json(),
                "candidates": [c.to_json(label) for c in self.candidates],
                "extended": self.extended.to_json(),
                "validation": self.validation,
                "causes": self.causes,
                "reference": self.reference.to_json() if self.reference else None,
                "unexplained": self.remaining.to_json() if self.remaining else None,
                "recalibrated": self.recalibrated.to_json(),
                "input_hold": self.input_hold.to_json() if self.input_hold else None,
                "notes": self.notes,
                # The loader's notes are in `notes` (prefixed "fit data: " / "validation data: ");
                # the field stays for readers of the document, always empty as it has been.
                "load_notes": [],
            }
        )
