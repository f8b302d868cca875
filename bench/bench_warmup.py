"""Cost of one ``TireWarmup.step`` call (the node calls it once per sample).

    python -m bench.bench_warmup
"""

from __future__ import annotations

import statistics
import time

from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import TireWarmup


def _time_calls(warm: TireWarmup, calls: int, speed: float) -> float:
    step = warm.step
    start = time.perf_counter()
    for _ in range(calls):
        step(-30.0, speed, 0.001)
    return (time.perf_counter() - start) / calls


def run(calls: int = 100_000, repeats: int = 7) -> dict[str, dict[str, float]]:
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


def main() -> None:
    results = run()
    print(f"{'call':<28}{'median µs':>11}{'min µs':>9}{'max µs':>9}")
    for name, r in results.items():
        print(f"{name:<28}{r['median_us']:>11.2f}{r['min_us']:>9.2f}{r['max_us']:>9.2f}")
    first = next(iter(results.values()))
    print(f"({int(first['repeats'])} repeats of {int(first['calls'])} calls, time.perf_counter)")


if __name__ == "__main__":
    main()
