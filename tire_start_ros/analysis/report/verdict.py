"""The diagnosis's answer in plain words: one paragraph, the same in the terminal and the report."""

from __future__ import annotations

import math

from tire_start_ros.analysis.diagnosis.result import Diagnosis, Kept, PerOutput
from tire_start_ros.analysis.report.plots import OUTPUT_TEXT, effect_text


def fit_words(fp: PerOutput | None) -> str:
    parts = [f"{OUTPUT_TEXT.get(k, k)} {v:.1f} %" for k, v in (fp or {}).items()
             if v is not None and math.isfinite(v)]
    return ", ".join(parts) if parts else "no measured output"


def _value(v: float, s: float | None, unit: str) -> str:
    sd = f" ± {s:.3g}" if s is not None and math.isfinite(s) else ""
    return f"{v:.4g}{sd}{(' ' + unit) if unit else ''}"


def _lag_words(output: str, ms: float, sigma_ms: float = 0.0) -> str:
    """``x1 3.01 ms late``, ``x2 11 ms early (the inputs lag it)``, or ``x2 on time`` when the delay
    is within 2σ of none (as the diagnosis names no effect smaller than that)."""
    if abs(ms) <= 2.0 * sigma_ms:
        return f"{output} on time"
    return f"{output} {ms:g} ms late" if ms > 0 else f"{output} {-ms:g} ms early (the inputs lag it)"


def kept_words(k: Kept) -> str:
    """``sensor_delay (the measurements lag the inputs; delay = 0.0241 ± 0.0003 s)``."""
    params = "; ".join(f"{n} = {_value(v, k.uncertainty.get(n), k.units.get(n, ''))}"
                       for n, v in k.params.items())
    own = k.describe or {}
    if "x1_delay_ms" in own and "x2_delay_ms" in own:  # a delay of each output's own: each first
        # τ_j = τ ∓ Δ/2: σ_j at most σ_τ + σ_Δ/2 (whatever their correlation)
        sigma = 1e3 * (k.uncertainty.get("delay", 0.0) + 0.5 * k.uncertainty.get("delay_difference", 0.0))
        sigma = sigma if math.isfinite(sigma) else 0.0
        params = (f"{_lag_words('x1', own['x1_delay_ms'], sigma)}, "
                  f"{_lag_words('x2', own['x2_delay_ms'], sigma)}; as fitted: {params}")
    return f"{k.effect} ({effect_text(k.effect)}{'; ' + params if params else ''})"


def verdict(d: Diagnosis) -> str:
    """What was found, how well the final model fits on the validation data, and what is left."""
    kept = getattr(d.detail, "causes", None) or []
    if kept:
        head = ("Cause: " if len(kept) == 1 else f"{len(kept)} causes together: ") + "; ".join(
            kept_words(k) for k in kept) + "."
    elif d.cause == "parameter_mismatch":
        names = getattr(d.detail, "parameters", [])
        moved = ", ".join(f"{n} {d.recalibrated.moved[n].change_percent:+.0f} %" for n in names
                          if d.recalibrated.moved[n].change_percent is not None)
        head = f"Cause: parameter_mismatch ({effect_text(d.cause)}{': ' + moved if moved else ''})."
    elif d.cause == "unexplained":
        head = f"Unexplained: {getattr(d.detail, 'reason', effect_text(d.cause))}."
    elif d.cause == "none":
        head = f"No cause: {effect_text('none')}."
    else:
        head = f"Cause: {d.cause} ({effect_text(d.cause)})."
    where = d.validation.split(",")[0]
    where = f"the {where}" if where.startswith("last") else where
    fits = (f" On {where}: seed model {fit_words(d.baseline.fit_percent)}; "
            f"final model {fit_words(d.extended.fit_percent)}")
    if d.reference is not None and d.reference.fit_percent:
        fits += f"; black-box linear reference {fit_words(d.reference.fit_percent)}"
    tail = f". {d.remaining.verdict[0].upper()}{d.remaining.verdict[1:]}." if d.remaining else "."
    return head + fits + tail
