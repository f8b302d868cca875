"""``tire-start synth``: a measured-style bag from a ground-truth quarter car with one hidden effect.

The truth (effect, strength, constants) is written next to the bag as ``truth.json`` only with
``--truth FILE``, so a diagnosis run on the bag cannot see it.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path
from typing import Any

from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.testing.synth import GENERATOR_EFFECTS


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="write a measured-style bag from a ground truth with one hidden effect",
        description="Quarter car on a cold-start drive (-30 degC, speed changes), ISO 8608 road and wheel "
        "force, with one effect (or none) at a dimensionless strength (1 = moderate, see "
        "tire_start_ros/testing/synth.py), plus 1 % white sensor noise on x1 and x2.",
    )
    parser.add_argument(
        "--effect", default="none", choices=GENERATOR_EFFECTS,
        help="the hidden effect (default none); the last ones are outside the diagnosis's library"
    )
    parser.add_argument("--strength", type=float, default=1.0, help="dimensionless strength, 1 = moderate")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds (default 60)")
    parser.add_argument("--rate", type=float, default=250.0, metavar="HZ", help="sample rate (default 250)")
    parser.add_argument("--params", default="normal", metavar="P", help="the car's preset or parameter file")
    parser.add_argument(
        "--tpms", action="store_true", help="also write measured/tire_temperature and pressure"
    )
    parser.add_argument("--noise", type=float, default=0.01, help="sensor noise as a fraction of RMS (0.01)")
    parser.add_argument("--truth", type=Path, metavar="FILE", help="write the ground truth as JSON here")
    parser.add_argument("--force", action="store_true", help="overwrite an existing bag")
    parser.add_argument("--out", type=Path, required=True, metavar="BAG", help="bag directory to write")
    parser.add_argument("--json", action="store_true", help="print a JSON summary (without the truth)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.analysis.dataset import MIN_SAMPLES
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.testing.input_bags import write_bag
    from tire_start_ros.testing.synth import generate

    for name in ("strength", "duration", "rate", "noise"):
        v = getattr(args, name)
        if not math.isfinite(v) or v < 0 or (name in ("duration", "rate") and v <= 0):
            raise UserError(
                f"--{name} must be a finite number{' > 0' if name in ('duration', 'rate') else ' >= 0'}"
            )
    if args.duration * args.rate < MIN_SAMPLES:
        raise UserError(f"--duration x --rate must give at least {MIN_SAMPLES} samples")
    if args.out.exists():
        if not args.force:
            raise UserError(f"{args.out} exists (use --force to overwrite)")
        shutil.rmtree(args.out) if args.out.is_dir() else args.out.unlink()
    params = load_model_params(args.params)
    syn = generate(
        args.effect, args.strength, args.seed, args.duration, args.rate, params, args.tpms, args.noise
    )
    write_bag(syn.data, args.out)
    if args.truth is not None:
        args.truth.write_text(json.dumps(syn.truth, indent=2) + "\n")
    summary = {
        "bag": str(args.out),
        "samples": syn.data.n,
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "tpms": bool(args.tpms),
        "truth_file": str(args.truth) if args.truth else None,
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"wrote {args.out}: {syn.data.n} samples at {args.rate:g} Hz"
            + (f", truth in {args.truth}" if args.truth else "")
        )
    return 0
