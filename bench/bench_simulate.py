"""Offline simulation: toeplitz vs convolution vs state-space vs ``scipy.signal.lsim``.

For each N: one fresh subprocess times the four forms side by side (round-robin, same input),
checks that their outputs agree, and records the Toeplitz form's refusal where it refuses; then
one fresh subprocess per (method, N) measures peak memory (see :mod:`bench.common`).
Run alone with ``python -m bench.run --only simulate``.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from bench.common import (
    check,
    fmt_bytes,
    fmt_ratio,
    fmt_seconds,
    fmt_time_stats,
    loglog_slope,
    measure_peak,
    ratio,
    run_worker,
    time_call,
    time_interleaved,
    worker_main,
)

MODULE = "bench.bench_simulate"
PRESET = "adverse"
DT = 1e-4  # s
SEED = 12345
FORCE_SCALE = 1e3  # N, standard deviation of the random force
METHODS = ("toeplitz", "convolution", "state-space", "lsim")
FAST = ("convolution", "state-space")

FULL_SIZES = (1_000, 2_000, 5_000, 10_000, 20_000, 100_000, 1_000_000)
QUICK_SIZES = (1_000, 10_000, 100_000)
TOEPLITZ_MAX_N = 20_000  # larger sizes are only asked for, to record the refusal
TOEPLITZ_MAX_N_QUICK = 10_000

SPEED_N_LSIM = 1_000_000
SPEED_N_TOEPLITZ = 20_000
GOAL_VS_LSIM = 20.0
GOAL_VS_TOEPLITZ = 1000.0
GOAL_MEMORY_EXPONENT = 1.2  # "O(N), not O(N^2)": fitted slope at most this
AGREE_TOL = 1e-10
# The goal sizes are timed a second time with BLAS held to one thread, to show how much of the
# figure is thread oversubscription on a small, shared machine (diagnosis, not the goal).
ONE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def repeats_for(method: str, n: int, quick: bool) -> int:
    if quick:
        return 3
    if method == "toeplitz":
        return 7 if n <= 5_000 else 5 if n <= 10_000 else 3
    if method == "lsim":
        return 7 if n <= 100_000 else 5
    return 15 if n <= 20_000 else 7 if n <= 100_000 else 5


# ----------------------------------------------------------------------------- workers


def _setup(n: int):
    import numpy as np

    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.simulate import input_matrix

    params = load_model_params(PRESET)

    def make_inputs():
        rng = np.random.default_rng(SEED)
        return input_matrix(n, force=FORCE_SCALE * rng.standard_normal(n))

    return params, make_inputs


def _method_call(method: str, params, n: int):
    """A function u -> y (N, 2) for one method."""
    import numpy as np

    if method == "lsim":
        from scipy.signal import lsim

        from tire_start_ros.model.state_space import state_matrices

        t = np.arange(n) * DT

        def call(u):
            A, B, C = state_matrices(params)
            D = np.zeros((C.shape[0], B.shape[1]))
            return lsim((A, B, C, D), u, t, interp=False)[1]

        return call
    from tire_start_ros.model.simulate import simulate

    return lambda u: simulate(params, DT, u, method)


def _max_rel_diff(a, b) -> float:
    import numpy as np

    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _time_worker(p: dict[str, Any]) -> dict[str, Any]:
    from tire_start_ros.model.toeplitz import ToeplitzTooLargeError

    n = p["n"]
    params, make_inputs = _setup(n)
    u = make_inputs()
    refused = {}
    fns = {}
    for m in p["methods"]:
        call = _method_call(m, params, n)
        if m == "toeplitz" and n > p["toeplitz_max_n"]:
            try:
                call(u)
                refused[m] = "(not refused, but not timed at this size)"
            except ToeplitzTooLargeError as e:
                refused[m] = str(e)
            continue
        fns[m] = (lambda c: lambda: c(u))(call)
    timing, last = time_interleaved(fns, {m: p["repeats"][m] for m in fns}, warmup=1,
                                    settle=frozenset({"convolution", "state-space"}))
    agree = {}
    if "convolution" in last and "toeplitz" in last:
        agree["convolution vs toeplitz"] = _max_rel_diff(last["convolution"], last["toeplitz"])
    if "state-space" in last and "lsim" in last:
        agree["state-space vs lsim"] = _max_rel_diff(last["state-space"], last["lsim"])
    return {"timing": timing, "refused": refused, "agree": agree}


def _memory_worker(p: dict[str, Any]) -> dict[str, Any]:
    n, method = p["n"], p["method"]
    params, make_inputs = _setup(n)
    call = _method_call(method, params, n)
    # One tiny call first, so lazy imports (the convolution form imports scipy.signal on first
    # use, ~50 MiB) and first-call caches fall before the RSS baseline, not into the figure.
    _, tiny_inputs = _setup(16)
    _method_call(method, params, 16)(tiny_inputs())
    return measure_peak(lambda: call(make_inputs()))


def _breakdown_worker(p: dict[str, Any]) -> dict[str, Any]:
    """Time the parts of the two fast forms separately (same input as the timing worker)."""
    import numpy as np
    from scipy.signal import lfilter

    from tire_start_ros.model.kernels import Kernel
    from tire_start_ros.model.recursion import DEFAULT_BLOCK, simulate_recursion
    from tire_start_ros.model.state_space import state_matrices, zoh_discretize

    n = p["n"]
    params, make_inputs = _setup(n)
    u = make_inputs()
    reps = p["repeats"]
    kernel = Kernel(params)
    lam = np.exp(kernel.poles * DT)
    A, B, C = state_matrices(params)
    Phi, Gamma = zoh_discretize(A, B, DT)
    nb = -(-n // DEFAULT_BLOCK)
    PhiL = np.linalg.matrix_power(Phi, DEFAULT_BLOCK)
    drive = np.zeros((nb, Phi.shape[0]))

    def block_loop():
        s = np.zeros(Phi.shape[0])
        for b in range(nb):
            s = PhiL @ s + drive[b]

    def complex_passes():
        for lm in lam:
            lfilter([0.0, 1.0], [1.0, -lm], u[:, 0].astype(complex))

    parts = {
        "convolution: Kernel(params) (poles, residues)": lambda: Kernel(params),
        f"convolution: {len(lam)} complex lfilter passes (one per pole)": complex_passes,
        "state-space: simulate_recursion, all 3 input columns": (
            lambda: simulate_recursion(Phi, Gamma, C, u)),
        "state-space: simulate_recursion, force column only": (
            lambda: simulate_recursion(Phi, Gamma[:, :1], C, u[:, :1])),
        f"state-space: the Python loop over the {nb:,} block starts": block_loop,
    }
    return {name: time_call(fn, repeats=reps, warmup=1) for name, fn in parts.items()}


def _worker(p: dict[str, Any]) -> dict[str, Any]:
    if p["kind"] == "breakdown":
        return _breakdown_worker(p)
    return _time_worker(p) if p["kind"] == "time" else _memory_worker(p)


# ----------------------------------------------------------------------------- driver


def _log(msg: str) -> None:
    print(f"[simulate] {msg}", file=sys.stderr, flush=True)


def measure(quick: bool = False) -> tuple[dict[int, Any], dict[int, Any]]:
    """Raw figures {n: {"timing", "refused", "agree", "memory": {method: ...}}}, and the goal
    sizes timed again with one BLAS thread {n: {"timing", ...}}."""
    sizes = QUICK_SIZES if quick else FULL_SIZES
    tmax = TOEPLITZ_MAX_N_QUICK if quick else TOEPLITZ_MAX_N
    data: dict[int, dict[str, Any]] = {}
    for n in sizes:
        _log(f"N = {n}: timing {', '.join(METHODS)} side by side")
        reps = {m: repeats_for(m, n, quick) for m in METHODS}
        res = run_worker(
            MODULE,
            {"kind": "time", "n": n, "methods": list(METHODS), "repeats": reps,
             "toeplitz_max_n": tmax},
        )
        if "error" in res:
            res = {"timing": {}, "refused": {}, "agree": {}, "error": res["error"]}
        res["memory"] = {}
        for m in METHODS:
            if m == "toeplitz" and n > tmax:
                continue
            _log(f"N = {n}: peak memory of {m}")
            res["memory"][m] = run_worker(MODULE, {"kind": "memory", "n": n, "method": m})
        data[n] = res
    one: dict[int, Any] = {}
    for n, slow in ((min(tmax, max(sizes)), "toeplitz"), (max(sizes), "lsim")):
        _log(f"N = {n}: timing {slow} and the fast forms again with one BLAS thread")
        methods = [slow, *FAST]
        res = run_worker(
            MODULE,
            {"kind": "time", "n": n, "methods": methods,
             "repeats": {m: repeats_for(m, n, quick) for m in methods}, "toeplitz_max_n": tmax},
            env_extra=ONE_THREAD_ENV,
        )
        one[n] = res | {"slow": slow}
    for n in sorted({min(tmax, max(sizes)), max(sizes)}):
        _log(f"N = {n}: where the fast forms spend their time")
        one.setdefault(n, {})["breakdown"] = run_worker(
            MODULE, {"kind": "breakdown", "n": n, "repeats": 3 if quick else 9})
    return data, one


def _timing_cell(res: dict[str, Any], m: str) -> str:
    if m in res["timing"]:
        return fmt_time_stats(res["timing"][m])
    if m in res["refused"]:
        msg = res["refused"][m]
        need = msg.split("needs a ", 1)[1].split(" matrix", 1)[0] if "needs a " in msg else msg
        return f"refused: needs {need}"
    return res.get("error", "-")


def _memory_cell(res: dict[str, Any], m: str) -> str:
    mem = res["memory"].get(m)
    if mem is None:
        return "refused" if m in res["refused"] else "-"
    if "error" in mem:
        return mem["error"]
    return f"{fmt_bytes(mem['tracemalloc_peak'])} / {fmt_bytes(mem['rss_delta'])}"


def run(quick: bool = False) -> dict[str, Any]:
    data, one = measure(quick)
    sizes = sorted(data)
    tables = []

    rows = [[f"{n:,}"] + [_timing_cell(data[n], m) for m in METHODS] for n in sizes]
    tables.append({
        "caption": "Time per call, median (min–max) over n repeats, all four timed round-robin "
                   "on the same input in one fresh process per N. The fast forms get one untimed "
                   "call right before each timed one, so they do not pay for the pages the "
                   "Toeplitz form just freed.",
        "header": ["N"] + list(METHODS),
        "rows": rows,
    })

    rows = [[f"{n:,}"] + [_memory_cell(data[n], m) for m in METHODS] for n in sizes]
    tables.append({
        "caption": "Peak memory of one call including its N×3 input and its output: "
                   "tracemalloc peak / ru_maxrss delta, one fresh process per cell.",
        "header": ["N"] + list(METHODS),
        "rows": rows,
    })

    # Ratios.
    checks = []
    ratio_rows = []
    ratio_pairs = [(n, "lsim", f) for n in sizes for f in FAST]
    ratio_pairs += [(n, "toeplitz", f) for n in sizes for f in FAST]
    ratios: dict[tuple[int, str, str], dict[str, float]] = {}
    for n, slow, fast in ratio_pairs:
        t = data[n]["timing"]
        if slow in t and fast in t:
            ratios[(n, slow, fast)] = ratio(t[slow], t[fast])
    for n in sizes:
        cells = []
        for slow, fast in (("lsim", "convolution"), ("lsim", "state-space"),
                           ("toeplitz", "convolution"), ("toeplitz", "state-space")):
            r = ratios.get((n, slow, fast))
            cells.append(fmt_ratio(r) if r else "-")
        ratio_rows.append([f"{n:,}"] + cells)
    tables.append({
        "caption": "Speed-ups: median (min–max) of the per-round ratios, over the rounds "
                   "both forms ran in.",
        "header": ["N", "lsim / convolution", "lsim / state-space",
                   "toeplitz / convolution", "toeplitz / state-space"],
        "rows": ratio_rows,
    })
    for slow, n_goal, goal in (("lsim", SPEED_N_LSIM, GOAL_VS_LSIM),
                               ("toeplitz", SPEED_N_TOEPLITZ, GOAL_VS_TOEPLITZ)):
        for fast in FAST:
            r = ratios.get((n_goal, slow, fast))
            text = f"{fast} ≥ {goal:g}× faster than {slow} at N = {n_goal:,}"
            if r is None:
                checks.append(check(text, "not measured in this run", None))
                continue
            t = data[n_goal]["timing"]
            checks.append(check(
                text,
                f"{fmt_ratio(r)}: {slow} {fmt_seconds(t[slow]['median'])}, "
                f"{fast} {fmt_seconds(t[fast]['median'])}",
                r["median"] >= goal,
            ))

    # Same goal sizes, one BLAS thread.
    rows = []
    for n, res in one.items():
        if "slow" not in res:
            continue
        if "error" in res:
            rows.append([f"{n:,}", res["slow"], res["error"], "", "", "", ""])
            continue
        t, slow = res["timing"], res["slow"]
        r = {f: ratio(t[slow], t[f]) for f in FAST if slow in t and f in t}
        rows.append([f"{n:,}", slow] + [fmt_time_stats(t[m]) if m in t else "-"
                                        for m in (slow, *FAST)]
                    + [fmt_ratio(r[f]) if f in r else "-" for f in FAST])
        goal = GOAL_VS_TOEPLITZ if slow == "toeplitz" else GOAL_VS_LSIM
        goal_n = SPEED_N_TOEPLITZ if slow == "toeplitz" else SPEED_N_LSIM
        for f in FAST:
            if f in r and n == goal_n:
                checks.append(check(
                    f"(diagnosis, one BLAS thread) {f} ≥ {goal:g}× faster than {slow} "
                    f"at N = {n:,}", fmt_ratio(r[f]), r[f]["median"] >= goal))
    tables.append({
        "caption": "The goal sizes timed again in a fresh process with BLAS held to one thread "
                   "(" + ", ".join(f"{k}={v}" for k, v in ONE_THREAD_ENV.items()) + "), "
                   "side by side as above. For diagnosis: the goals are judged on the default "
                   "configuration above.",
        "header": ["N", "slow form", "slow form time", "convolution", "state-space",
                   "slow / convolution", "slow / state-space"],
        "rows": rows,
    })

    # Where the time goes.
    bd = {n: res["breakdown"] for n, res in one.items() if "breakdown" in res}
    if bd:
        names = list(dict.fromkeys(k for b in bd.values() if "error" not in b for k in b))
        rows = []
        for name in names:
            rows.append([name] + [fmt_time_stats(bd[n][name]) if name in bd[n] else "-"
                                  for n in sorted(bd)])
        for n in sorted(bd):
            if "error" in bd[n]:
                rows.append([f"error at N = {n:,}", bd[n]["error"]])
        tables.append({
            "caption": "Where the fast forms spend their time: their parts timed separately "
                       "(default BLAS threads, fresh process per N, same input).",
            "header": ["part"] + [f"N = {n:,}" for n in sorted(bd)],
            "rows": rows,
        })

    # Memory growth exponents.
    exp_rows = []
    exponents: dict[str, dict[str, float]] = {}
    for m in METHODS:
        ns = [n for n in sizes if "tracemalloc_peak" in data[n]["memory"].get(m, {})]
        peaks = [data[n]["memory"][m]["tracemalloc_peak"] for n in ns]
        rss = [data[n]["memory"][m]["rss_delta"] for n in ns]
        e_all = loglog_slope(ns, peaks)
        e_top = loglog_slope(ns[-2:], peaks[-2:])
        big = [i for i, n in enumerate(ns) if n >= 10_000]
        e_rss = loglog_slope([ns[i] for i in big], [rss[i] for i in big])
        exponents[m] = {"all": e_all, "top": e_top, "rss": e_rss}
        span = f"{ns[0]:,}–{ns[-1]:,}" if ns else "-"
        exp_rows.append([m, span, f"{e_all:.2f}", f"{e_top:.2f}", f"{e_rss:.2f}"])
    tables.append({
        "caption": "Memory growth exponent: least-squares slope of log(peak) vs log(N) "
                   "(1 = O(N), 2 = O(N²)). Tracemalloc over all N measured and between the two "
                   "largest N; RSS delta over N ≥ 10,000 (below that it is under its resolution).",
        "header": ["method", "N measured", "slope, all N", "slope, two largest N",
                   "slope of RSS, N ≥ 1e4"],
        "rows": exp_rows,
    })
    for m in FAST:
        e = exponents[m]
        ok = all(math.isfinite(v) for v in (e["all"], e["top"]))
        checks.append(check(
            f"{m} memory grows as O(N) (fitted exponent ≤ {GOAL_MEMORY_EXPONENT})",
            f"slope {e['all']:.2f} over all N, {e['top']:.2f} between the two largest "
            f"(toeplitz: {exponents['toeplitz']['all']:.2f})",
            (ok and max(e["all"], e["top"]) <= GOAL_MEMORY_EXPONENT) if ok else None,
        ))

    # Refusal and agreement.
    refusals = [(n, data[n]["refused"]["toeplitz"]) for n in sizes
                if "toeplitz" in data[n]["refused"]]
    if refusals:
        clear = all("GiB" in msg and "convolution" in msg for _, msg in refusals)
        checks.append(check(
            "toeplitz refuses sizes that do not fit, with a clear message",
            f"refused N = {', '.join(f'{n:,}' for n, _ in refusals)}; e.g. “{refusals[-1][1]}”",
            clear,
        ))
    agree_rows = []
    worst: dict[str, float] = {}
    for n in sizes:
        a = data[n]["agree"]
        for k, v in a.items():
            worst[k] = max(worst.get(k, 0.0), v)
        agree_rows.append([f"{n:,}"] + [
            f"{a[k]:.2e}" if k in a else "-"
            for k in ("convolution vs toeplitz", "state-space vs lsim")
        ])
    tables.append({
        "caption": "Output agreement: max |a − b| / max |b| over both outputs.",
        "header": ["N", "convolution vs toeplitz", "state-space vs lsim"],
        "rows": agree_rows,
    })
    for k, v in worst.items():
        checks.append(check(f"outputs agree: {k} (max rel. diff ≤ {AGREE_TOL:g})",
                            f"worst {v:.2e}", v <= AGREE_TOL))

    notes = [
        f"Preset `{PRESET}`, dt = {DT:g} s, force = {FORCE_SCALE:g} N × standard normal "
        f"(seed {SEED}), road height and actuator force zero.",
        "lsim is `scipy.signal.lsim((A, B, C, D), u, t, interp=False)` (zero-order hold, like "
        "state-space; convolution and toeplitz are the seed's midpoint sum). Each timed call "
        "includes its own setup (matrices, discretisation, kernel).",
        "Memory: tracemalloc counts numpy's buffers byte-exactly but not BLAS/LAPACK internal "
        "workspace; the RSS delta counts everything (after one tiny warm-up call, so lazy imports "
        "are excluded), but at small N it reads ~1–2 MiB of allocator and first-touch noise, "
        "so the exponents are fitted on tracemalloc.",
    ]
    speed_fail = [c for c in checks if c["passed"] is False and "faster" in c["goal"]
                  and not c["goal"].startswith("(diagnosis")]
    if speed_fail:
        notes.append(
            "Why speed goals fail (see the parts table): ≥ 1000× over toeplitz at N = 20,000 "
            "needs the fast forms at about toeplitz/1000, i.e. ~1 ms here. convolution spends "
            "most of its time in one complex lfilter pass per pole plus an astype(complex) copy "
            "and an np.outer(...).real per pole; the poles are two conjugate pairs, so half of "
            "that only recomputes conjugates. state-space is fast with one BLAS thread but slow "
            "and noisy with the default threads on this shared 2-core machine (compare the "
            "one-thread table): the block matmul in recursion.py starts OpenBLAS workers that "
            "compete with the main thread; it also multiplies the all-zero road and actuator "
            "columns. Suggestions for tire_start_ros/model: (1) convolution: filter one pole of "
            "each conjugate pair and take 2·Re, or use one real second-order section per pair "
            "(scipy.signal.sosfilt, real arithmetic), and cast to complex once per input; "
            "(2) recursion: drop all-zero input columns before the block products (as the "
            "toeplitz and convolution forms already do), and keep its small BLAS calls on one "
            "thread (e.g. threadpoolctl.threadpool_limits(1) around them); (3) if the block-start "
            "loop shows in the parts table at 1e6, use a larger block at large N."
        )
    errors = [f"N = {n}: {data[n]['error']}" for n in sizes if "error" in data[n]]
    notes += errors
    return {
        "title": "Offline simulation: toeplitz, convolution, state-space, scipy lsim",
        "tables": tables,
        "checks": checks,
        "notes": notes,
    }


if __name__ == "__main__":
    if not worker_main(sys.argv[1:], _worker):
        print("run through the harness: python -m bench.run --only simulate", file=sys.stderr)
