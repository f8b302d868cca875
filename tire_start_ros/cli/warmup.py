"""``tire-start warmup``: the tire's temperature, pressure, c1 and k1 over a cold start (contract §4)."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.tire.drive import DriveResult, cold_soak_report, simulate_drive
from tire_start_ros.tire.parameters import WarmupParams
from tire_start_ros.tire.warmup import AMBIENT_RANGE_C, MAX_SPEED_MPS

DT_S = 1.0  # offline step; the update is exact, 1 s only sets the output resolution


class WarmupInputError(UserError):
    """A mistake in the warm-up command's options or speed profile."""


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "warmup",
        help="tire temperature, pressure, stiffness and damping over a cold start",
        description="Cold soak (parked at --ambient for --soak-hours after setting the pressure), "
        "then a drive at --speed or along --speed-profile. Pressures are gauge, in Pa.",
    )
    parser.add_argument("--ambient", type=float, default=-30.0, metavar="C",
                        help="ambient air temperature, degC, -60..60 (default -30, the seed's)")
    parser.add_argument("--soak-hours", type=float, default=10.0, metavar="H",
                        help="hours parked before the start (default 10)")
    parser.add_argument("--set-pressure", type=float, default=240000.0, metavar="PA",
                        help="gauge pressure set before parking, Pa (default 240000)")
    parser.add_argument("--set-temperature", type=float, default=20.0, metavar="C",
                        help="temperature at which the pressure was set, degC (default 20)")
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument("--speed", type=float, default=None, metavar="V",
                       help="steady speed, m/s (default 15)")
    speed.add_argument("--speed-profile", type=Path, default=None, metavar="FILE.csv",
                       help="CSV with columns t,speed (s, m/s); each speed holds until the next row")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="drive duration, s (default 3600, or the profile's last t)")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                        help="plot temperature, pressure, c1 and k1 over time")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE.csv",
                        help="write the time series as CSV")
    parser.set_defaults(func=run)


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise WarmupInputError(f"{name} must be finite, got {value}")
    return value


def read_speed_profile(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``t,speed`` rows (a header line is optional); errors name the row and column."""
    try:
        with path.open(newline="") as handle:
            rows = [row for row in csv.reader(handle) if row and any(c.strip() for c in row)]
    except OSError as exc:
        raise WarmupInputError(f"--speed-profile: cannot read {path}: {exc.strerror}") from None
    if rows and rows[0][0].strip().lower() in ("t", "time", "t_s", "time_s"):
        header, rows, first = [c.strip().lower() for c in rows[0]], rows[1:], 2
        if len(header) < 2 or header[1] not in ("speed", "speed_mps", "v"):
            raise WarmupInputError(f"--speed-profile {path}: expected header t,speed, got {','.join(header)}")
    else:
        first = 1
    if not rows:
        raise WarmupInputError(f"--speed-profile {path}: no data rows")
    times, speeds = [], []
    for number, row in enumerate(rows, start=first):
        if len(row) < 2:
            raise WarmupInputError(f"--speed-profile {path}: row {number}: expected 2 columns t,speed")
        values = []
        for column, text in zip(("t", "speed"), row[:2], strict=True):
            try:
                value = float(text)
            except ValueError:
                raise WarmupInputError(
                    f"--speed-profile {path}: row {number}, column {column}: not a number: {text!r}"
                ) from None
            if not math.isfinite(value):
                raise WarmupInputError(f"--speed-profile {path}: row {number}, column {column}: not finite")
            values.append(value)
        t, v = values
        if times and t <= times[-1]:
            raise WarmupInputError(f"--speed-profile {path}: row {number}, column t: times must increase")
        if not 0.0 <= v <= MAX_SPEED_MPS:
            raise WarmupInputError(
                f"--speed-profile {path}: row {number}, column speed: must be in "
                f"[0, {MAX_SPEED_MPS:g}] m/s, got {v}"
            )
        times.append(t)
        speeds.append(v)
    return np.array(times), np.array(speeds)


def run(args: argparse.Namespace) -> int:
    ambient = _finite("--ambient", args.ambient)
    if not AMBIENT_RANGE_C[0] <= ambient <= AMBIENT_RANGE_C[1]:
        raise WarmupInputError(f"--ambient must be in [-60, 60] degC, got {ambient:g}")
    soak_hours = _finite("--soak-hours", args.soak_hours)
    if soak_hours < 0.0:
        raise WarmupInputError(f"--soak-hours must be >= 0, got {soak_hours:g}")
    params = WarmupParams.from_values(
        {
            "set_pressure": _finite("--set-pressure", args.set_pressure),
            "set_temperature": _finite("--set-temperature", args.set_temperature),
        }
    )
    if args.speed_profile is not None:
        profile = read_speed_profile(args.speed_profile)
        speed: float | tuple[np.ndarray, np.ndarray] = profile
        default_duration = float(profile[0][-1]) if profile[0][-1] > 0.0 else 3600.0
    else:
        value = _finite("--speed", 15.0 if args.speed is None else args.speed)
        if not 0.0 <= value <= MAX_SPEED_MPS:
            raise WarmupInputError(f"--speed must be in [0, {MAX_SPEED_MPS:g}] m/s, got {value:g}")
        speed, default_duration = value, 3600.0
    duration = _finite("--duration", default_duration if args.duration is None else args.duration)
    if duration <= 0.0:
        raise WarmupInputError(f"--duration must be > 0 s, got {duration:g}")

    soak = cold_soak_report(params, ambient, soak_hours)
    drive = simulate_drive(params, ambient, speed, duration, min(DT_S, duration), soak_hours)
    doc = {"cold_soak": soak, "drive": drive.summary()}
    if args.out is not None:
        write_csv(args.out, drive)
    if args.plot is not None:
        plot(args.plot, drive, doc["drive"]["speed_mps"])
    if args.json:
        print_json(doc)
    else:
        print(format_table(doc))
    return 0


def write_csv(path: Path, drive: DriveResult) -> None:
    columns = {
        "t": drive.time_s,
        "speed": drive.speed_mps,
        "temperature_c": drive.temperature_c,
        "pressure_pa": drive.pressure_pa,
        "tire_stiffness": drive.tire_stiffness,
        "tire_damping": drive.tire_damping,
        "flat_spot_amplitude": drive.flat_spot_amplitude,
    }
    data = np.column_stack(list(columns.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.9g")


def plot(path: Path, drive: DriveResult, speed: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    minutes = drive.time_s / 60.0
    panels = [
        ("tire temperature (°C)", drive.temperature_c, drive.settled.temperature_c),
        ("gauge pressure (kPa)", drive.pressure_pa / 1e3, drive.settled.pressure_pa / 1e3),
        ("tire stiffness c1 (MN/m)", drive.tire_stiffness / 1e6, drive.settled.tire_stiffness / 1e6),
        ("tire damping k1 (N·s/m)", drive.tire_damping, drive.settled.tire_damping),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for ax, (label, y, settled) in zip(axes.flat, panels, strict=True):
        ax.plot(minutes, y, lw=1.8)
        ax.axhline(settled, color="grey", ls="--", lw=1.0, label="settled")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    t90 = drive.time_to_90_percent("temperature_c")
    if t90 is not None:
        for ax in axes.flat:
            ax.axvline(t90 / 60.0, color="tab:red", ls=":", lw=1.0, label="90 % of temperature rise")
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time since start (min)")
    what = f"{speed:g} m/s" if speed is not None else "speed profile"
    fig.suptitle(f"Cold start at {drive.ambient_c:g} °C ambient, {what}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt_time(seconds: float | None) -> str:
    return "not reached" if seconds is None else f"{seconds:7.0f} s ({seconds / 60.0:4.1f} min)"


def format_table(doc: dict[str, Any]) -> str:
    soak, drive = doc["cold_soak"], doc["drive"]
    lines = [
        f"Cold soak: {soak['soak_hours']:g} h at {soak['ambient_c']:g} degC "
        f"(tire {soak['temperature_c']:.2f} degC)",
        f"  {'law':<28}{'gauge kPa':>12}{'drop %':>10}",
        f"  {'naive gauge-proportional':<28}{soak['naive_gauge_law_pa'] / 1e3:>12.1f}"
        f"{soak['naive_gauge_law_drop_percent']:>10.2f}",
        f"  {'gas law, fixed volume':<28}{soak['gas_law_fixed_volume_pa'] / 1e3:>12.1f}"
        f"{soak['gas_law_fixed_volume_drop_percent']:>10.2f}",
        f"  {'model (compliant carcass)':<28}{soak['pressure_pa'] / 1e3:>12.1f}"
        f"{soak['drop_percent']:>10.2f}",
        f"  {'measured (seed, 10 h at -30)':<28}{'':>12}{soak['measured_drop_percent']:>10.2f}",
        "",
        "Drive: " + (f"{drive['speed_mps']:g} m/s" if drive["speed_mps"] is not None
                     else f"speed profile (final {drive['final_speed_mps']:g} m/s)")
        + f" for {drive['duration_s']:g} s",
        f"  {'':<10}{'T degC':>10}{'p kPa':>10}{'c1 MN/m':>10}{'k1 N*s/m':>10}",
    ]
    for key in ("start", "end", "settled"):
        s = drive[key]
        lines.append(
            f"  {key:<10}{s['temperature_c']:>10.2f}{s['pressure_pa'] / 1e3:>10.1f}"
            f"{s['tire_stiffness'] / 1e6:>10.4f}{s['tire_damping']:>10.3f}"
        )
    t90 = drive["time_to_90_percent_s"]
    lines += [
        f"  time to 90 % of the temperature rise: {_fmt_time(t90['temperature'])}",
        f"  time to 90 % of the pressure rise:    {_fmt_time(t90['pressure'])}",
        f"  flat spot gone after:                 {_fmt_time(drive['flat_spot_gone_s'])}",
    ]
    return "\n".join(lines)
