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

from tire_start_ros.analysis.dataset import Dataset  # noqa: E402
from tire_start_ros.testing.input_bags import write_bag  # noqa: E402
from tire_start_ros.testing.synth import AMBIENT_C, DRIVE_CYCLE  # noqa: E402

SEED = 20260115
# The drive's documented start (bags/README.md), 2026-01-15T07:00:00Z, a winter morning; the other
# synthetic bags start at tire_start_ros.testing.input_bags.START_NS.
DRIVE_START_NS = int(dt.datetime(2026, 1, 15, 7, 0, tzinfo=dt.timezone.utc).timestamp()) * 10**9

DURATION_S = 120.0
# Drive cycle (DRIVE_CYCLE): (time s, speed m/s), linear in between. Parked, town, highway, slowing,
# stop; the generator stretches the same cycle to its record's duration.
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
    """Inputs only: wheel/force at 1 kHz, vehicle/speed at 10 Hz, ambient/temperature at 1 Hz."""
    rng = np.random.default_rng(SEED)
    bag = out / "cold_start_drive"
    if bag.exists():
        shutil.rmtree(bag)
    n = int(DURATION_S * 1000)
    t = np.arange(n) * 1e-3
    force = road_force(t, speed_profile(t), rng)
    speed = np.repeat(np.round(speed_profile(np.arange(int(DURATION_S * 10)) * 0.1), 3), 100)[:n]  # held
    zeros = np.zeros(n)
    drive = Dataset(t, force, zeros, zeros, None, None, np.full(n, AMBIENT_C), speed)
    return write_bag(drive, bag, start_ns=DRIVE_START_NS, frame_id="wheel", road_every=None)


MEASURED_DEMO = {"effect": "tire_warmup", "strength": 1.0, "seed": SEED, "duration": 60.0, "rate": 200.0}


def measured_demo(out: Path) -> Path:
    """Measured-style data for `tire-start diagnose`: the normal car on a cold start at -30 degC with
    the tire warm-up effect at moderate strength (tire_start_ros/testing/synth.py), TPMS included."""
    from tire_start_ros.testing.synth import generate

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
