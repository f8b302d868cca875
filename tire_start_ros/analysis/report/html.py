"""The diagnosis as a self-contained HTML page (``tire-start diagnose --report DIR``): the text part.

``DIR/index.html`` uses inline CSS and only the PNGs beside it, so the folder can be zipped, mailed
or opened offline. The page answers the three questions of the diagnosis in plain words first (how
far the seed's model is from the measurements, which effect explains the difference, how much
better the extended model is on data the fit never saw), then shows the evidence: measured against
baseline against extended (whole run and a zoomed window), the residuals over time, the residual
autocorrelation and input–residual cross-correlation with their 99 % bounds, the winning effect's
signature, every candidate's signature, the candidate table, the recalibrated constants and the
notes of loading and fitting. The page walks the typed :class:`Diagnosis`; the plots and every word
on them are in :mod:`.plots`.

(Just over 400 lines: one page's sections, each a short function in reading order; split further
they would only pass the same diagnosis between more files.)
"""

from __future__ import annotations

import html
import math
import os
from pathlib import Path
from typing import Any

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis.choose import NONE, PARAMETER_MISMATCH, UNEXPLAINED
from tire_start_ros.analysis.diagnosis.result import OUTPUTS, Candidate, Diagnosis, PerOutput
from tire_start_ros.analysis.report.plots import OUTPUT_TEXT, effect_text, signature_text, write_plots
from tire_start_ros.analysis.report.verdict import kept_words, verdict
from tire_start_ros.model.params import MODEL_PARAMETER_NAMES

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


def _fit_phrase(fp: PerOutput) -> str:
    parts = [f"{OUTPUT_TEXT.get(k, k)} {_pct(v)}" for k, v in (fp or {}).items() if v is not None]
    return ", ".join(parts) if parts else "no measured output"


def _named_effect(cause: str) -> bool:
    return cause not in (NONE, PARAMETER_MISMATCH, UNEXPLAINED)


# -- the page ---------------------------------------------------------------------------------
def _summary(diag: Diagnosis, validate_source: str) -> str:
    b, rec = diag.baseline, diag.recalibrated
    bfp, rfp, efp = b.fit_percent, rec.fit_percent, diag.extended.fit_percent
    wp = b.whiteness_p
    bounds = b.cross_correlation_bounds

    white_bad = [k for k, p in wp.items() if p is not None and p < 0.01]
    corr_bad = [
        f"{i} ({OUTPUT_TEXT.get(k, k)} |r| = {_num(v, 2)})"
        for v, k, i in sorted(
            (
                (v, k, i)
                for k, d in b.cross_correlation_max.items()
                for i, v in d.items()
                if v is not None and bounds.get(k, {}).get(i) is not None and v > bounds[k][i]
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
            " They correlate with the inputs beyond the bound that allows for their colour and for "
            "the number of lags tested (99 %): "
            + "; ".join(corr_bad[:4])
            + (" …" if len(corr_bad) > 4 else "")
            + ", so the model misses part of how the system responds to them."
        )

    big = sorted(rec.moved.items(), key=lambda kv: -abs(kv[1].change_percent or 0))
    moved_txt = ", ".join(
        f"{_esc(k)} {float(v.change_percent or 0):+.0f} %"
        for k, v in big[:3]
        if abs(float(v.change_percent or 0)) >= 1
    )
    q2 = (
        f"Refitting the six constants alone gives <b>{_fit_phrase(rfp)}</b>"
        + (f" (largest moves: {moved_txt})" if moved_txt else "")
        + ". "
    )
    cause = diag.cause
    win = diag.strongest
    n_c = len(diag.candidates)
    if cause == NONE:
        q2 += (
            f"None of the {n_c} candidate effects beats that model significantly on held-out data: "
            "the cause is "
            "<span class='cause'>none</span> — the constant-coefficient model explains the data up to noise."
        )
    elif cause == UNEXPLAINED:
        q2 += (
            f"None of the {n_c} candidate effects, alone or together, removes the structure left: the "
            "answer is <span class='cause'>unexplained</span> — " + _esc(getattr(diag.detail, "reason", ""))
            + "."
        )
    elif cause == PARAMETER_MISMATCH:
        q2 += (
            f"No candidate effect beats the recalibrated model significantly ({n_c} tested), but the refit "
            "constants beat the nominal ones: the cause is <span class='cause'>parameter_mismatch</span> — "
            + _esc(effect_text(cause))
            + "."
        )
    else:
        dc = win.delta_criterion if win else None
        q2 += (
            f"Of {n_c} candidate effects tested on top of it, <span class='cause'>{_esc(cause)}</span> "
            "explains "
            f"the difference best: {_esc(effect_text(cause))}."
            + (
                f" It lowers the criterion by {_num(-float(dc), 3)} against the recalibrated model "
                "(lower is better; the criterion penalises each added parameter)."
                if dc is not None
                else ""
            )
        )
        kept = getattr(diag.detail, "causes", [])
        if kept:
            q2 += " Fitted (all kept effects together): " + "; ".join(_esc(kept_words(k)) for k in kept) + "."
        if len(kept) > 1:
            q2 += (f" {len(kept)} effects act together (forward selection: each passed the test on top of "
                   "the others).")
    q3 = (
        f"On the validation data, which the fit never saw ({_esc(diag.validation or validate_source)}): "
        f"seed model <b>{_fit_phrase(bfp)}</b> → recalibrated <b>{_fit_phrase(rfp)}</b> → "
        f"{'extended with ' + _esc(cause) if _named_effect(cause) else 'final model'} "
        f"<b>{_fit_phrase(efp)}</b>"
        + (f"; black-box linear reference <b>{_fit_phrase(diag.reference.fit_percent)}</b>"
           if diag.reference is not None and diag.reference.fit_percent else "")
        + ". " + (_esc(diag.remaining.verdict[0].upper() + diag.remaining.verdict[1:]) + "."
                  if diag.remaining else "")
        + f"<p><b>In short:</b> {_esc(verdict(diag))}</p>"
    )
    return "".join(
        f"<div class='answer'><b class='q'>{q}</b>{a}</div>"
        for q, a in (
            ("1. How far is the seed's model from the measurements, and in what way?", q1),
            ("2. Which physical effect explains the difference?", q2),
            ("3. How much better is the extended model, on data the fit never saw?", q3),
        )
    )


def _fit_table(diag: Diagnosis) -> str:
    rows = [
        ("seed model, nominal constants", diag.baseline.fit_percent),
        ("six constants refit", diag.recalibrated.fit_percent),
        (
            "extended model" + (f" ({diag.extended.effect})" if _named_effect(diag.cause) else ""),
            diag.extended.fit_percent,
        ),
    ]
    if diag.reference is not None and diag.reference.fit_percent:
        rows.append((f"black-box linear reference ({diag.reference.model})", diag.reference.fit_percent))
    keys = [k for k in OUTPUTS if any(k in r for _, r in rows)]
    head = "".join(f"<th>{OUTPUT_TEXT[k]}</th>" for k in keys)
    body = "".join(
        f"<tr><td class='l'>{_esc(n)}</td>" + "".join(f"<td>{_pct(r.get(k))}</td>" for k in keys) + "</tr>"
        for n, r in rows
    )
    return f"<table><tr><th class='l'>fit % on the validation data</th>{head}</tr>{body}</table>"


def _stats_table(diag: Diagnosis) -> str:
    b = diag.baseline
    wp, ccm, bound = b.whiteness_p, b.cross_correlation_max, b.cross_correlation_bound
    bounds = b.cross_correlation_bounds
    keys = [k for k in OUTPUTS if k in wp or k in ccm]
    ins = sorted({i for k in keys for i in ccm.get(k, {})})
    head = "<th class='l'>residual of</th><th>Ljung–Box p (white if ≥ 0.01)</th>" + "".join(
        f"<th>max |r| with {_esc(i)}</th>" for i in ins
    )
    body = ""
    for k in keys:
        cells = ""
        for i in ins:
            v = ccm.get(k, {}).get(i)
            flag = (
                " style='color:#b00;font-weight:600'"
                if (v is not None and bounds.get(k, {}).get(i) is not None and v > bounds[k][i])
                else ""
            )
            cells += f"<td{flag}>{_num(v, 3)}</td>"
        p = wp.get(k)
        pflag = " style='color:#b00;font-weight:600'" if (p is not None and p < 0.01) else ""
        body += f"<tr><td class='l'>{OUTPUT_TEXT.get(k, k)}</td><td{pflag}>{_num(p, 3)}</td>{cells}</tr>"
    return (
        f"<table><tr>{head}</tr>{body}</table><p class='muted'>Seed model with the nominal constants, on the "
        f"validation data. Max |r| over all lags tested; values in red exceed the bound that allows for the "
        "colour of input and residual and for the number of lags tested (99 % family-wise; "
        + ", ".join(f"{OUTPUT_TEXT.get(k, k)}/{_esc(i)} {_num(v, 3)}"
                    for k, d in bounds.items() for i, v in d.items())
        + f"; a white residual at one lag: ±{_num(bound, 3)}).</p>"
    )


def _candidate_table(diag: Diagnosis) -> str:
    cands = diag.candidates
    if not cands:
        return "<p>No candidate effect was fitted.</p>"
    keys = [k for k in OUTPUTS if any(k in c.fit_percent for c in cands)]
    head = (
        "<th>rank</th><th class='l'>effect</th><th class='l'>fitted parameters ± 1σ</th><th>criterion</th>"
        "<th>Δcriterion vs recalibrated</th>" + "".join(f"<th>fit % {OUTPUT_TEXT[k]}</th>" for k in keys)
    )
    body = ""
    for r, c in enumerate(cands, 1):
        params = "<br>".join(_param_text(c, k, v) for k, v in c.params.items()) or "–"
        cls = " class='win'" if c.effect in diag.causes else ""
        body += (
            f"<tr{cls}><td>{r}</td><td class='l'>{_esc(c.effect)}</td><td class='l'>{params}</td>"
            f"<td>{_num(c.criterion, 6)}</td><td>{_num(c.delta_criterion, 4)}</td>"
            + "".join(f"<td>{_pct(c.fit_percent.get(k))}</td>" for k in keys)
            + "</tr>"
        )
    return (
        f"<table><tr>{head}</tr>{body}</table><p class='muted'>Each effect is fitted as an extension of the "
        "recalibrated model on the fit data and scored on the held-out data. Δcriterion &lt; 0 means better "
        "than the recalibrated constant-coefficient model; the penalty for each added parameter is "
        "already in "
        "the criterion. The named cause is highlighted.</p>"
    )


def _param_text(c: Candidate, k: str, v: float) -> str:
    """``name = value ± 1σ unit`` of a candidate's parameter."""
    u = c.uncertainty.get(k)
    unit = c.units.get(k, "")
    return (
        f"{_esc(k)} = {_num(v)}"
        + (f" ± {_num(u)}" if u is not None else "")
        + (f" {_esc(unit)}" if unit else "")
    )


def _params_table(diag: Diagnosis) -> str:
    rec = diag.recalibrated
    fitted = rec.params.as_dict()
    names = [n for n in MODEL_PARAMETER_NAMES if n in fitted or n in rec.moved]
    body = ""
    for n in names:
        m = rec.moved.get(n)
        nominal = m.nominal if m else None
        value = m.fitted if m else fitted.get(n)
        ch = m.change_percent if m else None
        if ch is None and nominal not in (None, 0) and value is not None:
            ch = 100.0 * (float(value) / float(nominal) - 1.0)
        unc = m.uncertainty_percent if m else None
        flag = AT_BOUND_FLAG if n in rec.at_bound else ""
        body += (
            f"<tr><td class='l'>{_esc(n)}</td><td>{_num(nominal)}</td><td>{_num(value)}</td>"
            f"<td>{'–' if ch is None else f'{float(ch):+.1f} %'}{flag}</td>"
            f"<td>{'–' if unc is None or not math.isfinite(float(unc)) else f'± {float(unc):.1f} %'}"
            "</td></tr>"
        )
    warn = ""
    if rec.at_bound:
        warn = (
            "<p><b>Caution:</b> "
            + ", ".join(_esc(n) for n in rec.at_bound)
            + " stopped at the bound of the refit: "
            "their values are then not trustworthy as physical estimates; they may compensate for something "
            "the model's form lacks.</p>"
        )
    return (
        "<table><tr><th class='l'>constant</th><th>nominal (parameter file)</th><th>refit</th>"
        f"<th>change</th><th>1σ (log scale)</th></tr>{body}</table>{warn}"
    )


AT_BOUND_FLAG = " <b title='the refit stopped at its bound'>at the refit's bound</b>"


def _img(files: dict[str, str], key: str, alt: str) -> str:
    return f"<img src='{files[key]}' alt='{_esc(alt)}'>" if key in files else ""


def _detail_table(diag: Diagnosis) -> str:
    detail = diag.detail.to_json()
    if not detail:
        return ""
    rows = "".join(
        f"<tr><td class='l'>{_esc(k)}</td><td class='l'>{_esc(_short(v))}</td></tr>"
        for k, v in detail.items()
    )
    return f"<table>{rows}</table>"


def write_report(
    diagnosis: Diagnosis,
    fit_data: Dataset | None,
    validate_data: Dataset | None,
    out_dir: str | os.PathLike[str],
) -> Path:
    """Write ``out_dir/index.html`` and its PNGs; returns the path of index.html."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = write_plots(diagnosis, out)
    fit_src = (fit_data.source if fit_data is not None else "") or "the fit data"
    val_src = validate_data.source if validate_data is not None else ""
    validation_text = diagnosis.validation or (val_src or f"the last part of {fit_src}")
    win = diagnosis.strongest
    cause = diagnosis.cause

    sig_text = ""
    if win is not None and "signature" in files:
        lead = (
            "The evidence for the named cause"
            if win.effect == cause
            else f"The strongest candidate ({_esc(win.effect)}), shown although it is not significant"
        )
        note = signature_text(win.signature).note
        sig_text = f"<p>{lead}: {_esc(note)}</p>" + _img(files, "signature", "signature")
    notes = diagnosis.notes  # the loader's notes (labelled by the diagnosis) then the method's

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
<p>{_esc(effect_text(cause))}.</p>
{sig_text}
{_detail_table(diagnosis)}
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
