"""The report's plots, and every word on them (python-control's ``timeplot`` style).

Every plot title, axis label, legend entry and effect text of the report is here; the diagnosis
result holds only numbers. An effect's one-line meaning is its ``summary``
(:mod:`tire_start_ros.analysis.effects`); ``none`` and ``parameter_mismatch`` are not effects and
have theirs here. An effect's signature is labelled by its ``kind`` (:data:`SIGNATURE_LABELS`) and
its note is written from the numbers the signature carries (:func:`signature_text`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.analysis.diagnosis.result import OUTPUTS, Diagnosis, Signature
from tire_start_ros.analysis.effects import EFFECTS

OUTPUT_TEXT = {"x1": "wheel x1", "x2": "body x2"}
MODEL_TEXT = {"measured": "measured", "baseline": "seed model (nominal)", "extended": "extended model"}
RESIDUAL_TEXT = {"baseline": "measured − seed model", "extended": "measured − extended model"}
COLORS = {"measured": "#222222", "baseline": "#d62728", "extended": "#1f77b4"}
SIGNATURE_COLOR, LINE_COLOR, CCF_COLOR = "#3a6ea5", "#d62728", "#b5523a"
LINE_TEXT = {"y_fit": "fit", "y_model": "model", "y_reference": "reference"}  # lines over a signature
# The two causes that are not effects; an effect's text is its summary.
CAUSE_TEXT = {
    "none": "the constant-coefficient model explains the data up to measurement noise",
    "parameter_mismatch": "one or more of the six constants is off; the model's form is right",
    "unexplained": "structure is left in the residuals that no candidate, alone or together, explains",
}


def effect_text(cause: str) -> str:
    """What a cause means, for a reader who has not read contract §5."""
    if cause in CAUSE_TEXT:
        return CAUSE_TEXT[cause]
    return next((e.summary for e in EFFECTS if e.id == cause), cause)


def fit_title(window: str) -> str:
    return f"Measured vs models on the validation data ({window})"


WHOLE_RUN = "whole validation run"
RESIDUALS_TITLE = "Residuals over time (validation data)"
TIME_LABEL = "time (s)"


def zoom_window(t0: float, t1: float) -> str:
    return f"zoom: {t0:.1f}–{t1:.1f} s, where the baseline is furthest off"


def output_label(o: str, what: str = "") -> str:
    return f"{OUTPUT_TEXT[o]}{' ' + what if what else ''} (mm)"


def acf_title(o: str) -> str:
    return f"Autocorrelation of the {OUTPUT_TEXT.get(o, o)} residual"


def ccf_title(o: str, input_name: str) -> str:
    return f"seed model's {OUTPUT_TEXT.get(o, o)} residual × {input_name}"


def lag_label(unit: str) -> str:
    return f"lag ({unit})"


CCF_BOUND_TEXT = "bound for coloured series, all lags (99 %)"


def bound_label(bound: float) -> str:
    return f"99 % bound ±{bound:.3g}"


# -- signatures -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SignatureText:
    title: str
    xlabel: str
    ylabel: str
    note: str

    def as_dict(self) -> dict[str, str]:
        return {"title": self.title, "xlabel": self.xlabel, "ylabel": self.ylabel, "note": self.note}


def _measured(s: Signature) -> bool:
    return bool(s.facts.get("measured_temperature", False))


def _temperature_of_fit(s: Signature) -> str:
    if _measured(s):
        return "measured (TPMS)"
    h = float(s.facts.get("heat_capacity_factor", 1.0))
    return f"from the warm-up model with the fitted heat-capacity factor {h:.3g}"


def _temperature_source(s: Signature) -> str:
    return "measured TPMS" if _measured(s) else "temperature from the warm-up model"


def _residual_of(s: Signature) -> str:
    """Whose residual a signature shows."""
    return "body" if s.facts.get("output") == "x2" else "wheel"


def _span(s: Signature) -> float:
    if "span_k" in s.facts:
        return float(s.facts["span_k"])
    return float(np.max(s.x) - np.min(s.x)) if len(s.x) else 0.0


# kind -> (title, xlabel, ylabel (or a function of the signature), note from the signature)
Label = str | Callable[[Signature], str]
SIGNATURE_LABELS: dict[str, tuple[str, Label, Label, Callable[[Signature], str]]] = {
    "stiffness_per_window": (
        "Tire stiffness c1 per window against tire temperature", "tire temperature (°C)", "c1 (N/m)",
        lambda s: f"c1 estimated in {int(s.facts.get('windows', len(s.x)))} windows of the whole record "
        f"(points; other constants fixed) over {_span(s):.1f} K of tire temperature, against the fitted law "
        "(line) and the constant c1 of the seed's model (dashed); temperature " + _temperature_of_fit(s),
    ),
    "residual_vs_temperature": (
        "Residual envelope against tire temperature",
        "tire temperature (°C)",
        lambda s: f"RMS residual per {float(s.facts.get('window_s', 2.0)):g} s window (m)",
        lambda s: "A residual that shrinks (or grows) as the tire warms points at c1/k1 following "
        "the temperature: " + _temperature_source(s),
    ),
    "residual_vs_speed": (
        "Residual against speed", "speed (m/s)", "RMS residual (m)",
        lambda s: "A residual level that changes with speed points at a speed-dependent tire damping",
    ),
    "residual_vs_compression": (
        "Wheel residual against tire compression", "predicted tire compression (mm)", "mean residual (m)",
        lambda s: "A parabola (residual ∝ deflection²) points at a progressive tire spring",
    ),
    "residual_vs_contact_force": (
        "Residual against predicted contact force", "linear model's contact force (kN)", "RMS residual (m)",
        lambda s: f"Residuals growing where the linear model's contact force (static load "
        f"{float(s.facts.get('static_load', 0.0)):.0f} N + dynamic) goes below 0 point at the tire leaving "
        "the road",
    ),
    "residual_spectrum": (
        "Residual spectrum", "frequency (Hz)", "PSD (m²/Hz)",
        lambda s: "Peaks at the wheel revolution frequency (median "
        f"{float(s.facts.get('revolution_hz', 0.0)):.2f} Hz while moving) and its harmonics point at a "
        "once-per-revolution flat spot",
    ),
    "lag_correlation": (
        "Measured against simulated output, shifted", "lag (ms)", "correlation of sample differences",
        lambda s: "A peak at a positive lag means the measurement lags the model by that time",
    ),
    "residual_vs_strut_velocity": (
        "Residual against strut velocity", "strut relative velocity v1 − v2 (m/s)",
        lambda s: f"mean {_residual_of(s)} residual (m)",
        lambda s: "A residual whose slope differs between the two signs of the strut velocity points at "
        "rebound and compression damping that differ" if s.effect == "damper_asymmetry" else
        "A step of the residual where the strut velocity changes sign points at dry friction",
    ),
    "residual_vs_strut_travel": (
        "Residual against strut travel", "predicted strut travel x1 − x2 (mm)",
        lambda s: f"mean {_residual_of(s)} residual (m)",
        lambda s: "A residual that bends away beyond some travel (on one side or both) points at a stop "
        "that stiffens the suspension there",
    ),
    "residual_vs_input": (
        "Residual against a measured input",
        lambda s: f"{s.facts.get('input', 'input')} ({s.facts.get('x_unit', '')})",
        lambda s: f"mean {_residual_of(s)} residual (m)",
        lambda s: "A residual proportional to an input points at that input entering with another gain "
        f"(or sign) than assumed: {s.facts.get('input', 'the input')}",
    ),
    "residual_vs_prediction": (
        "Residual against the predicted output", lambda s: f"predicted {_residual_of(s)} (m)",
        lambda s: f"mean {_residual_of(s)} residual (m)",
        lambda s: "A residual proportional to the prediction points at a sensor whose scale differs from "
        "the assumed one",
    ),
}
COMBINATION = "combination"  # several effects simulated together: labelled as its first part


def signature_text(s: Signature) -> SignatureText:
    """Title, axis labels and the note of a signature, from its kind and its numbers."""
    if s.error is not None:
        return SignatureText(s.effect, "", "", f"no signature: {s.error}")
    kind = s.facts.get("kind")
    prefix = ""
    if kind == COMBINATION:
        parts = s.facts.get("parts") or {}
        first = next(iter(parts.values()), {})
        kind = first.get("kind") if isinstance(first, dict) else None
        prefix = f"{' + '.join(parts)}: "
    if kind not in SIGNATURE_LABELS:
        return SignatureText(f"{s.effect}: signature", "", "", "")
    title, xlabel, ylabel, note = SIGNATURE_LABELS[kind]
    return SignatureText(prefix + title, xlabel(s) if callable(xlabel) else xlabel,
                         ylabel(s) if callable(ylabel) else ylabel, note(s))


def labelled_signature(s: Signature) -> dict[str, Any]:
    """The signature's document form with its texts (``Diagnosis.to_json(label=...)``)."""
    doc = s.to_json()
    if not doc or s.error is not None:
        return doc
    words = signature_text(s).as_dict()
    return {**{k: v for k, v in doc.items() if k not in words}, **words}


# -- the plots --------------------------------------------------------------------------------------
def write_plots(diag: Diagnosis, out: Path) -> dict[str, str]:
    """Every plot of the report as a PNG in ``out``; returns {name: file name} of those written."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    files: dict[str, str] = {}

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
        files[name] = f"{name}.png"

    pred = diag.predictions
    t = np.asarray(pred.t, dtype=float)
    outputs = pred.measured_outputs()
    if len(t) and outputs:
        for name, sl, window in (("fit", slice(None), WHOLE_RUN), ("fit_zoom", *_zoom(diag))):
            save(_fit_plot(plt, diag, outputs, sl, window), name)
        save(_residual_plot(plt, diag, outputs), "residuals")
    ra = diag.residual_analysis
    # lags count samples of the grid the predictions are on: shown in ms
    lag_scale, lag_unit = (1e3 * float(t[1] - t[0]), "ms") if len(t) > 1 else (1.0, "samples")
    if ra is not None and len(ra.lags) and ra.acf:
        save(_acf_plot(plt, ra, lag_scale, lag_unit), "acf")
    if ra is not None and len(ra.lags) and ra.ccf and any(ra.ccf.values()):
        save(_ccf_plot(plt, ra, lag_scale, lag_unit), "ccf")
    win = diag.strongest
    if win is not None and win.signature.present:
        fig, ax = plt.subplots(figsize=(8, 3.6))
        draw_signature(ax, win.signature)
        save(fig, "signature")
    sigs = [c for c in diag.candidates if not c.signature.empty]
    if sigs:
        cols = 3
        rows = math.ceil(len(sigs) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(11, 2.9 * rows), squeeze=False)
        for ax in axes.ravel():
            ax.set_axis_off()
        for ax, c in zip(axes.ravel(), sigs, strict=False):
            ax.set_axis_on()
            draw_signature(ax, c.signature, small=True, label=c.effect)
        save(fig, "signatures")
    return files


def _zoom(diag: Diagnosis) -> tuple[slice, str]:
    """A window where the baseline is furthest off: 10 % of the run, at least 2 s."""
    pred = diag.predictions
    t = np.asarray(pred.t, dtype=float)
    err = np.zeros(len(t))
    for k in pred.measured_outputs():
        m = np.asarray(pred.of(k, "measured"), dtype=float)
        s = np.nanstd(m) or 1.0
        err += np.nan_to_num((m - np.asarray(pred.of(k, "baseline"), dtype=float)) / s) ** 2
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    w = int(min(len(t), max(2.0 / dt, 0.1 * len(t))))
    csum = np.concatenate([[0.0], np.cumsum(err)])
    start = int(np.argmax(csum[w:] - csum[:-w])) if w < len(t) else 0
    zoom = slice(start, start + w)
    return zoom, zoom_window(t[zoom][0], t[zoom][-1])


def _fit_plot(plt: Any, diag: Diagnosis, outputs: list[str], sl: slice, window: str) -> Any:
    pred = diag.predictions
    t = np.asarray(pred.t, dtype=float)
    fig, axes = plt.subplots(len(outputs), 1, figsize=(10, 2.8 * len(outputs)), sharex=True, squeeze=False)
    for ax, k in zip(axes[:, 0], outputs, strict=True):
        for kind in ("measured", "baseline", "extended"):
            y = np.asarray(pred.of(k, kind), dtype=float)
            if len(y) and np.any(np.isfinite(y)):
                ax.plot(t[sl], 1e3 * y[sl], color=COLORS[kind], lw=0.9 if kind == "measured" else 1.1,
                        alpha=0.85, label=MODEL_TEXT[kind])
        ax.set_ylabel(output_label(k))
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(fit_title(window))
    axes[-1, 0].set_xlabel(TIME_LABEL)
    return fig


def _residual_plot(plt: Any, diag: Diagnosis, outputs: list[str]) -> Any:
    pred = diag.predictions
    t = np.asarray(pred.t, dtype=float)
    fig, axes = plt.subplots(len(outputs), 1, figsize=(10, 2.6 * len(outputs)), sharex=True, squeeze=False)
    for ax, k in zip(axes[:, 0], outputs, strict=True):
        m = np.asarray(pred.of(k, "measured"), dtype=float)
        for kind in ("baseline", "extended"):
            y = np.asarray(pred.of(k, kind), dtype=float)
            if len(y) and np.any(np.isfinite(y)):
                ax.plot(t, 1e3 * (m - y), color=COLORS[kind], lw=0.7, alpha=0.8, label=RESIDUAL_TEXT[kind])
        ax.axhline(0, color="#999", lw=0.6)
        ax.set_ylabel(output_label(k, "residual"))
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(RESIDUALS_TITLE)
    axes[-1, 0].set_xlabel(TIME_LABEL)
    return fig


def _acf_plot(plt: Any, ra: Any, lag_scale: float, lag_unit: str) -> Any:
    keys = [k for k in OUTPUTS if k in ra.acf]
    lags = np.asarray(ra.lags, dtype=float)
    fig, axes = plt.subplots(1, len(keys), figsize=(10, 3.2), squeeze=False)
    for ax, k in zip(axes[0], keys, strict=True):
        a = np.asarray(ra.acf[k], dtype=float)
        la = (lags[: len(a)] if len(lags) >= len(a) else np.arange(len(a))) * lag_scale
        ax.vlines(la, 0, a, color=COLORS["baseline"], lw=1.4, label=MODEL_TEXT["baseline"])
        ext = ra.acf_extended.get(k)
        if ext is not None and len(ext) == len(a):
            ax.plot(la, np.asarray(ext, dtype=float), "o", ms=3, color=COLORS["extended"],
                    label=MODEL_TEXT["extended"])
        ax.axhspan(-ra.bound, ra.bound, color="#999", alpha=0.25, label=bound_label(ra.bound))
        ax.axhline(0, color="#666", lw=0.6)
        ax.set_title(acf_title(k))
        ax.set_xlabel(lag_label(lag_unit))
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return fig


def _ccf_plot(plt: Any, ra: Any, lag_scale: float, lag_unit: str) -> Any:
    keys = [k for k in OUTPUTS if k in ra.ccf]
    # inputs the data lacks (all zero: no correlation to show) are left out
    ins = sorted({i for k in keys for i, a in ra.ccf[k].items() if np.any(np.nan_to_num(np.asarray(a)) != 0)})
    fig, axes = plt.subplots(len(keys), max(1, len(ins)), figsize=(10, 2.7 * len(keys)), squeeze=False)
    for r, k in enumerate(keys):
        for c, i in enumerate(ins):
            ax = axes[r, c]
            a = np.asarray(ra.ccf[k].get(i, []), dtype=float)
            if not len(a):
                ax.set_axis_off()
                continue
            la = np.asarray(ra.ccf_lags, dtype=float)
            la = (la[: len(a)] if len(la) >= len(a) else np.arange(len(a)) - len(a) // 2) * lag_scale
            ax.vlines(la, 0, a, color=CCF_COLOR, lw=1.0)
            ax.axhspan(-ra.bound, ra.bound, color="#999", alpha=0.25)
            cb = ra.ccf_bounds.get(k, {}).get(i)
            if cb is not None and np.isfinite(cb):
                ax.axhline(cb, color="#333", lw=0.9, ls="--", label=CCF_BOUND_TEXT)
                ax.axhline(-cb, color="#333", lw=0.9, ls="--")
                if r == 0 and c == 0:
                    ax.legend(fontsize=7)
            ax.axhline(0, color="#666", lw=0.6)
            ax.set_title(ccf_title(k, i), fontsize=9)
            ax.set_xlabel(lag_label(lag_unit), fontsize=8)
            ax.grid(alpha=0.3)
    return fig


def draw_signature(ax: Any, sig: Signature, small: bool = False, label: str | None = None) -> None:
    """Points (x, y) and the lines over them (fit, model: solid; reference: dashed), labelled."""
    n = min(len(sig.x), len(sig.y))
    x, y = np.asarray(sig.x[:n], dtype=float), np.asarray(sig.y[:n], dtype=float)
    lines = {k: np.asarray(v, dtype=float) for k, v in sig.lines.items() if len(v) == n}
    if n > 1 and np.any(np.diff(x) < 0):  # binned evidence that is not in order of x: show it in order
        order = np.argsort(x, kind="stable")
        x, y = x[order], y[order]
        lines = {k: v[order] for k, v in lines.items()}
    kind = sig.facts.get("plot")
    if kind == "scatter" or (kind is None and n > 300):
        ax.plot(x, y, ".", ms=1.5 if small else 2.5, alpha=0.5, color=SIGNATURE_COLOR)
    else:
        ax.plot(x, y, "-o" if n < 60 else "-", ms=3, lw=1.2, color=SIGNATURE_COLOR)
    for key, style in (("y_fit", "-"), ("y_model", "-"), ("y_reference", "--")):
        if key in lines:
            ax.plot(x, lines[key], style, color=LINE_COLOR, lw=1.3, label=LINE_TEXT[key])
            ax.legend(fontsize=7)
    words = signature_text(sig)
    title = f"{label}: {words.title}" if label else words.title
    ax.set_title(textwrap.fill(title, 48 if small else 90), fontsize=9 if small else 11)
    ax.set_xlabel(words.xlabel, fontsize=8 if small else 10)
    ax.set_ylabel(words.ylabel, fontsize=8 if small else 10)
    ax.grid(alpha=0.3)
