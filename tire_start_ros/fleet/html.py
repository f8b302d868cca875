"""The fleet's page: ``RESULTS_DIR/index.html`` and its PNGs, written from the DuckDB store.

Two halves, kept apart on purpose (the project's rule: numbers apart from words):

* :func:`read_figures` queries the store into plain dataclasses (:class:`FleetFigures`): counts,
  fit % lists, the worst bags, the fitted parameters of the most common cause. No labels there.
* :func:`write_index` draws the plots (matplotlib's Agg canvas, no display) and writes the HTML;
  every title, axis label and sentence of the page is in this half.

The page is self-contained: inline CSS, no script, no font or stylesheet from the network, images
as PNG files beside it (relative links), so it opens from a CI artefact or a copied folder.

Which rows count: a bag may have several diagnoses (other parameters or code versions); the page
shows the latest per bag (``finished_at``). Replay comparisons are shown as stored. A bag counts as
failed when it has an error row and no result row for the same job.
"""

from __future__ import annotations

import datetime as dt
import html
import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

OUTPUTS = ("x1", "x2")
MODELS = ("baseline", "extended", "reference")
NOT_AN_EFFECT = ("none", "unexplained")  # causes with no fitted parameters to plot
WORST_COUNT = 10
MAX_LISTED = 50  # rows of a per-bag table on the page (a fleet has thousands; the store has them all)
MAX_PARAMS_PLOTTED = 4
UNKNOWN_VEHICLE = ""  # neither metadata nor a namespace names one
# A diagnosis made on what a cut or damaged file still held: its result carries the reader's
# recovery note. The same two phrases as ``fleet.summary.LATEST`` (its ``partly_read``; a test
# checks that they agree), from ``bags/mcap_file.py``.
PARTLY_READ_MARKERS = ("(truncated or unfinished)", "corrupt chunk at byte")

# ============================================================================ numbers


@dataclass(frozen=True)
class FailedBag:
    """One bag that has an error and no result for that job."""

    path: str
    job: str
    error: str
    attempts: int | None
    reason: str | None = None  # the store's short classification, when it has one


@dataclass(frozen=True)
class DiagnosedBag:
    """The latest diagnosis of one bag: fit % per model and output (None where not measured)."""

    bag_hash: str
    path: str
    vehicle: str
    cause: str
    causes: tuple[str, ...]
    fit: dict[str, dict[str, float | None]]  # model -> output -> fit %
    tire_temperature_c: float | None
    start_time: float | None
    # None: read whole; else the reader's note on what was lost ("" when the result holds the
    # marker but no note names it)
    partly_read: str | None = None

    def worst_fit(self) -> float | None:
        """The lowest extended fit % over the outputs (baseline where no extended): how badly the
        best model the diagnosis found still misses this bag."""
        for model in ("extended", "baseline"):
            vals = [v for v in self.fit[model].values() if v is not None]
            if vals:
                return min(vals)
        return None


@dataclass(frozen=True)
class ParamPoint:
    """One fitted parameter of the most common cause on one bag, with what it may depend on."""

    bag_hash: str
    name: str
    value: float
    tire_temperature_c: float | None
    start_time: float | None


@dataclass(frozen=True)
class ReplayTopic:
    """One bag's comparison on one topic (the latest fleet replay)."""

    path: str
    topic: str
    samples: int | None
    max_abs_diff: float | None
    rms_diff: float | None
    worst_time: float | None
    tolerance: float | None
    passed: bool | None

    def excess(self) -> float:
        """max |difference| / tolerance: above 1 fails; the sort key of the worst replays."""
        if self.max_abs_diff is None or not math.isfinite(self.max_abs_diff):
            return math.inf
        if not self.tolerance:
            return self.max_abs_diff
        return self.max_abs_diff / self.tolerance


@dataclass(frozen=True)
class FleetFigures:
    """Every number on the page, read from the store."""

    bags_total: int
    bags_diagnosed: int
    bags_replayed: int
    failed: list[FailedBag]
    diagnosed: list[DiagnosedBag]
    replays: list[ReplayTopic]
    top_cause: str | None = None
    top_cause_params: list[ParamPoint] = field(default_factory=list)

    def failure_reasons(self) -> list[tuple[str, int]]:
        """Count per error message (its first line, the bag's path taken out), most first."""
        c = Counter(_reason(f) for f in self.failed)
        return sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))

    def cause_counts(self) -> list[tuple[str, int]]:
        c = Counter(d.cause for d in self.diagnosed)
        return sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))

    def cause_by_vehicle(self) -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {}
        for d in self.diagnosed:
            per = out.setdefault(d.vehicle, {})
            per[d.cause] = per.get(d.cause, 0) + 1
        return dict(sorted(out.items()))

    def fit_values(self, model: str, output: str) -> list[float]:
        return [v for d in self.diagnosed
                if (v := d.fit[model].get(output)) is not None and math.isfinite(v)]

    def worst_diagnosed(self, n: int = WORST_COUNT) -> list[DiagnosedBag]:
        ranked = [d for d in self.diagnosed if d.worst_fit() is not None]
        return sorted(ranked, key=lambda d: (d.worst_fit(), d.path))[:n]

    def partly_read(self) -> list[DiagnosedBag]:
        """The diagnosed bags whose file was cut or damaged, by path."""
        return sorted((d for d in self.diagnosed if d.partly_read is not None), key=lambda d: d.path)

    def worst_replays(self, n: int = WORST_COUNT) -> list[ReplayTopic]:
        return sorted(self.replays, key=lambda r: (-r.excess(), r.path, r.topic))[:n]

    def replay_bags_failed(self) -> int:
        return len({r.path for r in self.replays if r.passed is False})


def _reason(f: FailedBag) -> str:
    """The store's reason, else the message's first line with the bag's path taken out."""
    if f.reason:
        return f.reason
    first = (f.error or "").strip().splitlines()[0] if (f.error or "").strip() else "(no message)"
    if f.path:
        first = first.replace(f.path, "BAG")
    return first[:160]


def _num(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _json(text: Any) -> Any:
    if text is None:
        return None
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return None


def _partly_read(result_json: Any) -> str | None:
    """The recovery note of a diagnosis made on a cut or damaged file, else None."""
    text = "" if result_json is None else str(result_json)
    if not any(m in text for m in PARTLY_READ_MARKERS):
        return None
    doc = _json(text)
    notes = doc.get("notes") if isinstance(doc, dict) else None
    hits = [str(n) for n in notes if any(m in str(n) for m in PARTLY_READ_MARKERS)] if isinstance(
        notes, list) else []
    return "; ".join(hits)


def _tables(con: Any) -> set[str]:
    return {r[0] for r in con.execute("SELECT table_name FROM information_schema.tables").fetchall()}


def _rows(con: Any, sql: str, args: list[Any] | None = None) -> list[dict[str, Any]]:
    cur = con.execute(sql, args or [])
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]


def _columns(con: Any, table: str) -> set[str]:
    return {r[0] for r in con.execute("SELECT column_name FROM information_schema.columns "
                                      "WHERE table_name = ?", [table]).fetchall()}


# The rows of each bag's latest replay run (a run: one parameters hash and code version).
_LATEST_REPLAYS = """
    SELECT * EXCLUDE (run_at) FROM (
        SELECT *, max(finished_at) OVER (PARTITION BY bag_hash, params_hash, code_version) AS run_at
        FROM replays)
    QUALIFY dense_rank() OVER (PARTITION BY bag_hash
                               ORDER BY run_at DESC NULLS LAST, params_hash, code_version) = 1
    ORDER BY bag_hash, topic"""


def _key(bag_hash: Any, path: Any) -> str:
    return f"hash:{bag_hash}" if bag_hash else f"path:{path}"


def _cause_params(detail: Any) -> dict[str, float]:
    """A cause's fitted numbers from its detail: ``params``, or for ``parameter_mismatch`` the
    change in % of each constant that moved."""
    if not isinstance(detail, dict):
        return {}
    params = detail.get("params")
    if isinstance(params, dict):
        return {k: v for k, x in params.items() if (v := _num(x)) is not None}
    moved = detail.get("moved")
    if isinstance(moved, dict):
        out = {}
        for k, m in moved.items():
            v = _num(m.get("change_percent")) if isinstance(m, dict) else None
            if v is not None:
                out[f"{k}_change_percent"] = v
        return out
    return {}


def read_figures(store_path: Path) -> FleetFigures:
    """Query the store (read only) into :class:`FleetFigures`; absent or empty tables give empty
    lists, NULL columns give None."""
    import duckdb

    con = duckdb.connect(str(store_path), read_only=True)
    try:
        return _read(con)
    finally:
        con.close()


def _read(con: Any) -> FleetFigures:
    have = _tables(con)
    bags = {r["bag_hash"]: r for r in _rows(con, "SELECT * FROM bags")} if "bags" in have else {}
    diag_rows = _rows(con, """
        SELECT * FROM diagnoses
        QUALIFY row_number() OVER (PARTITION BY bag_hash
                                   ORDER BY finished_at DESC NULLS LAST, code_version, params_hash) = 1
        ORDER BY bag_hash""") if "diagnoses" in have else []
    replay_rows = _rows(con, _LATEST_REPLAYS if "finished_at" in _columns(con, "replays") else
                        "SELECT * FROM replays ORDER BY bag_hash, topic") if "replays" in have else []
    error_rows = _rows(con, """
        SELECT * FROM errors
        QUALIFY row_number() OVER (PARTITION BY coalesce(bag_hash, path), job
                                   ORDER BY finished_at DESC NULLS LAST) = 1
        ORDER BY path, job""") if "errors" in have else []

    def bag_path(h: Any, fallback: Any = "") -> str:
        return str((bags.get(h) or {}).get("path") or fallback or h or "")

    def vehicle(h: Any) -> str:
        b = bags.get(h) or {}
        return str(b.get("vehicle") or UNKNOWN_VEHICLE)  # the store derives it from a namespace

    diagnosed = []
    for r in diag_rows:
        h = r["bag_hash"]
        causes = _json(r.get("causes"))
        fit = {m: {o: _num(r.get(f"{m}_fit_{o}")) for o in OUTPUTS} for m in MODELS}
        diagnosed.append(DiagnosedBag(
            bag_hash=str(h), path=bag_path(h), vehicle=vehicle(h), cause=str(r.get("cause") or "?"),
            causes=tuple(str(c) for c in causes) if isinstance(causes, list) else (),
            fit=fit, tire_temperature_c=_num(r.get("tire_temperature_c")),
            start_time=_num((bags.get(h) or {}).get("start_time")),
            partly_read=_partly_read(r.get("result_json"))))

    replays = [ReplayTopic(
        path=bag_path(r["bag_hash"]), topic=str(r.get("topic") or ""),
        samples=None if r.get("samples") is None else int(r["samples"]),
        max_abs_diff=_num(r.get("max_abs_diff")), rms_diff=_num(r.get("rms_diff")),
        worst_time=_num(r.get("worst_time")), tolerance=_num(r.get("tolerance")),
        passed=None if r.get("passed") is None else bool(r["passed"])) for r in replay_rows]

    done = {("diagnose", d.bag_hash) for d in diagnosed} | {("replay", str(r["bag_hash"]))
                                                             for r in replay_rows}
    failed = [FailedBag(path=bag_path(e.get("bag_hash"), e.get("path")), job=str(e.get("job") or ""),
                        error=str(e.get("error") or ""), reason=e.get("reason"),
                        attempts=None if e.get("attempts") is None else int(e["attempts"]))
              for e in error_rows
              if not (e.get("bag_hash") and (str(e.get("job")), str(e["bag_hash"])) in done)]

    keys = {_key(h, b.get("path")) for h, b in bags.items()}
    keys |= {_key(d.bag_hash, None) for d in diagnosed} | {_key(r["bag_hash"], None) for r in replay_rows}
    keys |= {_key(e.get("bag_hash"), e.get("path")) for e in error_rows}

    top, points = _top_cause_params(con, have, diag_rows, diagnosed)
    return FleetFigures(bags_total=len(keys), bags_diagnosed=len(diagnosed),
                        bags_replayed=len({r["bag_hash"] for r in replay_rows}), failed=failed,
                        diagnosed=diagnosed, replays=replays, top_cause=top, top_cause_params=points)


def _top_cause_params(con: Any, have: set[str], diag_rows: list[dict[str, Any]],
                      diagnosed: list[DiagnosedBag]) -> tuple[str | None, list[ParamPoint]]:
    """The most common named effect (ties: alphabetical) and its fitted parameters per bag: the
    candidate row of that effect for that bag's run, else the diagnosis's detail."""
    counts = Counter(d.cause for d in diagnosed if d.cause not in NOT_AN_EFFECT)
    if not counts:
        return None, []
    top = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[0][0]
    cand: dict[tuple[str, str, str], dict[str, float]] = {}
    if "candidates" in have:
        for r in _rows(con, "SELECT bag_hash, params_hash, code_version, params_json FROM candidates "
                            "WHERE effect = ?", [top]):
            params = _json(r["params_json"])
            if isinstance(params, dict):
                cand[(str(r["bag_hash"]), str(r["params_hash"]), str(r["code_version"]))] = {
                    k: v for k, x in params.items() if (v := _num(x)) is not None}
    points = []
    for r, d in zip(diag_rows, diagnosed, strict=True):
        if d.cause != top:
            continue
        params = cand.get((d.bag_hash, str(r.get("params_hash")), str(r.get("code_version"))))
        if not params:
            params = _cause_params(_json(r.get("detail_json")))
        points += [ParamPoint(d.bag_hash, k, v, d.tire_temperature_c, d.start_time)
                   for k, v in sorted(params.items())]
    return top, points


# ============================================================================ words and pictures

TITLE = "Fleet summary"
MODEL_TEXT = {"baseline": "seed model (nominal constants)", "extended": "extended model (causes kept)",
              "reference": "black-box linear reference"}
OUTPUT_TEXT = {"x1": "wheel x1", "x2": "body x2"}
COLORS = {"baseline": "#d62728", "extended": "#1f77b4", "reference": "#7f7f7f"}
BAR_COLOR = "#3a6ea5"
VEHICLE_UNKNOWN_TEXT = "(not named)"
JOB_TEXT = {"diagnose": "diagnose", "replay": "replay"}
_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:1100px;
color:#222;padding:0 1em;line-height:1.4}
h1{margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:right;vertical-align:top}th{background:#f3f3f3}td.l,th.l{text-align:left}
.muted{color:#666;font-size:.9em}.fail{color:#b00020;font-weight:bold}.ok{color:#18794e}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}code{background:#f6f6f6;padding:0 .2em}
.cards{display:flex;gap:1em;flex-wrap:wrap}.card{border:1px solid #ccc;border-radius:6px;
padding:.5em 1em;min-width:9em}.card b{font-size:1.6em;display:block}
"""


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _f(x: float | None, digits: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _g(x: float | None) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _date(t: float | None) -> str:
    if t is None:
        return "–"
    return dt.datetime.fromtimestamp(t, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def _vehicle(v: str) -> str:
    return v if v else VEHICLE_UNKNOWN_TEXT


def _table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    """An HTML table; the first ``left`` columns are text (left-aligned); cells already escaped."""
    def cls(i: int) -> str:
        return " class='l'" if i < left else ""
    head = "".join(f"<th{cls(i)}>{h}</th>" for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(f"<td{cls(i)}>{c}</td>" for i, c in enumerate(r)) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _quantiles(vals: list[float]) -> list[str]:
    import numpy as np

    if not vals:
        return ["0"] + ["–"] * 5
    q = np.percentile(np.asarray(vals, dtype=float), [0, 25, 50, 75, 100])
    return [str(len(vals))] + [_f(float(x)) for x in q]


def _save(fig: Any, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=100)


def _plot_causes(fig_data: FleetFigures, path: Path) -> bool:
    from matplotlib.figure import Figure

    counts = fig_data.cause_counts()
    if not counts:
        return False
    fig = Figure(figsize=(8, 0.45 * len(counts) + 1.4), layout="constrained")
    ax = fig.add_subplot()
    names = [c for c, _ in counts][::-1]
    ax.barh(names, [n for _, n in counts][::-1], color=BAR_COLOR)
    ax.set_xlabel("bags")
    ax.set_title("Cause named per bag (latest diagnosis)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    _save(fig, path)
    return True


def _plot_fit(fig_data: FleetFigures, path: Path) -> bool:
    import numpy as np
    from matplotlib.figure import Figure

    outs = [o for o in OUTPUTS if fig_data.fit_values("baseline", o) or fig_data.fit_values("extended", o)]
    if not outs:
        return False
    fig = Figure(figsize=(5 * len(outs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(outs), squeeze=False)[0]
    for ax, o in zip(axes, outs, strict=True):
        series = {m: fig_data.fit_values(m, o) for m in ("baseline", "extended")}
        allv = [v for vs in series.values() for v in vs]
        lo, hi = min(allv), max(allv)
        bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 21)
        for m, vs in series.items():
            if vs:
                ax.hist(vs, bins=bins, alpha=0.55, color=COLORS[m], label=f"{MODEL_TEXT[m]} ({len(vs)})")
        ax.set_xlabel(f"fit % of {OUTPUT_TEXT[o]} on the validation data")
        ax.set_ylabel("bags")
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_title(f"{OUTPUT_TEXT[o]}: before and after extension")
        ax.legend(fontsize=8)
    _save(fig, path)
    return True


def _param_axis(points: list[ParamPoint]) -> str | None:
    """What to plot the parameters against: tire temperature where the store has it, else the
    bag's start time (the date), else nothing."""
    if any(p.tire_temperature_c is not None for p in points):
        return "tire_temperature_c"
    if any(p.start_time is not None for p in points):
        return "start_time"
    return None


def _plot_params(fig_data: FleetFigures, path: Path) -> str | None:
    """The fitted parameters of the most common cause; returns the x quantity plotted, or None."""
    from matplotlib.figure import Figure

    points = fig_data.top_cause_params
    axis = _param_axis(points)
    if axis is None:
        return None
    names = sorted({p.name for p in points})[:MAX_PARAMS_PLOTTED]
    fig = Figure(figsize=(4.2 * len(names), 3.4), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, name in zip(axes, names, strict=True):
        sel = [p for p in points if p.name == name and getattr(p, axis) is not None]
        xs = [getattr(p, axis) for p in sel]
        if axis == "start_time":
            xs = [dt.datetime.fromtimestamp(x, dt.timezone.utc) for x in xs]
            ax.tick_params(axis="x", labelrotation=30)
            ax.set_xlabel("bag start time (UTC)")
        else:
            ax.set_xlabel("tire temperature (°C)")
            ax.xaxis.get_major_locator().set_params(nbins=5)
        ax.plot(xs, [p.value for p in sel], "o", color=BAR_COLOR)
        ax.set_ylabel(name)
        ax.set_title(f"{fig_data.top_cause}: {name}", fontsize=10)
    _save(fig, path)
    return axis


def _plot_replays(fig_data: FleetFigures, path: Path) -> bool:
    from matplotlib.figure import Figure

    worst = [r for r in fig_data.worst_replays(20) if math.isfinite(r.excess())]
    if not worst:
        return False
    fig = Figure(figsize=(8, 0.35 * len(worst) + 1.4), layout="constrained")
    ax = fig.add_subplot()
    labels = [f"{Path(r.path).name} {r.topic}" for r in worst][::-1]
    vals = [r.excess() for r in worst][::-1]
    ax.barh(labels, vals, color=["#b00020" if v > 1 else BAR_COLOR for v in vals])
    ax.axvline(1.0, color="#222", lw=1, ls="--")
    if min(vals) > 0 and max(vals) / min(vals) > 100:
        ax.set_xscale("log")  # passes sit decades below the tolerance
    ax.set_xlabel("max |replayed − recorded| / tolerance (above 1 fails)")
    ax.set_title("Replay: the worst bags and topics")
    ax.tick_params(axis="y", labelsize=8)
    _save(fig, path)
    return True


def _img(name: str, alt: str) -> str:
    return f"<img src='{_esc(name)}' alt='{_esc(alt)}'>"


def _cards(f: FleetFigures) -> str:
    items = [("bags", f.bags_total), ("diagnosed", f.bags_diagnosed), ("replayed", f.bags_replayed),
             ("failed", len(f.failed))]
    return "<div class='cards'>" + "".join(
        f"<div class='card'><b>{n}</b>{_esc(label)}</div>" for label, n in items) + "</div>"


def _failed_section(f: FleetFigures) -> str:
    if not f.failed:
        return "<p>No bag failed.</p>"
    reasons = _table(["reason", "bags"], [[_esc(r), str(n)] for r, n in f.failure_reasons()])
    rows = [[_esc(b.path), _esc(JOB_TEXT.get(b.job, b.job)), _esc(b.error.strip()[:300]),
             "–" if b.attempts is None else str(b.attempts)] for b in f.failed[:MAX_LISTED]]
    return (f"<p>{len(f.failed)} bag(s) gave no result; each is a row of the store's "
            "<code>errors</code> table and the run went on.</p>" + reasons
            + _table(["bag", "job", "error", "attempts"], rows, left=3) + _more(len(f.failed)))


def _partly_read_section(f: FleetFigures) -> str:
    """The bags diagnosed on what a cut or damaged file still held; nothing when there are none."""
    cut = f.partly_read()
    if not cut:
        return ""
    rows = [[_esc(d.path), _esc(_vehicle(d.vehicle)), _esc(d.cause),
             _esc(d.partly_read[:300]) if d.partly_read else "–"] for d in cut[:MAX_LISTED]]
    return ("<h2>Partly read bags</h2>"
            f"<p>{len(cut)} bag(s) cut or damaged, diagnosed on what they still held: their "
            "diagnoses count in the tables below, made on less data than was recorded.</p>"
            + _table(["bag", "vehicle", "cause", "what the reader lost"], rows, left=4) + _more(len(cut)))


def _more(n: int) -> str:
    if n <= MAX_LISTED:
        return ""
    return f"<p class='muted'>The first {MAX_LISTED} of {n}; the store has every row.</p>"


def _causes_section(f: FleetFigures, have_plot: bool) -> str:
    if not f.diagnosed:
        return "<p>No diagnosis in this store (run <code>tire-start fleet diagnose</code>).</p>"
    counts = f.cause_counts()
    total = sum(n for _, n in counts)
    table = _table(["cause", "bags", "share"],
                   [[_esc(c), str(n), f"{100 * n / total:.0f} %"] for c, n in counts])
    per = f.cause_by_vehicle()
    causes = [c for c, _ in counts]
    vtable = _table(["vehicle"] + [_esc(c) for c in causes] + ["bags"],
                    [[_esc(_vehicle(v))] + [str(m.get(c, 0)) for c in causes] + [str(sum(m.values()))]
                     for v, m in per.items()])
    plot = _img("cause_counts.png", "cause counts") if have_plot else ""
    return (table + plot + "<h3>Per vehicle</h3><p class='muted'>The vehicle is named by the bag's "
            "metadata or its topics' namespace (a wheel corner's namespace names no car).</p>" + vtable)


def _fit_section(f: FleetFigures, have_plot: bool) -> str:
    if not f.diagnosed:
        return ""
    rows = []
    for o in OUTPUTS:
        for m in MODELS:
            q = _quantiles(f.fit_values(m, o))
            if q[0] != "0":
                rows.append([_esc(OUTPUT_TEXT[o]), _esc(MODEL_TEXT[m])] + q)
    table = _table(["output", "model", "bags", "min", "25 %", "median", "75 %", "max"], rows, left=2)
    plot = _img("fit_histograms.png", "fit % histograms, baseline vs extended") if have_plot else ""
    return ("<h2>Fit % before and after extension</h2><p>fit % = 100·(1 − ‖y − ŷ‖ / ‖y − mean(y)‖) "
            "in pure simulation, on the data each diagnosis held out from its fit.</p>" + table + plot)


def _worst_section(f: FleetFigures) -> str:
    worst = f.worst_diagnosed()
    if not worst:
        return ""
    rows = [[_esc(d.path), _esc(_vehicle(d.vehicle)), _esc(", ".join(d.causes) or d.cause)]
            + [_f(d.fit[m][o]) for m in ("baseline", "extended") for o in OUTPUTS] for d in worst]
    header = ["bag", "vehicle", "causes"] + [f"{m} {o}" for m in ("baseline", "extended") for o in OUTPUTS]
    return ("<h2>The worst bags</h2><p>Lowest fit % of the extended model (the best model the diagnosis "
            "found): the bags it still explains worst.</p>" + _table(header, rows, left=3))


def _params_section(f: FleetFigures, axis: str | None) -> str:
    if f.top_cause is None:
        return ""
    head = f"<h2>Fitted parameters of the most common cause: {_esc(f.top_cause)}</h2>"
    if axis is None:
        return head + ("<p>No fitted parameters with a tire temperature or a start time in the store "
                       "for this cause.</p>")
    against = "the tire temperature" if axis == "tire_temperature_c" else "the bag's start time"
    bags = {}
    for p in f.top_cause_params:
        bags.setdefault(p.bag_hash, {"temp": p.tire_temperature_c, "start": p.start_time})[p.name] = p.value
    names = sorted({p.name for p in f.top_cause_params})
    path_of = {d.bag_hash: d.path for d in f.diagnosed}
    ordered = sorted(bags.items(), key=lambda kv: path_of.get(kv[0], kv[0]))
    rows = [[_esc(path_of.get(h, h)), _f(v["temp"]), _esc(_date(v["start"]))] + [_g(v.get(n)) for n in names]
            for h, v in ordered[:MAX_LISTED]]
    return (head + f"<p>One point per bag where it was named, against {against}.</p>"
            + _img("top_cause_params.png", f"parameters of {f.top_cause}")
            + _table(["bag", "tire temperature (°C)", "start"] + [_esc(n) for n in names], rows, left=1)
            + _more(len(ordered)))


def _replay_section(f: FleetFigures, have_plot: bool) -> str:
    if not f.replays:
        return ""
    n_bad = f.replay_bags_failed()
    verdict = (f"<span class='fail'>{n_bad} of {f.bags_replayed} bag(s) out of tolerance</span>" if n_bad
               else f"<span class='ok'>all {f.bags_replayed} bag(s) within tolerance</span>")
    rows = [[_esc(r.path), _esc(r.topic), "–" if r.samples is None else str(r.samples), _g(r.max_abs_diff),
             _g(r.rms_diff), _f(r.worst_time, 3), _g(r.tolerance),
             "–" if r.passed is None else ("pass" if r.passed else "<span class='fail'>FAIL</span>")]
            for r in f.worst_replays()]
    header = ["bag", "topic", "samples", "max |diff|", "RMS diff", "worst at (s)", "tolerance", ""]
    plot = _img("replay_worst.png", "worst replay differences") if have_plot else ""
    return ("<h2>Replay against the recorded outputs</h2>"
            f"<p>{verdict}. The worst bags and topics, by max difference over tolerance:</p>"
            + _table(header, rows, left=2) + plot)


def write_index(store_path: Path, out_html: Path) -> Path:
    """Write ``out_html`` (normally ``RESULTS_DIR/index.html``) and its PNGs beside it from the
    store at ``store_path``; returns ``out_html``."""
    store_path, out_html = Path(store_path), Path(out_html)
    figures = read_figures(store_path)
    out_dir = out_html.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("cause_counts.png", "fit_histograms.png", "top_cause_params.png", "replay_worst.png"):
        (out_dir / stale).unlink(missing_ok=True)  # a plot with no data now must not show old data
    has_causes = _plot_causes(figures, out_dir / "cause_counts.png")
    has_fit = _plot_fit(figures, out_dir / "fit_histograms.png")
    axis = _plot_params(figures, out_dir / "top_cause_params.png") if figures.top_cause_params else None
    has_replay = _plot_replays(figures, out_dir / "replay_worst.png")
    written = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{TITLE}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{_CSS}</style></head><body>
<h1>{TITLE}</h1>
<p class="muted">From <code>{_esc(store_path.name)}</code>, written {written}.</p>
{_cards(figures)}
<h2>Failed bags</h2>
{_failed_section(figures)}
{_partly_read_section(figures)}
<h2>Causes found</h2>
{_causes_section(figures, has_causes)}
{_fit_section(figures, has_fit)}
{_worst_section(figures)}
{_params_section(figures, axis)}
{_replay_section(figures, has_replay)}
<p class="muted">Written by <code>tire-start fleet summary</code>. The same tables are in the store
(DuckDB) and its Parquet files.</p>
</body></html>
"""
    out_html.write_text(page, encoding="utf-8")
    return out_html
