"""Cost of one ``TireWarmup.step`` call (the node calls it once per sample).

    python -m bench.bench_warmup          # this table only
    python -m bench.run --only warmup     # as a section of bench/RESULTS.md
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import TireWarmup

GOAL_US = 5.0  # "at most a few microseconds a call"


def _time_calls(warm: TireWarmup, calls: int, speed: float) -> float:
    step = warm.step
    start = time.perf_counter()
    for _ in range(calls):
        step(-30.0, speed, 0.001)
    return (time.perf_counter() - start) / calls


def measure(calls: int = 100_000, repeats: int = 7) -> dict[str, dict[str, float]]:
    """Median, min and max (µs per call) over ``repeats`` runs of ``calls`` steps, per variant."""
    variants = {
        "step (defaults)": WarmupParams.from_values(),
        "step (speed-dependent k1)": WarmupParams.from_values({"speed_dependent_damping": True}),
    }
    results: dict[str, dict[str, float]] = {}
    for name, params in variants.items():
        warm = TireWarmup.cold_start(-30.0, 10.0, params)
        _time_calls(warm, min(calls, 10_000), 15.0)  # warm up
        samples = [_time_calls(warm, calls, 15.0) * 1e6 for _ in range(repeats)]
        results[name] = {
            "median_us": statistics.median(samples),
            "min_us": min(samples),
            "max_us": max(samples),
            "calls": float(calls),
            "repeats": float(repeats),
        }
    return results


def run(quick: bool = False) -> dict[str, Any]:
    """The ``bench.run`` section: a table of µs per call and the few-µs check."""
    calls, repeats = (20_000, 3) if quick else (100_000, 7)
    results = measure(calls, repeats)
    rows = [[name, f"{r['median_us']:.2f}", f"{r['min_us']:.2f}–{r['max_us']:.2f}"]
            for name, r in results.items()]
    worst = max(r["median_us"] for r in results.values())
    return {
        "title": "Tire warm-up: cost per step() call",
        "description": f"{repeats} repeats of {calls} calls of `TireWarmup.step(ambient, speed, dt)` "
        "after a 10 h cold soak, timed with `time.perf_counter`.",
        "tables": [{"caption": "µs per call", "header": ["call", "median µs", "min–max µs"],
                    "rows": rows}],
        "checks": [{"goal": f"median ≤ {GOAL_US:g} µs per call (\"a few microseconds\")",
                    "value": f"{worst:.2f} µs", "passed": worst <= GOAL_US}],
        "notes": ["Plain Python floats and math in the hot path; figures vary with machine load."],
    }


def main() -> None:
    results = measure()
    print(f"{'call':<28}{'median µs':>11}{'min µs':>9}{'max µs':>9}")
    for name, r in results.items():
        print(f"{name:<28}{r['median_us']:>11.2f}{r['min_us']:>9.2f}{r['max_us']:>9.2f}")
    first = next(iter(results.values()))
    print(f"({int(first['repeats'])} repeats of {int(first['calls'])} calls, time.perf_counter)")


if __name__ == "__main__":
    main()
