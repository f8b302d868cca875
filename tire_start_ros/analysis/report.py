"""The diagnosis as a self-contained HTML page with PNG plots (``tire-start diagnose --report DIR``).

``DIR/index.html`` uses inline CSS and only the PNGs beside it, so the folder can be zipped, mailed
or opened offline. The page answers the three questions of the diagnosis in plain words first (how
far the seed's model is from the measurements, which effect explains the difference, how much
better the extended model is on data the fit never saw), then shows the evidence: measured against
baseline against extended (whole run and a zoomed window), the residuals over time, the residual
autocorrelation and input–residual cross-correlation with their 99 % bounds, the winning effect's
signature, every candidate's signature, the candidate table, the recalibrated constants and the
notes of loading and fitting.
"""

from __future__ import annotations

import html
import math
import os
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

# What each effect id means, for a reader who has not read contract §5.
EFFECT_TEXT = {
    "none": "the constant-coefficient model explains the data up to measurement noise",
    "parameter_mismatch": "one or more of the six constants is off; the model's form is right",
    "tire_warmup": "c1 and k1 of the tire follow its temperature and pressure as it warms up",
    "speed_damping": "the tire damping k1 depends on the driving speed (the seed's formula (1))",
    "progressive_stiffness": "the tire force grows faster than linearly with its deflection",
    "tire_liftoff": "the tire leaves the road: the contact force cannot pull",
    "flat_spot": "a once-per-revolution disturbance from a tire flattened while parked, fading as it warms",
    "sensor_delay": "the measurements lag the inputs by a fixed time",
    "damper_friction": "dry (Coulomb) friction in the suspension strut",
}
OUTPUT_TEXT = {"x1": "wheel x1", "x2": "body x2"}
PARAM_ORDER = (
    "wheel_mass",
    "body_mass",
    "tire_stiffness",
    "suspension_stiffness",
    "tire_damping",
    "suspension_damping",
)

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:2em}
.sub{color:#666;margin-top:0}
.answer{background:#f5f8fc;border-left:4px solid #3a6ea5;padding:.6em 1em;margin:.8em 0}
.answer b.q{display:block;color:#3a6ea5;margin-bottom:.2em}
.cause{font-size:1.25em;font-weight:600}
table{border-collapse:collapse;margin:.8em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.3em .6em;text-align:right;vertical-align:top}
th{background:#f0f0f0}td.l,th.l{text-align:left}
tr.win td{background:#eef7ee;font-weight:600}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}
.muted{color:#777;font-size:.9em}code{background:#f3f3f3;padding:0 .2em}
ul.notes li{margin:.2em 0}
"""


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return html.escape(str(x))
    if not math.isfinite(v):
        return "–"
    if v == 0:
        return "0"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


def _pct(x: Any) -> str:
    if x is None:
        return "–"
    v = float(x)
    return "–" if not math.isfinite(v) else f"{v:.1f} %"


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _get(d: Any, *keys: str, default: Any = None) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _fit_phrase(fp: dict) -> str:
    parts = [f"{OUTPUT_TEXT.get(k, k)} {_pct(v)}" for k, v in (fp or {}).items() if v is not None]
    return ", ".join(parts) if parts else "no measured output"


def _arr(x: Any) -> np.ndarray:
    return np.asarray(x if x is not None else [], dtype=float)


# -- plots ------------------------------------------------------------------------------------
def _plots(diag: Any, out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    files: dict[str, str] = {}
    pred = diag.predictions or {}
    t = _arr(pred.get("t"))
    outputs = [k for k in ("x1", "x2") if np.any(np.isfinite(_arr(pred.get(f"{k}_measured"))))]
    colors = {"measured": "#222222", "baseline": "#d62728", "extended": "#1f77b4"}

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        files[name.removesuffix(".png")] = name

    if len(t) and outputs:
        # a zoom window where the baseline is furthest off: 10 % of the run, at least 2 s
        err = np.zeros(len(t))
        for k in outputs:
            r = _arr(pred.get(f"{k}_measured")) - _arr(pred.get(f"{k}_baseline"))
            s = np.nanstd(_arr(pred.get(f"{k}_measured"))) or 1.0
            err += np.nan_to_num(r / s) ** 2
        dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
        w = int(min(len(t), max(2.0 / dt, 0.1 * len(t))))
        csum = np.concatenate([[0.0], np.cumsum(err)])
        start = int(np.argmax(csum[w:] - csum[:-w])) if w < len(t) else 0
        zoom = slice(start, start + w)
        for name, sl, title in (
            ("fit", slice(None), "whole validation run"),
            (
                "fit_zoom",
                zoom,
                f"zoom: {t[zoom][0]:.1f}–{t[zoom][-1]:.1f} s, where the baseline is furthest off",
            ),
        ):
            fig, axes = plt.subplots(
                len(outputs), 1, figsize=(10, 2.8 * len(outputs)), sharex=True, squeeze=False
            )
            for ax, k in zip(axes[:, 0], outputs, strict=True):
                for kind in ("measured", "baseline", "extended"):
                    y = _arr(pred.get(f"{k}_{kind}"))
                    if len(y) and np.any(np.isfinite(y)):
                        ax.plot(
                            t[sl],
                            1e3 * y[sl],
                            color=colors[kind],
                            lw=0.9 if kind == "measured" else 1.1,
                            alpha=0.85,
                            label={
                                "measured": "measured",
                                "baseline": "seed model (nominal)",
                                "extended": "extended model",
                            }[kind],
                        )
                ax.set_ylabel(f"{OUTPUT_TEXT[k]} (mm)")
                ax.grid(alpha=0.3)
                ax.legend(loc="upper right", fontsize=8)
            axes[0, 0].set_title(f"Measured vs models on the validation data ({title})")
            axes[-1, 0].set_xlabel("time (s)")
            save(fig, f"{name}.png")

        fig, axes = plt.subplots(
            len(outputs), 1, figsize=(10, 2.6 * len(outputs)), sharex=True, squeeze=False
        )
        for ax, k in zip(axes[:, 0], outputs, strict=True):
            m = _arr(pred.get(f"{k}_measured"))
            for kind in ("baseline", "extended"):
                y = _arr(pred.get(f"{k}_{kind}"))
                if len(y) and np.any(np.isfinite(y)):
                    ax.plot(
                        t,
                        1e3 * (m - y),
                        color=colors[kind],
                        lw=0.7,
                        alpha=0.8,
                        label=f"measured − {'seed model' if kind == 'baseline' else 'extended model'}",
                    )
            ax.axhline(0, color="#999", lw=0.6)
            ax.set_ylabel(f"{OUTPUT_TEXT[k]} residual (mm)")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
        axes[0, 0].set_title("Residuals over time (validation data)")
        axes[-1, 0].set_xlabel("time (s)")
        save(fig, "residuals.png")

    ra = diag.residual_analysis or {}
    lags = _arr(ra.get("lags"))
    bound = ra.get("bound")
    acf = ra.get("acf") or {}
    ccf = ra.get("ccf") or {}
    # lags count samples of the grid the predictions are on: shown in ms
    lag_scale, lag_unit = (1e3 * float(t[1] - t[0]), "ms") if len(t) > 1 else (1.0, "samples")
    acf_ext = ra.get("acf_extended") or {}
    if len(lags) and acf:
        keys = [k for k in ("x1", "x2") if k in acf]
        fig, axes = plt.subplots(1, len(keys), figsize=(10, 3.2), squeeze=False)
        for ax, k in zip(axes[0], keys, strict=True):
            a = _arr(acf[k])
            la = (lags[: len(a)] if len(lags) >= len(a) else np.arange(len(a))) * lag_scale
            ax.vlines(la, 0, a, color="#d62728", lw=1.4, label="seed model (nominal)")
            if k in acf_ext and len(acf_ext[k]) == len(a):
                ax.plot(la, _arr(acf_ext[k]), "o", ms=3, color="#1f77b4", label="extended model")
            if bound is not None:
                ax.axhspan(-bound, bound, color="#999", alpha=0.25, label=f"99 % bound ±{bound:.3g}")
            ax.axhline(0, color="#666", lw=0.6)
            ax.set_title(f"Autocorrelation of the {OUTPUT_TEXT.get(k, k)} residual")
            ax.set_xlabel(f"lag ({lag_unit})")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        save(fig, "acf.png")
    if len(lags) and ccf and any(ccf.values()):
        keys = [k for k in ("x1", "x2") if k in ccf]
        # inputs the data lacks (all zero: no correlation to show) are left out
        ins = sorted({i for k in keys for i, a in ccf[k].items() if np.any(np.nan_to_num(_arr(a)) != 0)})
        fig, axes = plt.subplots(len(keys), max(1, len(ins)), figsize=(10, 2.7 * len(keys)), squeeze=False)
        for r, k in enumerate(keys):
            for c, i in enumerate(ins):
                ax = axes[r, c]
                a = _arr(ccf[k].get(i))
                if not len(a):
                    ax.set_axis_off()
                    continue
                la = np.asarray(ra.get("ccf_lags", lags), dtype=float)
                la = (la[: len(a)] if len(la) >= len(a) else np.arange(len(a)) - len(a) // 2) * lag_scale
                ax.vlines(la, 0, a, color="#b5523a", lw=1.0)
                if bound is not None:
                    ax.axhspan(-bound, bound, color="#999", alpha=0.25)
                ax.axhline(0, color="#666", lw=0.6)
                ax.set_title(f"seed model's {OUTPUT_TEXT.get(k, k)} residual × {i}", fontsize=9)
                ax.set_xlabel(f"lag ({lag_unit})", fontsize=8)
                ax.grid(alpha=0.3)
        save(fig, "ccf.png")

    cands = list(diag.candidates or [])
    win = _winner(diag)
    if win is not None and win.get("signature"):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        _signature(ax, win["signature"])
        save(fig, "signature.png")
    sigs = [c for c in cands if c.get("signature") and len(c["signature"].get("x") or [])]
    if sigs:
        cols = 3
        rows = math.ceil(len(sigs) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(11, 2.9 * rows), squeeze=False)
        for ax in axes.ravel():
            ax.set_axis_off()
        for ax, c in zip(axes.ravel(), sigs, strict=False):
            ax.set_axis_on()
            _signature(ax, c["signature"], small=True, label=c.get("effect"))
        save(fig, "signatures.png")
    return files


def _signature(ax: Any, sig: dict, small: bool = False, label: str | None = None) -> None:
    x = _arr(sig.get("x"))
    y = _arr(sig.get("y"))
    n = min(len(x), len(y))
    x, y = x[:n], y[:n]
    if n > 1 and np.any(np.diff(x) < 0):  # binned evidence that is not in order of x: show it in order
        order = np.argsort(x, kind="stable")
        x, y = x[order], y[order]
        sig = {k: (list(np.asarray(v)[order]) if k.startswith("y_") and v is not None and len(v) == n else v)
               for k, v in sig.items()}
    kind = sig.get("kind")
    if kind == "scatter" or (kind is None and n > 300):
        ax.plot(x, y, ".", ms=1.5 if small else 2.5, alpha=0.5, color="#3a6ea5")
    else:
        ax.plot(x, y, "-o" if n < 60 else "-", ms=3, lw=1.2, color="#3a6ea5")
    for key, style in (("y_fit", "-"), ("y_model", "-"), ("y_reference", "--")):
        if sig.get(key) is not None and len(sig[key]) == n:
            ax.plot(x, _arr(sig[key]), style, color="#d62728", lw=1.3, label=key.removeprefix("y_"))
            ax.legend(fontsize=7)
    title = sig.get("title", "")
    title = f"{label}: {title}" if label else title
    ax.set_title(textwrap.fill(title, 48 if small else 90), fontsize=9 if small else 11)
    ax.set_xlabel(sig.get("xlabel", ""), fontsize=8 if small else 10)
    ax.set_ylabel(sig.get("ylabel", ""), fontsize=8 if small else 10)
    ax.grid(alpha=0.3)


def _winner(diag: Any) -> dict | None:
    cands = list(diag.candidates or [])
    for c in cands:
        if c.get("effect") == diag.cause:
            return c
    return cands[0] if cands else None


# -- the page ---------------------------------------------------------------------------------
def _summary(diag: Any, validate_source: str) -> str:
    b = diag.baseline or {}
    rec = diag.recalibrated or {}
    ext = diag.extended or {}
    bfp, rfp, efp = b.get("fit_percent") or {}, rec.get("fit_percent") or {}, ext.get("fit_percent") or {}
    wp = b.get("whiteness_p") or {}
    ccm = b.get("cross_correlation_max") or {}
    bound = b.get("cross_correlation_bound")

    white_bad = [k for k, p in wp.items() if p is not None and p < 0.01]
    corr_bad = [
        f"{i} ({OUTPUT_TEXT.get(k, k)} |r| = {_num(v, 2)})"
        for v, k, i in sorted(
            (
                (v, k, i)
                for k, d in ccm.items()
                for i, v in (d or {}).items()
                if v is not None and bound is not None and v > bound
            ),
            reverse=True,
        )
    ]
    q1 = (
        f"On {_esc(diag.validation or validate_source)}, the seed's constant-coefficient model with the "
        "given "
        f"parameters reaches a fit of <b>{_fit_phrase(bfp)}</b> (100 % = exact, 0 % = no better than the "
        "measurement's mean, negative = worse than that), in pure simulation."
    )
    if white_bad:
        q1 += (
            " Its residuals are <b>not white</b> (Ljung–Box p below 0.01 for "
            + ", ".join(OUTPUT_TEXT.get(k, k) for k in white_bad)
            + "): what is left over has structure a model could explain."
        )
    elif wp:
        q1 += " Its residuals pass the whiteness test (Ljung–Box p ≥ 0.01)."
    if corr_bad:
        q1 += (
            f" They correlate with the inputs beyond the 99 % bound (±{_num(bound, 2)}): "
            + "; ".join(corr_bad[:4])
            + (" …" if len(corr_bad) > 4 else "")
            + ", so the model misses part of how the system responds to them."
        )

    moved = rec.get("moved") or {}
    big = sorted(moved.items(), key=lambda kv: -abs(kv[1].get("change_percent") or 0))
    moved_txt = ", ".join(
        f"{_esc(k)} {float(v.get('change_percent') or 0):+.0f} %"
        for k, v in big[:3]
        if abs(float(v.get("change_percent") or 0)) >= 1
    )
    q2 = (
        f"Refitting the six constants alone gives <b>{_fit_phrase(rfp)}</b>"
        + (f" (largest moves: {moved_txt})" if moved_txt else "")
        + ". "
    )
    cause = diag.cause
    win = _winner(diag)
    n_c = len(diag.candidates or [])
    if cause == "none":
        q2 += (
            f"None of the {n_c} candidate effects beats that model significantly on held-out data: "
            "the cause is "
            "<span class='cause'>none</span> — the constant-coefficient model explains the data up to noise."
        )
    elif cause == "parameter_mismatch":
        q2 += (
            f"No candidate effect beats the recalibrated model significantly ({n_c} tested), but the refit "
            "constants beat the nominal ones: the cause is <span class='cause'>parameter_mismatch</span> — "
            + _esc(EFFECT_TEXT[cause])
            + "."
        )
    else:
        dc = win.get("delta_criterion") if win else None
        q2 += (
            f"Of {n_c} candidate effects tested on top of it, <span class='cause'>{_esc(cause)}</span> "
            "explains "
            f"the difference best: {_esc(EFFECT_TEXT.get(cause, cause))}."
            + (
                f" It lowers the criterion by {_num(-float(dc), 3)} against the recalibrated model "
                "(lower is better; the criterion penalises each added parameter)."
                if dc is not None
                else ""
            )
        )
        if win and win.get("params"):
            q2 += " Fitted: " + ", ".join(_param_text(win, k, v) for k, v in win["params"].items()) + "."
    q3 = (
        f"On the validation data, which the fit never saw ({_esc(diag.validation or validate_source)}): "
        f"seed model <b>{_fit_phrase(bfp)}</b> → recalibrated <b>{_fit_phrase(rfp)}</b> → "
        f"{'extended with ' + _esc(cause) if cause not in ('none', 'parameter_mismatch') else 'final model'} "
        f"<b>{_fit_phrase(efp)}</b>."
    )
    return "".join(
        f"<div class='answer'><b class='q'>{q}</b>{a}</div>"
        for q, a in (
            ("1. How far is the seed's model from the measurements, and in what way?", q1),
            ("2. Which physical effect explains the difference?", q2),
            ("3. How much better is the extended model, on data the fit never saw?", q3),
        )
    )


def _fit_table(diag: Any) -> str:
    rows = [
        ("seed model, nominal constants", _get(diag.baseline, "fit_percent") or {}),
        ("six constants refit", _get(diag.recalibrated, "fit_percent") or {}),
        (
            "extended model"
            + (f" ({diag.cause})" if diag.cause not in ("none", "parameter_mismatch") else ""),
            _get(diag.extended, "fit_percent") or {},
        ),
    ]
    keys = [k for k in ("x1", "x2") if any(k in r for _, r in rows)]
    head = "".join(f"<th>{OUTPUT_TEXT[k]}</th>" for k in keys)
    body = "".join(
        f"<tr><td class='l'>{_esc(n)}</td>" + "".join(f"<td>{_pct(r.get(k))}</td>" for k in keys) + "</tr>"
        for n, r in rows
    )
    return f"<table><tr><th class='l'>fit % on the validation data</th>{head}</tr>{body}</table>"


def _stats_table(diag: Any) -> str:
    b = diag.baseline or {}
    wp = b.get("whiteness_p") or {}
    ccm = b.get("cross_correlation_max") or {}
    bound = b.get("cross_correlation_bound")
    keys = [k for k in ("x1", "x2") if k in wp or k in ccm]
    ins = sorted({i for k in keys for i in (ccm.get(k) or {})})
    head = "<th class='l'>residual of</th><th>Ljung–Box p (white if ≥ 0.01)</th>" + "".join(
        f"<th>max |r| with {_esc(i)}</th>" for i in ins
    )
    body = ""
    for k in keys:
        cells = ""
        for i in ins:
            v = _get(ccm, k, i)
            flag = (
                " style='color:#b00;font-weight:600'"
                if (v is not None and bound is not None and v > bound)
                else ""
            )
            cells += f"<td{flag}>{_num(v, 3)}</td>"
        p = wp.get(k)
        pflag = " style='color:#b00;font-weight:600'" if (p is not None and p < 0.01) else ""
        body += f"<tr><td class='l'>{OUTPUT_TEXT.get(k, k)}</td><td{pflag}>{_num(p, 3)}</td>{cells}</tr>"
    return (
        f"<table><tr>{head}</tr>{body}</table><p class='muted'>Seed model with the nominal constants, on the "
        f"validation data. 99 % bound on |r| for white residuals: ±{_num(bound, 3)}; values in red exceed "
        "their bound.</p>"
    )


def _candidate_table(diag: Any) -> str:
    cands = list(diag.candidates or [])
    if not cands:
        return "<p>No candidate effect was fitted.</p>"
    keys = [k for k in ("x1", "x2") if any(k in (c.get("fit_percent") or {}) for c in cands)]
    head = (
        "<th>rank</th><th class='l'>effect</th><th class='l'>fitted parameters ± 1σ</th><th>criterion</th>"
        "<th>Δcriterion vs recalibrated</th>" + "".join(f"<th>fit % {OUTPUT_TEXT[k]}</th>" for k in keys)
    )
    body = ""
    for r, c in enumerate(cands, 1):
        params = "<br>".join(_param_text(c, k, v) for k, v in (c.get("params") or {}).items()) or "–"
        cls = " class='win'" if c.get("effect") == diag.cause else ""
        body += (
            f"<tr{cls}><td>{r}</td><td class='l'>{_esc(c.get('effect'))}</td><td class='l'>{params}</td>"
            f"<td>{_num(c.get('criterion'), 6)}</td><td>{_num(c.get('delta_criterion'), 4)}</td>"
            + "".join(f"<td>{_pct((c.get('fit_percent') or {}).get(k))}</td>" for k in keys)
            + "</tr>"
        )
    return (
        f"<table><tr>{head}</tr>{body}</table><p class='muted'>Each effect is fitted as an extension of the "
        "recalibrated model on the fit data and scored on the held-out data. Δcriterion &lt; 0 means better "
        "than the recalibrated constant-coefficient model; the penalty for each added parameter is "
        "already in "
        "the criterion. The named cause is highlighted.</p>"
    )


def _param_text(c: dict, k: str, v: Any) -> str:
    """``name = value ± 1σ unit`` of a candidate's parameter."""
    u = (c.get("uncertainty") or {}).get(k)
    unit = (c.get("units") or {}).get(k, "")
    return (
        f"{_esc(k)} = {_num(v)}"
        + (f" ± {_num(u)}" if u is not None else "")
        + (f" {_esc(unit)}" if unit else "")
    )


def _bounds() -> dict:
    try:
        from tire_start_ros.analysis.diagnose import FACTOR_BOUNDS
    except ImportError:
        return {}
    return dict(FACTOR_BOUNDS)


def _params_table(diag: Any) -> str:
    rec = diag.recalibrated or {}
    moved = rec.get("moved") or {}
    fitted = rec.get("params") or {}
    names = [n for n in PARAM_ORDER if n in fitted or n in moved] + [
        n for n in list(fitted) + list(moved) if n not in PARAM_ORDER
    ]
    names = list(dict.fromkeys(names))
    if not names:
        return "<p>No recalibration was reported.</p>"
    body = ""
    bounds = _bounds()
    at_bound: list[str] = []
    for n in names:
        m = moved.get(n) or {}
        nominal = m.get("nominal")
        value = m.get("fitted", fitted.get(n))
        ch = m.get("change_percent")
        if ch is None and nominal not in (None, 0) and value is not None:
            ch = 100.0 * (float(value) / float(nominal) - 1.0)
        unc = m.get("uncertainty_percent")
        flag = ""
        lo_hi = bounds.get(n)
        if lo_hi and nominal and value is not None:
            ratio = float(value) / float(nominal)
            if any(abs(ratio / b - 1.0) < 0.01 for b in lo_hi):
                flag = " <b title='the refit stopped at its bound'>at the refit's bound</b>"
                at_bound.append(n)
        body += (
            f"<tr><td class='l'>{_esc(n)}</td><td>{_num(nominal)}</td><td>{_num(value)}</td>"
            f"<td>{'–' if ch is None else f'{float(ch):+.1f} %'}{flag}</td>"
            f"<td>{'–' if unc is None or not math.isfinite(float(unc)) else f'± {float(unc):.1f} %'}"
            "</td></tr>"
        )
    warn = ""
    if at_bound:
        warn = (
            "<p><b>Caution:</b> "
            + ", ".join(_esc(n) for n in at_bound)
            + " stopped at the bound of the refit: "
            "their values are then not trustworthy as physical estimates; they may compensate for something "
            "the model's form lacks.</p>"
        )
    return (
        "<table><tr><th class='l'>constant</th><th>nominal (parameter file)</th><th>refit</th>"
        f"<th>change</th><th>1σ (log scale)</th></tr>{body}</table>{warn}"
    )


def _img(files: dict[str, str], key: str, alt: str) -> str:
    return f"<img src='{files[key]}' alt='{_esc(alt)}'>" if key in files else ""


def write_report(
    diagnosis: Any, fit_data: Any, validate_data: Any, out_dir: str | os.PathLike[str]
) -> Path:
    """Write ``out_dir/index.html`` and its PNGs; returns the path of index.html."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = _plots(diagnosis, out)
    fit_src = getattr(fit_data, "source", "") or "the fit data"
    val_src = getattr(validate_data, "source", "") if validate_data is not None else ""
    validation_text = diagnosis.validation or (val_src or f"the last part of {fit_src}")
    win = _winner(diagnosis)
    cause = diagnosis.cause
    detail = diagnosis.detail or {}

    notes: list[str] = []
    for label, d in (("fit data", fit_data), ("validation data", validate_data)):
        for n in (getattr(d, "notes", None) or []) if d is not None else []:
            notes.append(f"{label}: {n}")
    for n in diagnosis.notes or []:
        if n not in notes:
            notes.append(n)

    sig_text = ""
    if win is not None and "signature" in files:
        sig = win.get("signature") or {}
        lead = (
            "The evidence for the named cause"
            if win.get("effect") == cause
            else f"The strongest candidate ({_esc(win.get('effect'))}), shown although it is not significant"
        )
        sig_text = f"<p>{lead}: {_esc(sig.get('note', ''))}</p>" + _img(files, "signature", "signature")
    detail_html = ""
    if detail:
        detail_html = (
            "<table>"
            + "".join(
                f"<tr><td class='l'>{_esc(k)}</td><td class='l'>{_esc(_short(v))}</td></tr>"
                for k, v in detail.items()
            )
            + "</table>"
        )

    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>tire-start diagnose: {_esc(cause)}</title>
<style>{_CSS}</style></head><body>
<h1>What the seed's model gets wrong, and why</h1>
<p class="sub">Diagnosis of <code>{_esc(fit_src)}</code>; validated on <code>{_esc(validation_text)}</code>.
Named cause: <b>{_esc(cause)}</b>.</p>
{_summary(diagnosis, validation_text)}
<h2>Fit on the validation data</h2>
{_fit_table(diagnosis)}
<p class="muted">fit % = 100·(1 − ‖y − ŷ‖ / ‖y − mean(y)‖) in pure simulation (the model sees only the inputs,
never the measured outputs). The numbers can be recomputed from <code>--predictions</code>.</p>
<h2>Measured against the models</h2>
{_img(files, "fit", "measured vs baseline vs extended")}
{_img(files, "fit_zoom", "zoomed window")}
<h2>Residuals over time</h2>
<p>What each model leaves unexplained. Structure here (drifts, bursts, a period) is what the diagnosis looks
for.</p>
{_img(files, "residuals", "residuals")}
<h2>Are the residuals white, and do they still depend on the inputs?</h2>
<p>For a model that explains the data up to noise, the residual autocorrelation stays inside the grey 99 %
band at every lag but zero, and so does its cross-correlation with every input. Bars far outside the band are
dynamics the model misses.</p>
{_stats_table(diagnosis)}
{_img(files, "acf", "residual autocorrelation")}
{_img(files, "ccf", "input-residual cross-correlation")}
<h2>The evidence for the cause: {_esc(cause)}</h2>
<p>{_esc(EFFECT_TEXT.get(cause, ""))}.</p>
{sig_text}
{detail_html}
<h2>Candidate effects</h2>
{_candidate_table(diagnosis)}
<h3>Every candidate's signature</h3>
<p class="muted">A cheap test per effect, computed on the validation data from each candidate's fit, for the
reader to see what each effect would look like in the data.</p>
{_img(files, "signatures", "signatures of every candidate")}
<h2>Recalibrated constants</h2>
<p>Before blaming any physical effect, the six constants are refit (bounded, in log space), so a wrong
constant is not mistaken for an effect.</p>
{_params_table(diagnosis)}
<h2>Notes</h2>
<p class="muted">What loading and fitting did to the data (resampling, gaps, windowing, skipped
candidates).</p>
<ul class="notes">{"".join(f"<li>{_esc(n)}</li>" for n in notes) or "<li>none</li>"}</ul>
<p class="muted">Written by <code>tire-start diagnose</code>.</p>
</body></html>
"""
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    return index


def _short(v: Any) -> str:
    if isinstance(v, float):
        return _num(v)
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_short(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(_short(x) for x in v[:12]) + (" …" if len(v) > 12 else "")
    return str(v)


__all__ = ["EFFECT_TEXT", "write_report"]
