"""The simulator's per-sample loop (issue 15), this tree against another copy of the package, side by side.

    nice python bench/bench_loop.py [--other DIR] [--repeat 5] [--no-diagnose]

``--other DIR``: a directory holding another ``tire_start_ros`` (e.g. a copy of the tree before the
compiled loop) run the same way, in its own processes, interleaved with this one. Measures
``simulate_record`` on a 60 s, 1 kHz record with (a) strut friction and (b) a progressive tire with
a contact (steady state: median of repeats after a first call), the first call in a fresh process
with an empty numba cache (the compile) and with the cache filled, and one ``diagnose()`` of a
generated record with damper friction hidden. Not part of ``bench.run`` (a comparison of trees).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def _cases():
    from tire_start_ros.analysis.effects.nonlinear import ProgressiveTireForce, StrutFriction, wheel_substeps
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.model.terms import Contact, Terms
    from tire_start_ros.testing import synth

    p = load_model_params("normal")
    dt = 1e-3
    u = synth.generate("none", 0.0, 7, 60.0, 1000.0, p, noise=0.0).data.inputs.copy()
    u[:, 1] *= 3.0  # a rough road: the wheel lifts off now and then under (b)
    friction = Terms(forces=(StrutFriction(150.0, 1e-3, wheel_substeps(p, dt)),))
    tire = Terms(forces=(ProgressiveTireForce(0.3, 0.1),), contact=Contact(0.5 * (p.m1 + p.m2) * 9.80665))
    return p, dt, u, {"strut_friction": friction, "progressive_tire+contact": tire}


def worker(task: str, repeat: int) -> dict:
    """One measurement in this process (the tree on sys.path)."""
    if task == "diagnose":
        from tire_start_ros.analysis.diagnosis import diagnose
        from tire_start_ros.config.params_file import load_model_params
        from tire_start_ros.testing import synth

        data = synth.generate(effect="damper_friction", strength=1.0, seed=1, duration=60.0, rate=1000.0).data
        t, cpu = time.perf_counter(), time.process_time()
        diag = diagnose(data, load_model_params("normal"))
        return {"seconds": time.perf_counter() - t, "cpu": time.process_time() - cpu, "cause": diag.cause}
    from tire_start_ros.model.simulator import simulate_record

    p, dt, u, cases = _cases()
    out = {}
    for name, terms in cases.items():
        t = time.perf_counter()
        simulate_record(p, dt, u, terms)  # the first call: numba's import and compile (or cache load)
        first = time.perf_counter() - t
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            simulate_record(p, dt, u, terms)
            times.append(time.perf_counter() - t)
        out[name] = {"first": first, "median": statistics.median(times), "min": min(times), "max": max(times)}
    return out


def _spawn(tree: Path, task: str, repeat: int, cache_dir: str | None = None) -> dict:
    """Run :func:`worker` in a fresh process on the package in ``tree`` (this file by path, so the
    package comes from PYTHONPATH alone)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", task, "--repeat", str(repeat)]
    done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", type=Path, help="a directory with another tire_start_ros to compare")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-diagnose", action="store_true")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.repeat)))
        return
    trees = {"this tree": HERE} | ({"other": args.other.resolve()} if args.other else {})
    with tempfile.TemporaryDirectory(prefix="numba_cache_") as cache:
        cold = _spawn(HERE, "simulate", 1, cache)  # empty cache: the first call compiles
        warm = _spawn(HERE, "simulate", 1, cache)  # the cache written by the first process
    for name in cold:
        print(f"{name}: first call, empty numba cache {cold[name]['first']:.2f} s, "
              f"filled cache {warm[name]['first']:.3f} s (steady {warm[name]['median']:.3f} s)")
    results = {label: _spawn(tree, "simulate", args.repeat) for label, tree in trees.items()}
    for name in cold:
        for label, r in results.items():
            m = r[name]
            print(f"simulate_record 60 s at 1 kHz, {name}, {label}: median {m['median']:.3f} s "
                  f"(min {m['min']:.3f}, max {m['max']:.3f}, {args.repeat} runs)")
    if not args.no_diagnose:
        for label, tree in trees.items():
            d = _spawn(tree, "diagnose", 1)
            print(f"diagnose() 60 s at 1 kHz, damper friction hidden, {label}: {d['seconds']:.1f} s "
                  f"wall, {d['cpu']:.1f} s CPU (cause {d['cause']})")


if __name__ == "__main__":
    main()
