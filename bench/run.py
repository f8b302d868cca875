"""Run every benchmark and write bench/RESULTS.md: ``python -m bench.run [--quick] [--only NAME]``.

Each benchmark is a module ``bench/bench_<name>.py`` listed in :data:`MODULES` with
``run(quick: bool = False) -> dict`` returning one section::

    {"title": str,
     "description": str,                                    # optional markdown paragraph
     "tables": [{"caption": str, "header": [...], "rows": [[...], ...]}],
     "checks": [{"goal": str, "value": str, "passed": bool | None}],  # None: not measured
     "notes": [str]}

A module that returns another dict shape is shown as a key/value table. A module that is not
there (yet) is skipped with a note. Comparisons are measured side by side inside each module.
A full run writes bench/RESULTS.md; ``--quick`` or ``--only`` write bench/RESULTS.partial.md
unless ``--out`` says otherwise, so a smoke run never overwrites the full figures. ``--only NAME
--merge`` puts the new sections into bench/RESULTS.md in place of the old ones (and their rows of
the goal summary), each marked with the date and load of its own run, so one benchmark can be
rerun after a change without running all of them.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import inspect
import os
import platform
import sys
import time
import traceback
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
# Fixed order. Later benchmarks (node, recording, replay, diagnose) are added here.
MODULES: tuple[str, ...] = ("simulate", "cli", "accuracy", "warmup", "bags", "replay", "node",
                           "diagnose", "fleet")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _ram() -> str:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return f"{int(line.split()[1]) / 1024**2:.1f} GiB"
    except OSError:
        pass
    return "unknown"


def _version(mod: str) -> str:
    try:
        return str(importlib.import_module(mod).__version__)
    except Exception as e:  # noqa: BLE001 - report, do not fail the run
        return f"unavailable ({type(e).__name__})"


def _load() -> str:
    """1, 5, 15 min load average: above the core count means the figures share the CPU."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "-"


def machine_info() -> dict[str, str]:
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count() or 0
    load = _load()
    return {
        "Date (UTC)": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S"),
        "CPU": _cpu_model(),
        "Cores": f"{os.cpu_count()} logical, {affinity} usable by this process",
        "RAM": _ram(),
        "OS": platform.platform(),
        "Python": f"{platform.python_implementation()} {platform.python_version()}",
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "tire_start_ros": _version("tire_start_ros"),
        "BLAS threads env": ", ".join(
            f"{k}={os.environ[k]}" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                              "MKL_NUM_THREADS") if k in os.environ
        ) or "not set (library default)",
        "Load average at start (1, 5, 15 min)": load,
    }


def _cell(x: Any) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.0f}" if x.is_integer() else f"{x:.4g}"
    return str(x)


def _table(header: list[Any], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(_cell(h) for h in header) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return out


def _verdict(check: dict) -> str:
    """PASS / FAIL, or for ``passed`` None: "not measured", or "figure" when a value was measured
    against no threshold (the highest sustained rate, say)."""
    passed = check.get("passed")
    if passed is not None:
        return "PASS" if passed else "FAIL"
    value = str(check.get("value", ""))
    return "not measured" if not value or value.startswith("not measured") else "figure (no threshold)"


def render_section(name: str, sec: dict[str, Any], seconds: float) -> list[str]:
    lines = [f"## {sec.get('title', name)}", "",
             f"_Module `bench/bench_{name}.py`, {seconds:.0f} s._", ""]
    if sec.get("description"):
        lines += [sec["description"], ""]
    tables = list(sec.get("tables", []))
    if "rows" in sec:  # one-table shorthand
        tables.insert(0, {"caption": sec.get("caption", ""), "header": sec.get("header", []),
                          "rows": sec["rows"]})
    known = {"title", "description", "tables", "checks", "notes", "rows", "header", "caption"}
    extra = {k: v for k, v in sec.items() if k not in known}
    if not tables and extra:
        if all(isinstance(v, dict) for v in extra.values()):  # {name: {column: value}}
            cols = list(dict.fromkeys(c for v in extra.values() for c in v))
            tables.append({"caption": "", "header": [""] + cols,
                           "rows": [[k] + [_fmt(v.get(c, "")) for c in cols]
                                    for k, v in extra.items()]})
        else:
            tables.append({"caption": "", "header": ["quantity", "value"],
                           "rows": [[k, _fmt(v)] for k, v in extra.items()]})
    for t in tables:
        if t.get("caption"):
            lines += [t["caption"], ""]
        lines += _table(t.get("header", []), t.get("rows", [])) + [""]
    if sec.get("checks"):
        lines += ["Goals:", ""]
        for c in sec["checks"]:
            verdict = {"PASS": "**PASS**", "FAIL": "**FAIL**"}.get(_verdict(c), _verdict(c))
            lines.append(f"- {verdict}: {c.get('goal', '')} — {c.get('value', '')}")
        lines.append("")
    if sec.get("notes"):
        lines += ["Notes:", ""] + [f"- {n}" for n in sec["notes"]] + [""]
    return lines


def _split_sections(text: str) -> tuple[list[str], list[list[str]]]:
    """(head, sections): the lines before the first ``## `` header, then each ``## `` section."""
    head: list[str] = []
    sections: list[list[str]] = []
    for line in text.splitlines():
        if line.startswith("## "):
            sections.append([line])
        elif sections:
            sections[-1].append(line)
        else:
            head.append(line)
    return head, sections


def _module_of(section: list[str]) -> str | None:
    for line in section[1:4]:
        if line.startswith("_Module `bench/bench_"):
            return line.split("bench/bench_", 1)[1].split(".py", 1)[0]
    return None


def merge_into(results: Path, new: dict[str, list[str]], summary: dict[str, list[str]], stamp: str) -> str:
    """RESULTS.md with the sections (and goal-summary rows) of the benchmarks in ``new`` replaced."""
    head, sections = _split_sections(results.read_text())
    by_name = {_module_of(sec): sec for sec in sections}
    order = [m for m in MODULES if m in by_name or m in new]
    out = head[:]
    if not any(line.startswith("Sections rerun alone") for line in out):
        out += ["Sections rerun alone since (`python -m bench.run --only NAME --merge`): see the mark "
                "under each section's title.", ""]
    for sec in sections:
        if sec[0] == "## Summary of goals":
            rows = [line for line in sec if line.startswith("| ") and not line.startswith("| benchmark")]
            kept = [r for r in rows if r.split("|")[1].strip() not in new]
            merged = [r for m in MODULES for r in (summary.get(m, []) if m in new else
                                                   [k for k in kept if k.split("|")[1].strip() == m])]
            out += ["## Summary of goals", "", "| benchmark | goal | result |", "|---|---|---|"]
            out += merged + [""]
        elif _module_of(sec) is None:
            out += sec
    for m in order:
        if m in new:
            sec = new[m]
            out += [sec[0], "", sec[2].removesuffix("._") + f"; rerun alone on {stamp}._"] + sec[3:]
        else:
            out += by_name[m]
    return "\n".join(out).rstrip() + "\n"


def run_module(name: str, quick: bool) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    modname = f"bench.bench_{name}"
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as e:
        if e.name != modname:
            raise
        return ({"title": name, "notes": [f"skipped: `bench/bench_{name}.py` does not exist "
                                          "yet"]}, 0.0)
    try:
        kwargs = {"quick": quick} if "quick" in inspect.signature(mod.run).parameters else {}
        sec = mod.run(**kwargs)
    except Exception:  # noqa: BLE001 - one failing benchmark must not lose the others
        sec = {"title": name, "checks": [{"goal": "benchmark ran", "value":
                                          traceback.format_exc(limit=3).strip().splitlines()[-1],
                                          "passed": False}]}
    if not isinstance(sec, dict):
        sec = {"title": name, "result": sec}
    return sec, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.run", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short smoke run (few sizes, 3 repeats)")
    ap.add_argument("--only", action="append", metavar="NAME", choices=MODULES,
                    help=f"run only this benchmark (repeatable): {', '.join(MODULES)}")
    ap.add_argument("--out", type=Path, default=None, help="where to write the markdown")
    ap.add_argument("--merge", action="store_true",
                    help="with --only: replace those sections of bench/RESULTS.md (or --out) in place")
    args = ap.parse_args(argv)
    if args.merge and (not args.only or args.quick):
        ap.error("--merge needs --only NAME and a full (not --quick) run")
    names = [m for m in MODULES if not args.only or m in args.only]
    partial = args.quick or bool(args.only)
    out = args.out or BENCH_DIR / ("RESULTS.partial.md" if partial and not args.merge else "RESULTS.md")

    info = machine_info()
    t_start = time.perf_counter()
    body: list[str] = []
    summary: list[str] = []
    sections: dict[str, list[str]] = {}
    summaries: dict[str, list[str]] = {}
    for name in names:
        print(f"== bench_{name}", file=sys.stderr, flush=True)
        sec, seconds = run_module(name, args.quick)
        sections[name] = render_section(name, sec, seconds)
        body += sections[name]
        summaries[name] = [f"| {name} | {_cell(c.get('goal', ''))} | {_verdict(c)} |"
                           for c in sec.get("checks", [])]
        summary += summaries[name]
    if args.merge and out.exists():
        stamp = f"{info['Date (UTC)']} UTC, load {info['Load average at start (1, 5, 15 min)']} at its start"
        text = merge_into(out, sections, summaries, stamp)
        out.write_text(text)
        print(text)
        print(f"merged into {out}", file=sys.stderr)
        return 0

    cmd = "python -m bench.run" + (" --quick" if args.quick else "") + "".join(
        f" --only {n}" for n in (args.only or []))
    lines = ["# Benchmark results", "",
             f"Written by `{cmd}` in {time.perf_counter() - t_start:.0f} s"
             + (" (partial run)" if partial else "")
             + f"; load average at the end {_load()}. Times are medians with min–max over "
             "repeats; every comparison is measured side by side in this run.", "",
             "## Machine", ""]
    lines += _table(["", ""], [[k, v] for k, v in info.items()]) + [""]
    if summary:
        lines += ["## Summary of goals", "", "| benchmark | goal | result |", "|---|---|---|"]
        lines += summary + [""]
    lines += body
    text = "\n".join(lines).rstrip() + "\n"
    out.write_text(text)
    print(text)
    print(f"written to {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
