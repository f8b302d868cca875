"""``tire-start simulate`` as a whole process: its CSV output against a plain ``lsim`` script.

Issue 15 (4): the command used to spend about three quarters of its time writing the CSV, so
the process was only ~1.5x faster than a plain scipy script although its simulation is ~70x
faster. Three parts, each in fresh processes:

1. Side by side, alternating, per N and input (a unit step, or a CSV of a random force):
   (a) ``tire-start simulate ... --out OUT.csv``, (b) a plain script that builds the same
   state-space model, runs ``scipy.signal.lsim`` and writes the same CSV with
   ``np.savetxt(fmt="%.17g")``, (c) ``tire-start simulate ... --json`` (no CSV). Wall clock and
   the child's CPU time; the ratio (b)/(a) per round. The CSVs are checked: ours read back
   bit-equal to the arrays the same code computes in this process, lsim's equal to ours to the
   method's tolerance.
2. Where one ``simulate`` run spends its time (phases timed inside one fresh process), and the
   CSV writers that were tried, timed round-robin on the same arrays, each checked exact.
3. Start-up: ``tire-start simulate --help`` and ``tire-start --help``.

``tire-start`` is run as ``python -m tire_start_ros.cli.main`` on the source tree (what the
console script runs, without needing ``make venv``). Run alone: ``python -m bench.run --only cli``.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import (
    REPO_ROOT,
    check,
    fmt_ratio,
    fmt_seconds,
    fmt_time_stats,
    ratio,
    run_worker,
    stats,
    time_interleaved,
    worker_main,
)

MODULE = "bench.bench_cli"
PRESET = "adverse"
DT = 1e-4  # s
SEED = 12345
FORCE_SCALE = 1e3  # N, standard deviation of the random force (as bench_simulate)
SIZES = (100_000, 1_000_000)
QUICK_SIZES = (100_000,)
INPUTS = ("step", "random force CSV")
ROUNDS = 3
GOAL_N = 1_000_000
GOAL_VS_LSIM = 4.0
AGREE_TOL = 1e-10  # max |ours - lsim| / max |lsim|, as bench_simulate's state-space vs lsim

LSIM_SCRIPT = '''"""The plain way: quarter car (preset {preset}), force input held per sample (lsim's
zero-order hold), x1 and x2 to a CSV at full precision. usage: SOURCE N DT OUT (SOURCE: step or
a CSV with columns t,force)."""
import sys

import numpy as np
from scipy.signal import lsim

m1, m2 = {m1!r}, {m2!r}  # kg: wheel, body
c1, c2 = {c1!r}, {c2!r}  # N/m: tire, suspension stiffness
k1, k2 = {k1!r}, {k2!r}  # N s/m: tire, suspension damping
A = np.array([[0.0, 1.0, 0.0, 0.0],
              [-(c1 + c2) / m1, -(k1 + k2) / m1, c2 / m1, k2 / m1],
              [0.0, 0.0, 0.0, 1.0],
              [c2 / m2, k2 / m2, -c2 / m2, -k2 / m2]])
B = np.array([[0.0], [1.0 / m1], [0.0], [0.0]])
C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.zeros((2, 1))

source, n, dt, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
if source == "step":
    t = np.arange(n) * dt
    force = np.ones(n)
else:
    t, force = np.loadtxt(source, delimiter=",", skiprows=1, unpack=True)
_, y, _ = lsim((A, B, C, D), force, t, interp=False)
np.savetxt(out, np.column_stack([t, y]), fmt="%.17g", delimiter=",", header="t,x1,x2", comments="")
'''


# ----------------------------------------------------------------------------- files


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def _write_lsim_script(path: Path) -> None:
    from tire_start_ros.config.params_file import load_model_params

    p = load_model_params(PRESET)
    path.write_text(LSIM_SCRIPT.format(preset=PRESET, m1=p.m1, m2=p.m2, c1=p.c1, c2=p.c2,
                                       k1=p.k1, k2=p.k2))


def _write_force_csv(path: Path, n: int) -> None:
    """t, force (random, fixed seed), every value at full precision (repr)."""
    import numpy as np

    t = (np.arange(n) * DT).tolist()
    force = (FORCE_SCALE * np.random.default_rng(SEED).standard_normal(n)).tolist()
    with path.open("w") as fh:
        fh.write("t,force\n")
        fh.writelines(f"{a!r},{b!r}\n" for a, b in zip(t, force, strict=True))


def _commands(n: int, source: str, tmp: Path, script: Path) -> dict[str, list[str]]:
    """The three command lines for one (N, input)."""
    py = sys.executable
    ours = [py, "-m", "tire_start_ros.cli.main", "simulate", "--params", PRESET]
    if source == "step":
        # n samples: t = 0 ... (n-1) dt (the command takes round(duration/dt) + 1)
        ours += ["--input", "step", "--duration", repr((n - 1) * DT), "--dt", repr(DT)]
    else:
        ours += ["--input", source]
    return {
        "a": ours + ["--out", str(tmp / "ours.csv")],
        "b": [py, str(script), source, str(n), repr(DT), str(tmp / "lsim.csv")],
        "c": ours + ["--json"],
    }


def _run_timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, child CPU user+sys) seconds of one subprocess; raises on a non-zero exit."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=_env(), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"{' '.join(cmd[:6])} ...: exit {proc.returncode}: {' | '.join(tail)}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _check_outputs(n: int, source: str, tmp: Path) -> dict[str, Any]:
    """Ours read back == the arrays computed here (bit for bit); lsim's == ours to AGREE_TOL."""
    import numpy as np

    from tire_start_ros.cli.simulate import read_input_csv
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.simulate import input_matrix, simulate

    params = load_model_params(PRESET)
    if source == "step":
        t = np.arange(n) * DT
        y = simulate(params, DT, input_matrix(n, force=1.0))
    else:
        t, u = read_input_csv(Path(source))
        y = simulate(params, float(np.mean(np.diff(t))), u)
    ours = np.loadtxt(tmp / "ours.csv", delimiter=",", skiprows=1)
    lsim = np.loadtxt(tmp / "lsim.csv", delimiter=",", skiprows=1)
    header = (tmp / "ours.csv").read_bytes().split(b"\r\n", 1)[0].decode()
    exact = bool(ours.shape == (n, 3) and np.array_equal(ours[:, 0], t)
                 and np.array_equal(ours[:, 1:], y))
    rel = float(np.max(np.abs(ours[:, 1:] - lsim[:, 1:])) / np.max(np.abs(lsim[:, 1:])))
    return {"exact": exact, "header": header, "rows": int(len(ours)),
            "vs_lsim": rel, "t_equal": bool(np.array_equal(ours[:, 0], lsim[:, 0]))}


# ----------------------------------------------------------------------------- workers


def _phases_worker(p: dict[str, Any]) -> dict[str, Any]:
    """One simulate run's phases, timed inside this fresh process (wall and CPU)."""
    marks: list[tuple[str, float, float]] = [("", time.perf_counter(), time.process_time())]

    def mark(name: str) -> None:
        marks.append((name, time.perf_counter(), time.process_time()))

    import tire_start_ros.cli.simulate as cli_simulate

    mark("import the simulate command (argparse, cli.common)")
    import numpy as np

    mark("import numpy")
    from tire_start_ros.config.params_file import load_model_params

    mark("import the parameter files (yaml, schema)")
    from tire_start_ros.model.simulate import input_matrix, simulate

    mark("import the model (scipy.linalg, scipy.signal)")
    params = load_model_params(PRESET)
    n, source = p["n"], p["source"]
    if source == "step":
        t = np.arange(n) * DT
        u = input_matrix(n, force=1.0)
        dt = DT
    else:
        t, u = cli_simulate.read_input_csv(Path(source))
        dt = float(np.mean(np.diff(t)))
    mark("load the parameters and read the input")
    y = simulate(params, dt, u)
    mark("simulate")
    with open(p["out"], "wb") as fh:
        cli_simulate.write_csv(fh, (t, y[:, 0], y[:, 1]))
    mark("write the CSV")
    return {"phases": [[name, w - w0, c - c0] for (name, w, c), (_, w0, c0)
                       in zip(marks[1:], marks[:-1], strict=True)]}


def _writers_worker(p: dict[str, Any]) -> dict[str, Any]:
    """The CSV writers tried for the command, round-robin on the same arrays, each checked."""
    import csv

    import numpy as np

    from tire_start_ros.cli.simulate import write_csv

    n = p["n"]
    rng = np.random.default_rng(SEED)
    t = np.arange(n) * DT
    y = rng.standard_normal((n, 2)) * 1e-4  # m, the order of the adverse response to 1 kN
    out = Path(p["out"])
    chunk = 100_000

    def csv_writer_per_cell() -> None:  # the command before issue 15
        with out.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "x1", "x2"])
            for row in zip(t, y[:, 0], y[:, 1], strict=True):
                w.writerow([f"{v:.17g}" for v in row])

    def savetxt() -> None:
        np.savetxt(out, np.column_stack([t, y]), fmt="%.17g", delimiter=",", header="t,x1,x2",
                   comments="")

    def percent_join() -> None:
        with out.open("w", newline="") as fh:
            fh.write("t,x1,x2\r\n")
            for s in range(0, n, chunk):
                block = np.column_stack([t[s:s + chunk], y[s:s + chunk]])
                fh.write(("%.17g,%.17g,%.17g\r\n" * len(block)) % tuple(block.ravel().tolist()))

    def repr_join() -> None:
        r = float.__repr__
        with out.open("w", newline="") as fh:
            fh.write("t,x1,x2\r\n")
            for s in range(0, n, chunk):
                cols = [list(map(r, c[s:s + chunk].tolist())) for c in (t, y[:, 0], y[:, 1])]
                fh.write("\r\n".join(map(",".join, zip(*cols, strict=True))) + "\r\n")

    def numpy_words() -> None:  # the command now
        with out.open("wb") as fh:
            write_csv(fh, (t, y[:, 0], y[:, 1]))

    fns = {
        "csv.writer, f'{v:.17g}' per cell (before)": csv_writer_per_cell,
        "np.savetxt(fmt='%.17g')": savetxt,
        "'%.17g,%.17g,%.17g' % row, joined per 1e5 rows": percent_join,
        "float.__repr__ (shortest), joined per 1e5 rows": repr_join,
        "numpy digits in 64-bit words + bytes.translate (now)": numpy_words,
    }
    exact: dict[str, bool] = {}
    text: dict[str, bytes] = {}
    for name, fn in fns.items():
        fn()
        back = np.loadtxt(out, delimiter=",", skiprows=1)
        exact[name] = bool(np.array_equal(back, np.column_stack([t, y])))
        if "%.17g" in name or "(before)" in name or "(now)" in name:
            text[name] = out.read_bytes().replace(b"\r\n", b"\n")
    timing, _ = time_interleaved(fns, p["repeats"], warmup=0)
    before = text["csv.writer, f'{v:.17g}' per cell (before)"]
    same_text = {name: b == before for name, b in text.items()}
    return {"timing": timing, "exact": exact, "same_text": same_text}


def _worker(p: dict[str, Any]) -> dict[str, Any]:
    return _phases_worker(p) if p["kind"] == "phases" else _writers_worker(p)


# ----------------------------------------------------------------------------- driver


def _log(msg: str) -> None:
    print(f"[cli] {msg}", file=sys.stderr, flush=True)


def _stat_cells(samples: list[float]) -> str:
    return fmt_time_stats(stats(samples)) if samples else "-"


def measure(quick: bool = False) -> dict[str, Any]:
    sizes = QUICK_SIZES if quick else SIZES
    rounds = ROUNDS
    out: dict[str, Any] = {"side_by_side": {}, "phases": {}, "startup": {}}
    with tempfile.TemporaryDirectory(prefix="bench_cli_") as tmp_name:
        tmp = Path(tmp_name)
        script = tmp / "plain_lsim.py"
        _write_lsim_script(script)
        for n in sizes:
            csv_in = tmp / f"force_{n}.csv"
            _write_force_csv(csv_in, n)
            for label, source in (("step", "step"), ("random force CSV", str(csv_in))):
                _log(f"N = {n:,}, {label}: (a) ours --out, (b) lsim script, (c) ours --json, "
                     f"{rounds} rounds")
                cmds = _commands(n, source, tmp, script)
                runs: dict[str, dict[str, list[float]]] = {
                    k: {"wall": [], "cpu": []} for k in cmds}
                try:
                    for _ in range(rounds):
                        for k, cmd in cmds.items():
                            wall, cpu = _run_timed(cmd)
                            runs[k]["wall"].append(wall)
                            runs[k]["cpu"].append(cpu)
                    checked = _check_outputs(n, source, tmp)
                except (RuntimeError, OSError, ValueError) as e:
                    out["side_by_side"][(n, label)] = {"error": str(e)}
                    continue
                out["side_by_side"][(n, label)] = {"runs": runs, "check": checked}
            _log(f"N = {n:,}: phases of one run")
            for label, source in (("step", "step"), ("random force CSV", str(csv_in))):
                out["phases"][(n, label)] = run_worker(
                    MODULE, {"kind": "phases", "n": n, "source": source,
                             "out": str(tmp / "phases.csv")})
        n_w = max(sizes)
        _log(f"N = {n_w:,}: CSV writers round-robin")
        out["writers"] = run_worker(MODULE, {"kind": "writers", "n": n_w,
                                             "repeats": 3, "out": str(tmp / "writers.csv")})
        out["writers_n"] = n_w
    _log("start-up")
    py = sys.executable
    starts = {
        "python -c pass (the interpreter)": [py, "-c", "pass"],
        "tire-start simulate --help": [py, "-m", "tire_start_ros.cli.main", "simulate", "--help"],
        "tire-start --help (every subcommand registered)": [py, "-m", "tire_start_ros.cli.main",
                                                             "--help"],
        "python -c 'import numpy, scipy.signal'": [py, "-c", "import numpy, scipy.signal"],
    }
    for name, cmd in starts.items():
        out["startup"][name] = [_run_timed(cmd)[0] for _ in range(2 if quick else 5)]
    return out


def _per_round_ratio(slow: list[float], fast: list[float]) -> dict[str, float]:
    rounds = list(range(len(fast)))
    return ratio({"rounds": rounds, "samples": slow}, {"rounds": rounds, "samples": fast})


def run(quick: bool = False) -> dict[str, Any]:
    data = measure(quick)
    tables: list[dict[str, Any]] = []
    checks: list[dict[str, Any]] = []

    rows, cpu_rows = [], []
    for (n, label), res in data["side_by_side"].items():
        if "error" in res:
            rows.append([f"{n:,}", label, res["error"], "", "", "", ""])
            continue
        r = res["runs"]
        w_ratio = _per_round_ratio(r["b"]["wall"], r["a"]["wall"])
        c_ratio = _per_round_ratio(r["b"]["cpu"], r["a"]["cpu"])
        rows.append([f"{n:,}", label, _stat_cells(r["a"]["wall"]), _stat_cells(r["b"]["wall"]),
                     _stat_cells(r["c"]["wall"]), fmt_ratio(w_ratio),
                     fmt_ratio(_per_round_ratio(r["a"]["wall"], r["c"]["wall"]))])
        cpu_rows.append([f"{n:,}", label, _stat_cells(r["a"]["cpu"]), _stat_cells(r["b"]["cpu"]),
                         _stat_cells(r["c"]["cpu"]), fmt_ratio(c_ratio)])
        chk = res["check"]
        checks.append(check(
            f"our CSV read back equals our arrays bit for bit, header t,x1,x2 (N = {n:,}, {label})",
            f"{'equal' if chk['exact'] else 'NOT equal'}, {chk['rows']:,} rows, header "
            f"{chk['header']!r}", chk["exact"] and chk["header"] == "t,x1,x2"))
        checks.append(check(
            f"lsim's CSV agrees with ours (max rel. diff ≤ {AGREE_TOL:g}; N = {n:,}, {label})",
            f"{chk['vs_lsim']:.2e}, t columns {'equal' if chk['t_equal'] else 'differ'}",
            chk["vs_lsim"] <= AGREE_TOL))
        if n == GOAL_N:
            checks.append(check(
                f"simulate to CSV ≥ {GOAL_VS_LSIM:g}× faster than the plain lsim script at "
                f"N = {n:,} ({label}, wall clock)",
                f"{fmt_ratio(w_ratio)}: lsim script {fmt_seconds(stats(r['b']['wall'])['median'])}, "
                f"ours {fmt_seconds(stats(r['a']['wall'])['median'])} (CPU time ratio "
                f"{c_ratio['median']:.3g}×)",
                w_ratio["median"] >= GOAL_VS_LSIM))
    tables.append({
        "caption": f"Whole processes, side by side: {ROUNDS} rounds of (a), (b), (c) in turn, "
                   "wall clock, median (min–max). (a) `tire-start simulate --params adverse "
                   "--input step|FILE [--duration --dt 1e-4] --out OUT.csv`; (b) the plain "
                   "lsim script writing the same CSV; (c) (a) with `--json` instead of `--out`.",
        "header": ["N", "input", "(a) ours, CSV", "(b) lsim script, CSV", "(c) ours, --json",
                   "(b) / (a)", "(a) / (c): the CSV's share"],
        "rows": rows,
    })
    tables.append({
        "caption": "The same runs: CPU time of each child process (user + system), which the "
                   "other jobs on this shared machine disturb less than the wall clock.",
        "header": ["N", "input", "(a) ours, CSV", "(b) lsim script, CSV", "(c) ours, --json",
                   "(b) / (a)"],
        "rows": cpu_rows,
    })

    ph = data["phases"]
    keys = sorted(ph)
    names = list(dict.fromkeys(name for k in keys if "phases" in ph[k]
                               for name, _, _ in ph[k]["phases"]))
    rows = []
    for name in names:
        cells = []
        for k in keys:
            got = {nm: (w, c) for nm, w, c in ph[k].get("phases", [])}
            cells.append(f"{fmt_seconds(got[name][0])} ({fmt_seconds(got[name][1])} CPU)"
                         if name in got else "-")
        rows.append([name] + cells)
    for k in keys:
        if "error" in ph[k]:
            rows.append([f"error at N = {k[0]:,}, {k[1]}", ph[k]["error"]])
    tables.append({
        "caption": "Where one `tire-start simulate --out` run spends its time: its phases timed "
                   "inside one fresh process (wall, and CPU in brackets), after the interpreter "
                   "has started (see the start-up table).",
        "header": ["phase"] + [f"N = {n:,}, {label}" for n, label in keys],
        "rows": rows,
    })

    wr = data["writers"]
    if "error" in wr:
        tables.append({"caption": "CSV writers", "header": ["error"], "rows": [[wr["error"]]]})
    else:
        rows = []
        for name, st in wr["timing"].items():
            same = wr["same_text"].get(name)
            rows.append([name, fmt_time_stats(st), "yes" if wr["exact"][name] else "NO",
                         "-" if same is None else ("yes" if same else "no")])
        tables.append({
            "caption": f"The CSV writers tried, {data['writers_n']:,} rows × 3 columns to a file, "
                       "round-robin in one fresh process; exact = read back equal to the arrays; "
                       "same text = the bytes the command wrote before (line ends aside).",
            "header": ["writer", "time", "exact", "same text"],
            "rows": rows,
        })
        now = "numpy digits in 64-bit words + bytes.translate (now)"
        checks.append(check("the command's CSV writer is exact and writes the text it always did",
                            f"exact: {wr['exact'][now]}, same bytes: {wr['same_text'][now]}",
                            wr["exact"][now] and wr["same_text"][now]))

    tables.append({
        "caption": "Start-up, 5 runs each (2 with --quick), wall clock.",
        "header": ["command", "time"],
        "rows": [[name, _stat_cells(s)] for name, s in data["startup"].items()],
    })

    notes = [
        f"Preset `{PRESET}`, dt = {DT:g} s. Step: unit force, t = 0 … (N−1)·dt. Random force CSV: "
        f"t and force = {FORCE_SCALE:g} N × standard normal (seed {SEED}) written with repr; the "
        "lsim script reads it with np.loadtxt, ours with its own reader.",
        "The lsim script is written out with the preset's values as literals, builds (A, B, C, D) "
        "for the force input, calls `lsim(..., interp=False)` (zero-order hold, the command's "
        "state-space convention) and `np.savetxt(fmt='%.17g')`. It runs with the library's BLAS "
        "threads; `tire-start` pins BLAS to one thread.",
        "Our CSV's text is what `'%.17g' % v` prints per cell (and the command printed before), "
        "with CRLF line ends as csv.writer wrote them.",
        "Where the rest of (a) goes (phases table): importing the model (scipy.linalg; "
        "scipy.signal is imported only by the methods that use `lfilter`, not by the state-space "
        "path) and, with the random-force CSV, `np.loadtxt` (~0.4 s). The lsim script pays both "
        "too, so these shared costs, not the CSV, now bound (b)/(a).",
    ]
    return {
        "title": "tire-start simulate as a process: CSV output vs a plain lsim script",
        "tables": tables,
        "checks": checks,
        "notes": notes,
    }


if __name__ == "__main__":
    if not worker_main(sys.argv[1:], _worker):
        print("run through the harness: python -m bench.run --only cli", file=sys.stderr)
