"""A synthetic input bag (force, road, ambient, speed) for tests and benchmarks of the replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tire_start_ros.bags import cdr
from tire_start_ros.bags.writer import BagWriter

START_NS = 1_800_000_000 * 10**9  # 2027-01-15T08:00:00Z


def write_input_bag(path: Path, seconds: float = 5.0, rate_hz: int = 1000,
                    seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Random force at rate_hz (400 N RMS), road height held 10 samples (4 mm RMS), ambient −30 °C
    at 1 Hz, speed ramping 0.01 m/s per sample up to 25 m/s at 10 Hz. Returns (force, road)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    force = rng.normal(0.0, 400.0, n)
    road = np.repeat(rng.normal(0.0, 0.004, n // 10 + 1), 10)[:n]
    step = 10**9 // rate_hz
    with BagWriter(path, wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("road/height", "std_msgs/msg/Float64")
        w.add_topic("ambient/temperature", "sensor_msgs/msg/Temperature")
        w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        for k in range(n):
            t = START_NS + k * step
            if k % rate_hz == 0:
                w.write("ambient/temperature", cdr.temperature(t, -30.0), t)
            if k % max(1, rate_hz // 10) == 0:
                w.write("vehicle/speed", cdr.float64(min(25.0, 0.01 * k)), t)
            if k % 10 == 0:  # road before force at equal stamps: it holds from this sample on
                w.write("road/height", cdr.float64(road[k]), t)
            w.write("wheel/force", cdr.wrench_stamped(t, force[k]), t)
    return force, road
