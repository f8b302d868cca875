"""Fleet throughput (issue 14): 40 generated bags, the serial loop vs ``fleet diagnose`` on Dask.

The serial loop calls the fleet's own per-bag function (``tire_start_ros.fleet.jobs.diagnose_bag``,
the one every Dask task runs) in a plain for-loop; ``fleet diagnose`` runs the same bags on an
embedded ``LocalCluster`` with 1 and with 2 worker processes, into a fresh results directory each
time (nothing skipped). Each of the three is one fresh process timed from outside, so each pays its
interpreter start and imports; the fleet runs also pay the cluster start, content hashing, the store
writes and the Parquet export: that is the engine's overhead the 1-worker goal bounds.

BLAS threads: Dask's nanny starts each worker with OMP/OPENBLAS/MKL_NUM_THREADS=1; the serial loop
gets the same, so all three do the same work per bag and the ratios measure the engine alone. The
local cluster unsets the nanny's ``MALLOC_TRIM_THRESHOLD_`` and turns the worker profiler off
(``fleet/engine.py``: ``LOCAL_CONFIG`` says why); neither is set in the serial loop.

"In the job" is the time each bag spent inside ``diagnose_bag`` (its own ``seconds``), summed: wall
minus that (over the workers) is what the engine costs around the jobs; "in the job" above the
serial loop's is what it costs inside them (a slower worker process).

Runnable alone: ``python -m bench.bench_fleet [--quick] [--bags N] [--seconds S]`` (prints the
section as JSON).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import REPO_ROOT, check, run_worker, worker_main

# 40 bags (the count) of 10 s: the ratios are per bag and do not need long bags (a 30 s bag
# costs about 2.5x a 10 s one), and the whole bench then takes ~10 minutes of a quiet machine.
N_BAGS, SECONDS, RATE = 40, 10.0, 200.0
QUICK_BAGS, QUICK_SECONDS = 6, 5.0
PARAMS = "normal"
# A mix of what a fleet holds: mostly clean bags and cold starts, a few other effects (strength 1.5),
# the car taking turns among three vehicles by folder.
EFFECTS = ("none", "tire_warmup", "none", "speed_damping", "tire_warmup", "parameter_mismatch",
           "flat_spot", "sensor_delay")
VEHICLES = ("car_a", "car_b", "car_c")
GOAL_TWO_WORKERS = 1.7
GOAL_ONE_WORKER = 0.9
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def make_fleet(folder: Path, n: int, seconds: float) -> list[Path]:
    """``n`` generated bags (the test generator, a hidden effect each) under ``folder/VEHICLE/``."""
    from tire_start_ros.testing import synth
    from tire_start_ros.testing.input_bags import write_bag

    bags = []
    for i in range(n):
        effect = EFFECTS[i % len(EFFECTS)]
        data = synth.generate(effect=effect, strength=1.5, seed=100 + i, duration=seconds, rate=RATE,
                              tpms=True).data
        bags.append(write_bag(data, folder / VEHICLES[i % len(VEHICLES)] / f"bag_{i:03d}_{effect}"))
    return bags


def _serial_worker(payload: dict[str, Any]) -> dict[str, Any]:
    """In a fresh process: the per-bag function of the fleet's jobs, in a for-loop."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.fleet.jobs import diagnose_bag

    values = load_params_file(payload["params"])
    causes: dict[str, str] = {}
    inside = 0.0
    for path in payload["bags"]:
        result = diagnose_bag(path, values, payload["params"])
        causes[path] = result["document"]["cause"] if result["status"] == "ok" else "error"
        inside += result["seconds"]
    return {"causes": causes, "inside": inside}


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(fn: Any) -> dict[str, Any]:
    load0 = os.getloadavg()[0]
    cpu0 = _cpu_children()
    t0 = time.perf_counter()
    out = fn()
    wall = time.perf_counter() - t0
    return {"wall": wall, "cpu": _cpu_children() - cpu0, "load_before": load0,
            "load_after": os.getloadavg()[0], "out": out}


def run_serial(bags: list[Path]) -> dict[str, Any]:
    payload = {"bags": [str(b) for b in bags], "params": PARAMS}
    return _timed(lambda: run_worker("bench.bench_fleet", payload, timeout=7200.0, env_extra=ONE_THREAD))


def run_two_loops(bags: list[Path]) -> dict[str, Any]:
    """The bound for 2 workers without any engine: two serial loops side by side, each a fresh
    process with every other bag (a static split, so the one with more work finishes last)."""
    from concurrent.futures import ThreadPoolExecutor

    halves = [{"bags": [str(b) for b in bags[k::2]], "params": PARAMS} for k in (0, 1)]

    def go() -> dict[str, Any]:
        with ThreadPoolExecutor(2) as pool:
            outs = list(pool.map(lambda h: run_worker("bench.bench_fleet", h, timeout=7200.0,
                                                      env_extra=ONE_THREAD), halves))
        bad = [o["error"] for o in outs if "error" in o]
        if bad:
            return {"error": "; ".join(bad)}
        return {"causes": {**outs[0]["causes"], **outs[1]["causes"]},
                "inside": outs[0]["inside"] + outs[1]["inside"]}

    return _timed(go)


def run_fleet(folder: Path, workers: int, out: Path) -> dict[str, Any]:
    """``tire-start fleet diagnose FOLDER --workers N`` in a fresh process; its causes from the store."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH")
                                                             else []))
    cmd = [sys.executable, "-m", "tire_start_ros.cli.main", "fleet", "diagnose", str(folder),
           "--params", PARAMS, "--out", str(out), "--workers", str(workers), "--json"]

    def go() -> dict[str, Any]:
        proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=7200)
        if proc.returncode not in (0, 1):
            return {"error": f"exit {proc.returncode}: " + " | ".join(proc.stderr.strip().splitlines()[-4:])}
        return {"report": proc.stdout}

    res = _timed(go)
    if "error" not in res["out"]:
        import duckdb

        con = duckdb.connect(str(out / "fleet.duckdb"), read_only=True)
        try:
            rows = con.execute("SELECT b.path, d.cause, d.seconds FROM diagnoses d JOIN bags b "
                               "USING (bag_hash)").fetchall()
        finally:
            con.close()
        res["out"]["causes"] = {p: c for p, c, _ in rows}
        res["out"]["inside"] = sum(s for _, _, s in rows)
    return res


MEMORY_SECONDS, MEMORY_RATE = 600.0, 1000.0


def measure_worker_memory(folder: Path) -> dict[str, Any]:
    """RSS of one worker process (psutil, every 0.1 s) while it diagnoses a 10-minute 1 kHz bag.

    A 1-worker local cluster as ``fleet diagnose`` starts it (``fleet.engine.local_cluster``), one
    task of ``diagnose_bag``: the worker idle before the bag, its peak during it, and what it keeps
    after it (freed memory the allocator has not given back to the OS; with the nanny's
    ``MALLOC_TRIM_THRESHOLD_`` unset, see ``LOCAL_CONFIG``).
    """
    import threading

    import psutil
    from distributed import Client

    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.fleet.engine import local_cluster
    from tire_start_ros.fleet.jobs import diagnose_bag
    from tire_start_ros.testing import synth
    from tire_start_ros.testing.input_bags import write_bag

    data = synth.generate(effect="tire_warmup", seed=7, duration=MEMORY_SECONDS, rate=MEMORY_RATE,
                          tpms=True).data
    bag = write_bag(data, folder / "ten_minutes")
    size = sum(f.stat().st_size for f in bag.iterdir())
    values = load_params_file(PARAMS)
    with local_cluster(1) as cluster, Client(cluster) as client:
        proc = psutil.Process(next(iter(client.run(os.getpid).values())))
        time.sleep(2.0)
        idle = proc.memory_info().rss
        peak, done = idle, threading.Event()

        def sample() -> None:
            nonlocal peak
            while not done.is_set():
                peak = max(peak, proc.memory_info().rss)
                time.sleep(0.1)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        result = client.submit(diagnose_bag, str(bag), values, PARAMS, pure=False).result()
        done.set()
        sampler.join()
        time.sleep(2.0)
        after = proc.memory_info().rss
    cause = result["document"]["cause"] if result["status"] == "ok" else f"error: {result.get('error')}"
    return {"idle": idle, "peak": peak, "after": after, "bag_bytes": size, "seconds": result["seconds"],
            "cause": cause, "load": os.getloadavg()[0]}


def _rate(n: int, wall: float) -> float:
    return 60.0 * n / wall if wall > 0 else float("nan")


def run(quick: bool = False, n_bags: int | None = None, bag_seconds: float | None = None) -> dict[str, Any]:
    n, seconds = (QUICK_BAGS, QUICK_SECONDS) if quick else (N_BAGS, SECONDS)
    n, seconds = n_bags or n, bag_seconds or seconds
    tmp = Path(tempfile.mkdtemp(prefix="bench_fleet_"))
    try:
        t0 = time.perf_counter()
        bags = make_fleet(tmp / "bags", n, seconds)
        t_gen = time.perf_counter() - t0
        size = sum(f.stat().st_size for b in bags for f in b.iterdir())
        runs = {"serial loop": run_serial(bags)}
        for w in (1, 2):
            name = f"fleet diagnose, {w} worker{'s' if w > 1 else ''}"
            runs[name] = run_fleet(tmp / "bags", w, tmp / f"out_{w}")
        runs["two serial loops side by side (no engine)"] = run_two_loops(bags)
        memory = None if quick else measure_worker_memory(tmp)
        errors = [f"{k}: {r['out']['error']}" for k, r in runs.items() if "error" in r["out"]]
        serial = runs["serial loop"]
        base_rate = _rate(n, serial["wall"])
        ref = {str(Path(p).resolve()): c for p, c in serial["out"].get("causes", {}).items()}
        rows = []
        for name, r in runs.items():
            rate = _rate(n, r["wall"])
            got = {str(Path(p).resolve()): c for p, c in r["out"].get("causes", {}).items()}
            same = "–" if name == "serial loop" else ("yes" if got == ref and got else "no")
            inside = r["out"].get("inside", float("nan"))
            rows.append([name, f"{r['wall']:.0f} s", f"{r['cpu']:.0f} s", f"{r['cpu'] / n:.1f} s",
                         f"{inside / n:.2f} s", f"{rate:.2f}", f"{rate / base_rate:.2f}×", same,
                         f"{r['load_before']:.1f} → {r['load_after']:.1f}"])
        r1 = base_rate and _rate(n, runs["fleet diagnose, 1 worker"]["wall"]) / base_rate
        r2 = base_rate and _rate(n, runs["fleet diagnose, 2 workers"]["wall"]) / base_rate
        causes = {}
        for c in ref.values():
            causes[c] = causes.get(c, 0) + 1
        notes = [f"{n} bags of {seconds:.0f} s at {RATE:.0f} Hz ({size / 1e6:.1f} MB in all, generated "
                 f"in {t_gen:.0f} s), hidden effects cycling through {', '.join(dict.fromkeys(EFFECTS))}; "
                 "causes named by the serial loop: "
                 + ", ".join(f"{k} {v}" for k, v in sorted(causes.items())),
                 "CPU is user + system time of the run's processes (the cluster's included); wall far above "
                 "CPU / workers means the machine was shared during the run (the load column). CPU per bag "
                 "does not depend on the load: 2 × serial CPU / fleet CPU bounds what 2 workers reach on "
                 "an idle 2-core machine.",
                 "One run each, in this order; the machine is shared by several engineers, so the load "
                 "average is given beside each figure.",
                 "The last row is no engine at all: two plain processes with half the bags each, what 2 "
                 "workers could reach on this machine at the same load; 2 workers are compared with it "
                 "to separate the engine's cost from the machine's."]
        two = runs["two serial loops side by side (no engine)"]
        if two["wall"] > 0 and not errors:
            vs_two = two["wall"] / runs["fleet diagnose, 2 workers"]["wall"]
            notes.append(f"2 workers reach {vs_two:.2f}× the bags per minute of the two plain loops.")
        notes += errors
        tables = [{"caption": "throughput",
                   "header": ["run", "wall", "CPU", "CPU per bag", "in the job per bag", "bags/min",
                              "vs serial", "same causes as serial", "load (1 min)"],
                   "rows": rows}]
        if memory is not None:
            mb = 1e6
            tables.append({
                "caption": f"memory of one worker, a {MEMORY_SECONDS / 60:.0f}-minute {MEMORY_RATE:.0f} Hz "
                           f"bag ({memory['bag_bytes'] / mb:.0f} MB, hidden tire warm-up)",
                "header": ["worker idle", "peak during the bag", "after the bag", "diagnosis",
                           "cause named", "load (1 min)"],
                "rows": [[f"{memory['idle'] / mb:.0f} MB", f"{memory['peak'] / mb:.0f} MB",
                          f"{memory['after'] / mb:.0f} MB", f"{memory['seconds']:.0f} s", memory["cause"],
                          f"{memory['load']:.1f}"]]})
        return {
            "title": "Fleet: serial loop vs Dask distributed",
            "description": "`fleet diagnose` on an embedded LocalCluster against the serial loop over the "
            "same per-bag function (`fleet.jobs.diagnose_bag`), each a fresh process timed from outside. "
            "Ratio: bags per minute over the serial loop's.",
            "tables": tables,
            "checks": [
                check(f"2 workers ≥ {GOAL_TWO_WORKERS}× the serial loop", f"{r2:.2f}×",
                      None if errors else r2 >= GOAL_TWO_WORKERS),
                check("1 worker within 10 % of the serial loop (engine overhead)", f"{r1:.2f}×",
                      None if errors else r1 >= GOAL_ONE_WORKER),
            ],
            "notes": notes,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    if not worker_main(sys.argv[1:], _serial_worker):
        import argparse

        ap = argparse.ArgumentParser(description="fleet throughput: serial loop vs Dask 1 and 2 workers")
        ap.add_argument("--quick", action="store_true")
        ap.add_argument("--bags", type=int, default=None)
        ap.add_argument("--seconds", type=float, default=None)
        a = ap.parse_args()
        print(json.dumps(run(quick=a.quick, n_bags=a.bags, bag_seconds=a.seconds), indent=1))
