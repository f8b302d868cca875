"""``fleet summary``: the tables people want from a results store.

For each bag the latest diagnosis (or diagnose error) counts, whatever parameters or code made it
(a store can hold several runs; how many parameter sets made the counted ones is said); the replay
part is the latest replay per bag and topic.
"""

from __future__ import annotations

import json
import math
from typing import Any

from tire_start_ros.fleet.store import Store

UNKNOWN_VEHICLE = "(unknown)"
WORST = 10
QUANTILES = (0.0, 0.1, 0.5, 0.9, 1.0)

# The latest diagnose outcome per bag: a diagnosis or an error row, whichever finished last.
LATEST = """
WITH outcome AS (
    SELECT bag_hash, params_hash, params_name, finished_at, cause, causes, baseline_fit_x1, baseline_fit_x2,
           extended_fit_x1, extended_fit_x2, reference_fit_x1, reference_fit_x2, NULL AS reason,
           NULL AS error,
           (result_json LIKE '%(truncated or unfinished)%' OR result_json LIKE '%corrupt chunk at byte%')
               AS partly_read
    FROM diagnoses
    UNION ALL
    SELECT bag_hash, params_hash, NULL, finished_at, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, reason,
           error, NULL
    FROM errors WHERE job = 'diagnose' AND bag_hash IS NOT NULL
), ranked AS (
    SELECT *, row_number() OVER (PARTITION BY bag_hash ORDER BY finished_at DESC) AS k FROM outcome
)
SELECT r.*, b.path, coalesce(b.vehicle, '""" + UNKNOWN_VEHICLE + """') AS vehicle, b.namespace
FROM ranked r JOIN bags b USING (bag_hash) WHERE k = 1 ORDER BY b.path
"""


def _quantiles(values: list[float]) -> dict[str, Any]:
    v = sorted(x for x in values if x is not None and math.isfinite(x))
    if not v:
        return {"n": 0}
    out: dict[str, Any] = {"n": len(v), "mean": sum(v) / len(v)}
    for q in QUANTILES:
        pos = q * (len(v) - 1)
        lo, hi = math.floor(pos), math.ceil(pos)
        out[{0.0: "min", 1.0: "max"}.get(q, f"p{round(q * 100)}")] = v[lo] + (v[hi] - v[lo]) * (pos - lo)
    return out


def summarize(store: Store, worst: int = WORST) -> dict[str, Any]:
    """The summary document (``fleet summary --json``)."""
    cur = store.con.execute(LATEST)
    cols = [d[0] for d in cur.description]
    latest = [dict(zip(cols, r, strict=True)) for r in cur.fetchall()]
    diag = [r for r in latest if r["reason"] is None]
    failed = [r for r in latest if r["reason"] is not None]
    unreadable = store.con.execute(
        "SELECT count(DISTINCT path) FROM errors WHERE job = 'diagnose' AND bag_hash IS NULL "
        "AND path NOT IN (SELECT path FROM bags)").fetchone()[0]
    by_reason: dict[str, int] = {}
    for r in failed:
        by_reason[r["reason"]] = by_reason.get(r["reason"], 0) + 1
    if unreadable:
        by_reason["unreadable bag"] = by_reason.get("unreadable bag", 0) + int(unreadable)
    causes: dict[str, int] = {}
    per_vehicle: dict[str, dict[str, int]] = {}
    effects: dict[str, int] = {}
    for r in diag:
        causes[r["cause"]] = causes.get(r["cause"], 0) + 1
        v = per_vehicle.setdefault(r["vehicle"], {})
        v[r["cause"]] = v.get(r["cause"], 0) + 1
        for e in json.loads(r["causes"] or "[]"):
            effects[e] = effects.get(e, 0) + 1

    def worst_fit(r: dict[str, Any]) -> float:
        fits = [f for f in (r["extended_fit_x1"], r["extended_fit_x2"]) if f is not None]
        return min(fits) if fits else -math.inf

    worst_rows = sorted(diag, key=lambda r: (worst_fit(r), r["path"]))[:worst]
    fits = {f"{kind}_{o}": _quantiles([r[f"{kind}_fit_{o}"] for r in diag])
            for kind in ("baseline", "extended", "reference") for o in ("x1", "x2")}
    names = dict(store.con.execute("SELECT params_hash, any_value(params_name) FROM diagnoses "
                                   "GROUP BY params_hash").fetchall())
    per_set: dict[str, int] = {}
    for r in latest:  # by the hash's first 8 digits and the --params the diagnoses were run with
        name = names.get(r["params_hash"])
        key = str(r["params_hash"])[:8] + (f" ({name})" if name else "")
        per_set[key] = per_set.get(key, 0) + 1
    return {
        "bags": len(latest) + int(unreadable),
        # Each bag's latest diagnosis counts whatever parameters made it: when those differ, say so
        # (found from outside: a rerun of two bags with other parameters changed the causes' counts
        # without a word).
        "parameter_sets": len(per_set),
        "bags_per_parameter_set": dict(sorted(per_set.items(), key=lambda kv: (-kv[1], kv[0]))),
        "diagnosed": len(diag),
        # Diagnosed on what a cut or damaged file still held (the reader's recovery, in the notes):
        # found from outside, the summary did not say so.
        "partly_read": [r["path"] for r in diag if r["partly_read"]],
        "failed": len(failed) + int(unreadable),
        "failures_by_reason": dict(sorted(by_reason.items(), key=lambda kv: (-kv[1], kv[0]))),
        "failures": [{"path": r["path"], "reason": r["reason"], "error": r["error"]} for r in failed],
        "causes": dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0]))),
        "effects_kept": dict(sorted(effects.items(), key=lambda kv: (-kv[1], kv[0]))),
        "causes_per_vehicle": {k: dict(sorted(v.items())) for k, v in sorted(per_vehicle.items())},
        "fit_percent": fits,
        "worst_bags": [{"path": r["path"], "vehicle": r["vehicle"], "cause": r["cause"],
                        "baseline_fit_x1": r["baseline_fit_x1"], "baseline_fit_x2": r["baseline_fit_x2"],
                        "extended_fit_x1": r["extended_fit_x1"], "extended_fit_x2": r["extended_fit_x2"]}
                       for r in worst_rows],
        "replays": _replays(store),
    }


def _replays(store: Store) -> dict[str, Any]:
    """The latest replay per bag and topic (with the tolerance and the parameters it ran with), and
    the bags whose latest replay was an error (no outputs to compare, an unreadable file)."""
    rows = store.con.execute("""
        WITH ranked AS (SELECT *, row_number() OVER (PARTITION BY bag_hash, topic ORDER BY finished_at DESC)
                        AS k FROM replays)
        SELECT b.path, r.topic, r.passed, r.max_abs_diff, r.tolerance, r.params_hash
        FROM ranked r JOIN bags b USING (bag_hash) WHERE k = 1 ORDER BY b.path, r.topic""").fetchall()
    errors = store.con.execute("""
        WITH e AS (SELECT *, row_number() OVER (PARTITION BY path ORDER BY finished_at DESC) AS k
                   FROM errors WHERE job = 'replay')
        SELECT e.path, e.reason, e.error FROM e WHERE k = 1 AND NOT EXISTS (
            SELECT 1 FROM replays r WHERE r.bag_hash = e.bag_hash AND r.finished_at > e.finished_at)
        ORDER BY e.path""").fetchall()
    bags: dict[str, bool] = {}
    for path, _, passed, *_ in rows:
        bags[path] = bags.get(path, True) and bool(passed)
    failing = [{"path": p, "topic": t, "max_abs_diff": d, "tolerance": tol, "params_hash": ph}
               for p, t, ok, d, tol, ph in rows if not ok]
    return {"bags": len(bags), "passed": sum(bags.values()), "failed": len(bags) - sum(bags.values()),
            "failing_topics": failing, "parameter_sets": len({r[5] for r in rows}),
            "errors": [{"path": p, "reason": r, "error": e} for p, r, e in errors]}


def _g(x: Any) -> str:
    return "–" if x is None else f"{x:.3g}"


def _f(x: Any) -> str:
    return "–" if x is None else f"{x:.1f}"


def format_text(doc: dict[str, Any]) -> str:
    """The summary as plain tables for a terminal."""
    rep = doc["replays"]
    replay_only = not doc["bags"] and (rep["bags"] or rep["errors"])
    head = f"bags: {doc['bags']}, diagnosed {doc['diagnosed']}, failed {doc['failed']}"
    if doc.get("parameter_sets", 0) > 1:
        sets = ", ".join(f"{k} {v}" for k, v in doc["bags_per_parameter_set"].items())
        head += (f" (each bag's latest diagnosis, made with {doc['parameter_sets']} different parameter "
                 f"sets: {sets} bag(s))")
    lines = [] if replay_only else [head]
    if doc.get("partly_read"):
        cut = doc["partly_read"]
        lines.append(f"partly read: {len(cut)} bag(s) cut or damaged, diagnosed on what they still held "
                     "(the notes in each result say what was lost): " + ", ".join(cut))
    if doc["failures_by_reason"]:
        lines.append("failures by reason:")
        lines += [f"  {k:<24} {v}" for k, v in doc["failures_by_reason"].items()]
    if doc["causes"]:
        lines.append("causes:")
        lines += [f"  {k:<24} {v}" for k, v in doc["causes"].items()]
    if doc["causes_per_vehicle"]:
        lines.append("causes per vehicle:")
        for veh, counts in doc["causes_per_vehicle"].items():
            lines.append(f"  {veh:<24} " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        if UNKNOWN_VEHICLE in doc["causes_per_vehicle"]:  # found from outside: the label said not why
            lines.append(f"  {UNKNOWN_VEHICLE}: bags whose metadata names no vehicle (rosbag2 custom_data "
                         "vehicle=) and whose topics are under no vehicle namespace")
    if any(q.get("n") for q in doc["fit_percent"].values()):
        lines.append("fit % (validation data)    n      min    p10  median    p90    max")
    for name, q in doc["fit_percent"].items():
        if q.get("n"):
            lines.append(f"  {name:<22} {q['n']:>4} " + " ".join(
                f"{_f(q[k]):>6}" for k in ("min", "p10", "p50", "p90", "max")))
    if doc["worst_bags"]:
        lines.append("worst bags (lowest extended fit %):")
        for r in doc["worst_bags"]:
            lines.append(f"  {r['path']}  {r['cause']}  x1 {_f(r['baseline_fit_x1'])} -> "
                         f"{_f(r['extended_fit_x1'])}, x2 {_f(r['baseline_fit_x2'])} -> "
                         f"{_f(r['extended_fit_x2'])}")
    if rep["bags"] or rep["errors"]:
        sets = f" (latest of {rep['parameter_sets']} parameter sets)" if rep["parameter_sets"] > 1 else ""
        lines.append(f"replays{sets}: {rep['bags']} bag(s) compared, {rep['passed']} within tolerance, "
                     f"{rep['failed']} not; {len(rep['errors'])} could not be replayed")
        lines += [f"  {f['path']}  {f['topic']}  max |diff| {_g(f['max_abs_diff'])} (tolerance "
                  f"{_g(f['tolerance'])}, parameters {str(f['params_hash'])[:8]})"
                  for f in rep["failing_topics"]]
        lines += [f"  {e['path']}  {e['reason']}: {e['error']}" for e in rep["errors"]]
    return "\n".join(lines)
