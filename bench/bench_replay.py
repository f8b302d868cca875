"""Replay speed: a 10-minute 1 kHz bag through the node's model, decoding and writing included."""

from __future__ import annotations

import shutil
import statistics
import tempfile
from pathlib import Path
from typing import Any

GOAL = 20.0  # x real time (issue 5)


def make_bag(path: Path, seconds: float) -> int:
    """The replay tests' input bag (force 1 kHz, road 100 Hz, speed 10 Hz, ambient 1 Hz)."""
    from tire_start_ros.testing.input_bags import write_input_bag

    write_input_bag(path, seconds=seconds)
    return int(seconds * 1000)


def run(quick: bool = False) -> dict[str, Any]:
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.runtime.replay import replay

    seconds = 60.0 if quick else 600.0
    repeats = 1 if quick else 3
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    try:
        samples = make_bag(tmp / "in", seconds)
        factors, walls = [], []
        for i in range(repeats):
            result = replay(tmp / "in", settings_from_values({"warmup": True}), tmp / f"out{i}")
            factors.append(result.realtime_factor)
            walls.append(result.wall_s)
            size = sum(f.stat().st_size for f in (tmp / f"out{i}").iterdir())
            shutil.rmtree(tmp / f"out{i}")
        median = statistics.median(factors)
        rows = [[f"{seconds:.0f} s at 1 kHz ({samples:,} force samples, 9 input+output topics)",
                 f"{statistics.median(walls):.2f} s ({min(walls):.2f}–{max(walls):.2f})",
                 f"{median:.1f}× ({min(factors):.1f}–{max(factors):.1f})", f"{size / 1e6:.1f} MB"]]
        return {
            "title": "Replay: the node's model over a bag, as fast as possible",
            "description": "`tire_start_ros.runtime.replay.replay` with warm-up on: read and decode the "
                           "inputs, run RealtimeSuspension, encode and write the inputs and all 8 output "
                           "topics per sample (zstd). Median (min–max) over repeats.",
            "tables": [{"caption": "replay wall time and speed", "header": ["bag", "wall time",
                                                                            "× real time", "output bag"],
                        "rows": rows}],
            "checks": [{"goal": f"replay ≥ {GOAL:.0f}× real time on a 10-minute 1 kHz bag",
                        "value": f"{median:.1f}×" + (" (quick run: 60 s bag)" if quick else ""),
                        "passed": median >= GOAL}],
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
