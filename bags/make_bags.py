"""Generate the bundled bags (see bags/README.md): ``.venv/bin/python bags/make_bags.py [--out DIR]``.

Deterministic: a fixed seed and a fixed start time, so a rerun gives the same messages.
"""

from __future__ import annotations

import argparse
import datetime as dt
import shutil
import sys
from pathlib import Path

import numpy as np
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tire_start_ros.bags import BagWriter  # noqa: E402
from tire_start_ros.bags.topics import make_message  # noqa: E402

SEED = 20260115
# 2026-01-15T07:00:00Z, a winter morning.
START_NS = int(dt.datetime(2026, 1, 15, 7, 0, tzinfo=dt.timezone.utc).timestamp()) * 10**9

DURATION_S = 120.0
AMBIENT_C = -30.0
# Drive cycle: (time s, speed m/s), linear in between. Parked, town, highway, slowing, stop.
DRIVE_CYCLE = [(0, 0.0), (8, 0.0), (25, 14.0), (45, 14.0), (58, 25.0), (90, 25.0), (102, 8.0),
               (112, 8.0), (118, 0.0), (120, 0.0)]
# Bumps: (time s, peak N, length s), half-sine force pulses.
BUMPS = [(35.0, 1500.0, 0.05), (70.0, -1200.0, 0.08), (80.0, 1800.0, 0.04), (106.0, 1000.0, 0.06)]


def speed_profile(t: np.ndarray) -> np.ndarray:
    ts, vs = zip(*DRIVE_CYCLE, strict=True)
    return np.interp(t, ts, vs)


def road_force(t: np.ndarray, speed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Dynamic vertical wheel force in N (static load excluded): low-pass road noise + bumps.

    White noise through a 4th-order Butterworth low-pass at 15 Hz, scaled to an RMS of
    20 N + 300 N·v/25 m/s (rougher at speed, almost quiet when parked), plus half-sine bumps.
    """
    fs = 1.0 / (t[1] - t[0])
    b, a = signal.butter(4, 15.0, fs=fs)
    noise = signal.lfilter(b, a, rng.standard_normal(t.size))
    noise /= np.std(noise)
    force = noise * (20.0 + 300.0 * speed / 25.0)
    for t0, peak, length in BUMPS:
        inside = (t >= t0) & (t < t0 + length)
        force[inside] += peak * np.sin(np.pi * (t[inside] - t0) / length)
    return np.round(force, 0)  # 1 N resolution, like a logged load cell (and it compresses well)


def cold_start_drive(out: Path) -> Path:
    rng = np.random.default_rng(SEED)
    bag = out / "cold_start_drive"
    if bag.exists():
        shutil.rmtree(bag)
    t_force = np.arange(int(DURATION_S * 1000)) * 1e-3
    force = road_force(t_force, speed_profile(t_force), rng)
    t_speed = np.arange(int(DURATION_S * 10)) * 0.1
    speed = np.round(speed_profile(t_speed), 3)
    t_amb = np.arange(int(DURATION_S))
    events = [(round(t * 1e9), 0, "ambient/temperature", AMBIENT_C) for t in t_amb]
    events += [(round(t * 1e9), 1, "vehicle/speed", v) for t, v in zip(t_speed, speed, strict=True)]
    events += [(round(t * 1e9), 2, "wheel/force", f) for t, f in zip(t_force, force, strict=True)]
    events.sort()
    with BagWriter(bag, wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("ambient/temperature", "sensor_msgs/msg/Temperature")
        w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        for offset, _, topic, value in events:
            stamp = START_NS + offset
            w.write(topic, make_message(topic, float(value), stamp, frame_id="wheel"), stamp)
    return bag


MEASURED_DEMO = {"effect": "tire_warmup", "strength": 1.0, "seed": SEED, "duration": 60.0, "rate": 200.0}


def measured_demo(out: Path) -> Path:
    """Measured-style data for `tire-start diagnose`: the normal car on a cold start at -30 degC with
    the tire warm-up effect at moderate strength (tire_start_ros/analysis/synth.py), TPMS included."""
    from tire_start_ros.analysis.synth import generate, write_bag

    bag = out / "measured_demo"
    if bag.exists():
        shutil.rmtree(bag)
    syn = generate(params="normal", tpms=True, **MEASURED_DEMO)
    return write_bag(syn.data, bag)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                    help="where to write the bags (default: bags/)")
    args = ap.parse_args(argv)
    for bag in (cold_start_drive(args.out), measured_demo(args.out)):
        size = sum(p.stat().st_size for p in bag.iterdir())
        print(f"{bag}: {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
