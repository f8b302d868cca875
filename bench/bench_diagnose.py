"""Diagnose speed: load + diagnose a 10-minute 1 kHz measured bag (issue 6: under 2 minutes)."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

GOAL_S = 120.0
RATE = 1000.0
EPOCH_NS = 946_684_800 * 1_000_000_000


def make_bag(path: Path, seconds: float) -> str:
    """A measured-style bag from the test generator (tire warm-up at moderate strength)."""
    from tire_start_ros.testing import synth
    from tire_start_ros.testing.input_bags import write_bag

    data = synth.generate(effect="tire_warmup", strength=1.0, seed=1, duration=seconds, rate=RATE).data
    write_bag(data, path)
    return "synth: tire_warmup at strength 1 (cold start at −30 °C, speed changes), 1 % sensor noise"


def run(quick: bool = False) -> dict[str, Any]:
    from tire_start_ros.analysis.load import load_bag
    from tire_start_ros.config.params_file import load_model_params

    seconds = 60.0 if quick else 600.0
    tmp = Path(tempfile.mkdtemp(prefix="bench_diagnose_"))
    notes: list[str] = []
    try:
        what = make_bag(tmp / "bag", seconds)
        hidden = "tire_warmup" if what.startswith("synth") else "none"
        size = sum(f.stat().st_size for f in (tmp / "bag").iterdir())
        t0 = time.perf_counter()
        data = load_bag(tmp / "bag")
        t_load = time.perf_counter() - t0
        from tire_start_ros.analysis.diagnosis import diagnose

        t1 = time.perf_counter()
        diag = diagnose(data, load_model_params("normal"))
        t_diag = time.perf_counter() - t1
        cause = diag.cause
        notes += [n for n in diag.notes if "decimat" in n or "window" in n][:3]
        total = t_load + t_diag
        rows = [
            [
                f"{seconds:.0f} s at {RATE:.0f} Hz ({data.n:,} samples, {size / 1e6:.1f} MB)",
                f"{t_load:.2f} s",
                f"{t_diag:.2f} s",
                f"{total:.2f} s",
                cause,
            ]
        ]
        return {
            "title": "Diagnose: load and diagnose a measured bag",
            "description": f"`load_bag` + `diagnose` (no report) on a generated bag ({what}); the last "
            "30 % is held out. One run.",
            "tables": [
                {
                    "caption": "diagnose wall time",
                    "header": ["bag", "load", "diagnose", "total", f"named cause (hidden: {hidden})"],
                    "rows": rows,
                }
            ],
            "checks": [
                {
                    "goal": f"load + diagnose a 10-minute 1 kHz bag in < {GOAL_S:.0f} s",
                    "value": f"{total:.1f} s" + (" (quick run: 60 s bag)" if quick else ""),
                    "passed": total < GOAL_S,
                }
            ],
            "notes": notes,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
