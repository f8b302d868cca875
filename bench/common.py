"""Shared helpers for the benchmarks: timing, peak memory, fresh-subprocess workers, formatting.

Timing: ``time.perf_counter`` around each call, after warm-up calls; callables compared against
each other are timed round-robin (one call of each per round) so machine noise hits them alike,
and figures are the median with min-max over the rounds.

Peak memory: every (method, N) runs in a fresh subprocess (:func:`run_worker`) and is measured
two ways, see :func:`measure_peak`:
- tracemalloc peak of the workload (numpy reports its data buffers to tracemalloc), byte-exact
  and noise-free, so it is the figure the growth exponent is fitted on. It does not see memory
  that BLAS/LAPACK or C extensions allocate outside numpy.
- ``ru_maxrss`` delta: the process high-water mark after the workload minus the same process's
  high-water mark before the inputs were allocated. It sees everything, but its resolution is
  pages and allocator free lists (small workloads reuse memory freed during imports and read ~0).
"""

from __future__ import annotations

import gc
import json
import math
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- timing


def stats(samples: list[float]) -> dict[str, Any]:
    """Median, min, max (and the raw samples) of a list of seconds."""
    s = sorted(samples)
    n = len(s)
    med = s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
    return {"median": med, "min": s[0], "max": s[-1], "n": n, "samples": list(samples)}


def time_call(fn: Callable[[], Any], repeats: int = 5, warmup: int = 1) -> dict[str, Any]:
    """Time ``fn()`` ``repeats`` times after ``warmup`` untimed calls; :func:`stats` of seconds."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return stats(samples)


def time_interleaved(
    fns: dict[str, Callable[[], Any]], repeats: dict[str, int] | int, warmup: int = 1,
    settle: frozenset[str] = frozenset(),
) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """Time several callables side by side: warm up each, then rounds of one call of each.

    Names in ``settle`` get one untimed call right before each timed one, so a fast form does
    not pay for the page faults left by the slow form that ran just before it (the Toeplitz
    form frees ~3 GB at N = 2e4; the next small allocation then faults its pages back in).

    ``repeats`` may differ per callable (an expensive one drops out after its count). Returns the
    :func:`stats` per name (with ``rounds``: the round index of each sample, for per-round ratios)
    and the last return value of each callable.
    """
    reps = {k: repeats for k in fns} if isinstance(repeats, int) else dict(repeats)
    last: dict[str, Any] = {}
    for name, fn in fns.items():
        for _ in range(warmup):
            last[name] = fn()
    samples: dict[str, list[float]] = {k: [] for k in fns}
    rounds: dict[str, list[int]] = {k: [] for k in fns}
    for r in range(max(reps.values(), default=0)):
        for name, fn in fns.items():
            if r >= reps[name]:
                continue
            if name in settle:
                fn()
            t0 = time.perf_counter()
            last[name] = fn()
            samples[name].append(time.perf_counter() - t0)
            rounds[name].append(r)
    out = {}
    for name in fns:
        if samples[name]:
            out[name] = stats(samples[name]) | {"rounds": rounds[name]}
    return out, last


def ratio(slow: dict[str, Any], fast: dict[str, Any]) -> dict[str, float]:
    """Median and min-max of the per-round ratios slow/fast, over the rounds both ran in.

    Pairing by round keeps the comparison side by side: both calls of a pair ran seconds apart.
    """
    fast_by_round = dict(zip(fast["rounds"], fast["samples"], strict=True))
    per_round = [
        s / fast_by_round[r]
        for r, s in zip(slow["rounds"], slow["samples"], strict=True)
        if r in fast_by_round
    ]
    return {
        "median": stats(per_round)["median"] if per_round else math.nan,
        "min": min(per_round) if per_round else math.nan,
        "max": max(per_round) if per_round else math.nan,
        "n": len(per_round),
    }


# ----------------------------------------------------------------------------- memory


def maxrss_bytes() -> int:
    """This process's peak resident set size so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def current_rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def measure_peak(work: Callable[[], Any]) -> dict[str, int]:
    """Peak memory of ``work()`` (which should allocate its own inputs), measured twice.

    First untraced: ``ru_maxrss`` after minus before (``rss_before`` is the current RSS at that
    moment, to show how much headroom the high-water mark hid). Then again under tracemalloc:
    the traced peak. Call this in a fresh process (see :func:`run_worker`).
    """
    gc.collect()
    before_max = maxrss_bytes()
    before_cur = current_rss_bytes()
    result = work()
    del result
    rss_delta = max(0, maxrss_bytes() - before_max)
    gc.collect()
    tracemalloc.start()
    try:
        result = work()
        del result
        _, traced_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return {
        "tracemalloc_peak": int(traced_peak),
        "rss_delta": int(rss_delta),
        "rss_baseline_max": int(before_max),
        "rss_baseline_current": int(before_cur),
    }


def loglog_slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log(y) against log(x): ~1 for O(N) memory, ~2 for O(N^2)."""
    pts = [(math.log(x), math.log(y)) for x, y in zip(xs, ys, strict=True) if x > 0 and y > 0]
    if len(pts) < 2:
        return math.nan
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    sxy = sum((p[0] - mx) * (p[1] - my) for p in pts)
    return sxy / sxx if sxx > 0 else math.nan


# ----------------------------------------------------------------------------- subprocesses


def run_worker(
    module: str, payload: dict[str, Any], timeout: float = 1800.0,
    env_extra: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run ``python -m <module> --worker <json>`` in a fresh process; last stdout line is JSON.

    The worker should call :func:`worker_main`. Errors come back as ``{"error": message}``.
    ``env_extra`` is added to the environment (e.g. ``OPENBLAS_NUM_THREADS``).
    """
    env = dict(os.environ) | (env_extra or {})
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-m", module, "--worker", json.dumps(payload)],
            cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"worker timed out after {timeout:.0f} s"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
        return {"error": f"worker exit {proc.returncode}: " + " | ".join(tail)}
    return json.loads(lines[-1])


def worker_main(argv: list[str], handler: Callable[[dict[str, Any]], dict[str, Any]]) -> bool:
    """If ``argv`` is ``--worker <json>``, run ``handler(payload)``, print its JSON, return True."""
    if len(argv) >= 2 and argv[0] == "--worker":
        print(json.dumps(handler(json.loads(argv[1]))), flush=True)
        return True
    return False


# ----------------------------------------------------------------------------- formatting


def fmt_seconds(s: float) -> str:
    if not math.isfinite(s):
        return "-"
    if s >= 1:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.3g} ms"
    return f"{s * 1e6:.3g} µs"


def fmt_time_stats(st: dict[str, Any]) -> str:
    """``median (min–max)``."""
    return (
        f"{fmt_seconds(st['median'])} ({fmt_seconds(st['min'])}–{fmt_seconds(st['max'])}), "
        f"n={st['n']}"
    )


def fmt_bytes(b: float) -> str:
    if not math.isfinite(b):
        return "-"
    for unit, scale in (("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if abs(b) >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b:.0f} B"


def fmt_ratio(r: dict[str, float]) -> str:
    return f"{r['median']:.3g}× ({r['min']:.3g}–{r['max']:.3g}, {r['n']} rounds)"


def check(goal: str, value: str, passed: bool | None) -> dict[str, Any]:
    """One goal line of a section: ``passed`` None means not measured in this run."""
    return {"goal": goal, "value": value, "passed": passed}
