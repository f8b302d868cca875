"""``tire-start simulate``: the offline response to a step or to a CSV of inputs."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.model.simulate import METHODS, input_matrix, simulate

INPUT_COLUMNS = ("force", "road_height", "actuator_force")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="offline response x1, x2 to a step force or a CSV of inputs",
        description="Simulate the constant-coefficient quarter car (contract §1). Inputs are held "
        "from one sample to the next (zero-order hold); x at t_n depends on inputs before t_n.",
    )
    p.add_argument("--params", required=True,
                   help="parameter file, or a preset: adverse, normal, quanser_rig")
    p.add_argument(
        "--input", default="step",
        help="'step' (unit Heaviside force, the seed's H(t)) or a CSV with columns t and any of "
        "force [N], road_height [m], actuator_force [N] (uniform t)",
    )
    p.add_argument("--step-force", type=float, default=1.0, help="step height in N (default 1)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds, for --input step (default 10)")
    p.add_argument("--dt", type=float, default=1e-3, help="sample time in s, for --input step (default 1e-3)")
    p.add_argument("--method", choices=METHODS, default="state-space")
    p.add_argument("--out", type=Path, help="CSV with columns t,x1,x2 (default: stdout)")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the CSV")
    p.set_defaults(func=run)


def read_input_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, u) from a CSV; every problem is reported with its row and column."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not rows:
        raise UserError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    if "t" not in header:
        raise UserError(f"{path}: no 't' column (found: {', '.join(header)})")
    used = [c for c in INPUT_COLUMNS if c in header]
    if not used:
        raise UserError(f"{path}: no input column (need any of {', '.join(INPUT_COLUMNS)})")
    cols = {name: header.index(name) for name in ("t", *used)}
    data = np.zeros((len(rows) - 1, len(cols)))
    for r, row in enumerate(rows[1:], start=2):
        for c, (name, idx) in enumerate(cols.items()):
            try:
                value = float(row[idx])
            except (IndexError, ValueError):
                cell = row[idx] if idx < len(row) else "<missing>"
                raise UserError(f"{path}: row {r}, column {name!r}: not a number ({cell!r})") from None
            if not math.isfinite(value):
                raise UserError(f"{path}: row {r}, column {name!r}: not finite ({value})")
            data[r - 2, c] = value
    if len(data) < 2:
        raise UserError(f"{path}: need at least two rows of data")
    t = data[:, 0]
    dts = np.diff(t)
    bad = np.flatnonzero(dts <= 0)
    if bad.size:
        raise UserError(f"{path}: row {bad[0] + 3}, column 't': time does not increase")
    if np.ptp(dts) > 1e-6 * np.mean(dts):
        raise UserError(
            f"{path}: column 't' is not uniformly sampled (dt from {dts.min():g} to {dts.max():g} s)"
        )
    u = input_matrix(len(t), **{name: data[:, i + 1] for i, name in enumerate(used)})
    return t, u


def run(args: argparse.Namespace) -> int:
    params = load_model_params(args.params)
    if args.input == "step":
        if not (args.dt > 0 and math.isfinite(args.dt)):
            raise UserError(f"--dt must be a positive number of seconds, got {args.dt}")
        if not (args.duration > 0 and math.isfinite(args.duration)):
            raise UserError(f"--duration must be a positive number of seconds, got {args.duration}")
        n = int(round(args.duration / args.dt)) + 1
        t = np.arange(n) * args.dt
        u = input_matrix(n, force=args.step_force)
        dt = args.dt
    else:
        t, u = read_input_csv(Path(args.input))
        dt = float(np.mean(np.diff(t)))
    y = simulate(params, dt, u, args.method)
    if args.json:
        print_json(
            {
                "method": args.method,
                "samples": int(len(t)),
                "dt": dt,
                "x1": {"peak": float(np.max(np.abs(y[:, 0]))), "final": float(y[-1, 0])},
                "x2": {"peak": float(np.max(np.abs(y[:, 1]))), "final": float(y[-1, 1])},
                "out": str(args.out) if args.out else None,
            }
        )
    if args.out or not args.json:
        fh = args.out.open("w", newline="") if args.out else sys.stdout
        try:
            w = csv.writer(fh)
            w.writerow(["t", "x1", "x2"])
            for row in zip(t, y[:, 0], y[:, 1], strict=True):
                w.writerow([f"{v:.17g}" for v in row])
        finally:
            if args.out:
                fh.close()
    return 0
