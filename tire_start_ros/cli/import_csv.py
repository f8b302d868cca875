"""``tire-start import-csv``: turn CSV logs into a bag of the contract's topics (§2)."""

from __future__ import annotations

import argparse
import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

from tire_start_ros.cli.common import UserError, print_json

# Relative CSV times (below 1e9 s) are placed after this epoch: 2000-01-01T00:00:00Z.
DEFAULT_EPOCH_S = 946_684_800
_ABSOLUTE_S = 1e9
# A bag stamps in signed 64-bit nanoseconds: times (s) beyond this cannot be stored (the year 2262).
BAG_TIME_LIMIT_S = 2**63 / 1e9

HELP = """\
Each CSV file forms a group with the options that follow it: FILE.csv is the first group, and
every --csv FILE starts another. --map, --time-column and --scale apply to the group they follow.
COLUMN is the exact header text or a 1-based column number (use numbers for long or repeated
headers). The message type of each topic comes from the contract's table; the CSV value is
force.z (wheel/force), temperature, fluid_pressure or data. Log time (and header.stamp where the
type has one) is the time column in seconds; times below 1e9 s are relative and are offset by
--epoch (default 946684800 s = 2000-01-01T00:00:00Z), times above are taken as Unix time.

Example (the Quanser rig):
  tire-start import-csv run1_plates.csv --map 2=road/height --map 4=measured/x1 --time-column 1
      --map 6=measured/x2 --csv run1_actuator.csv --map 2=suspension/actuator_force --out run1
"""


@dataclass
class _Group:
    path: Path
    maps: list[tuple[str, str]] = field(default_factory=list)
    scales: dict[str, float] = field(default_factory=dict)
    time_column: str = "1"


class _Event(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):  # noqa: ANN001
        events = getattr(namespace, "events", None) or []
        events.append((self.dest, values))
        namespace.events = events


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import-csv", help="turn CSV logs into a bag of the contract's topics",
        description="Turn one or more CSV logs into a rosbag2 MCAP bag of the contract's topics.",
        epilog=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path, metavar="FILE.csv", help="the first CSV file")
    p.add_argument("--csv", dest="csv", action=_Event, type=Path, metavar="FILE",
                   help="another CSV file; the options after it apply to it")
    p.add_argument("--map", dest="map", action=_Event, metavar="COLUMN=TOPIC", required=True,
                   help="write COLUMN to TOPIC (repeatable)")
    p.add_argument("--time-column", dest="time", action=_Event, metavar="COLUMN",
                   help="time column in seconds (default: the first column)")
    p.add_argument("--scale", dest="scale", action=_Event, metavar="COLUMN=K",
                   help="multiply COLUMN by K before writing (repeatable)")
    p.add_argument("--out", type=Path, required=True, help="the bag directory to create")
    p.add_argument("--epoch", type=float, default=None,
                   help=f"seconds added to relative times (default {DEFAULT_EPOCH_S})")
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run, events=None)


def _split(text: str, what: str) -> tuple[str, str]:
    col, sep, rest = text.rpartition("=")
    if not sep or not col.strip() or not rest.strip():
        raise UserError(f"--{what} expects COLUMN={'TOPIC' if what == 'map' else 'K'}, got {text!r}")
    return col.strip(), rest.strip()


def _groups(args: argparse.Namespace) -> list[_Group]:
    groups = [_Group(args.file)]
    for kind, value in args.events or []:
        g = groups[-1]
        if kind == "csv":
            groups.append(_Group(value))
        elif kind == "map":
            g.maps.append(_split(value, "map"))
        elif kind == "scale":
            col, k = _split(value, "scale")
            try:
                g.scales[col] = float(k)
            except ValueError:
                raise UserError(f"--scale {value}: {k!r} is not a number") from None
            if not math.isfinite(g.scales[col]):
                raise UserError(f"--scale {value}: the factor must be finite")
        elif kind == "time":
            g.time_column = value.strip()
    for g in groups:
        if not g.maps:
            raise UserError(f"{g.path}: no --map for this file")
    return groups


def _column(path: Path, header: list[str], spec: str) -> tuple[int, str]:
    """(0-based index, name for messages) of a column given by header text or 1-based number."""
    if spec in header:
        return header.index(spec), repr(spec)
    if spec.isdigit():
        i = int(spec)
        if 1 <= i <= len(header):
            return i - 1, f"{i} ({header[i - 1]!r})" if header[i - 1] else str(i)
        raise UserError(f"{path}: row 1: no column {i} (the file has {len(header)} columns)")
    listed = ", ".join(f"{i + 1}={h!r}" for i, h in enumerate(header[:12]))
    raise UserError(f"{path}: row 1: no column {spec!r} (columns: {listed})")


def _read(path: Path) -> list[list[str]]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            return list(csv.reader(fh))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise UserError(f"{path}: not a readable CSV file ({exc})") from None


def _number(path: Path, row: list[str], r: int, idx: int, name: str) -> float:
    if idx >= len(row):
        raise UserError(f"{path}: row {r}, column {name}: missing (the row has {len(row)} cells)")
    cell = row[idx].strip()
    try:
        v = float(cell)
    except ValueError:
        raise UserError(f"{path}: row {r}, column {name}: not a number ({cell!r})") from None
    if not math.isfinite(v):
        raise UserError(f"{path}: row {r}, column {name}: not finite ({cell!r})")
    return v


def load_group(g: _Group) -> tuple[list[float], dict[str, list[float]]]:
    """(times in s, topic → values) of one CSV group; every problem names its row and column."""
    from tire_start_ros.bags.topics import DIAGNOSTICS, topic_type

    rows = _read(g.path)
    if not rows:
        raise UserError(f"{g.path}: empty file")
    header = [h.strip() for h in rows[0]]
    ti, tname = _column(g.path, header, g.time_column)
    cols: list[tuple[str, int, str, float]] = []
    for col, topic in g.maps:
        try:
            if topic_type(topic) == DIAGNOSTICS:
                raise KeyError(topic)
        except KeyError:
            from tire_start_ros.bags.topics import VALUE_TOPICS

            raise UserError(f"--map {col}={topic}: not a topic of the contract "
                            f"(choose from {', '.join(VALUE_TOPICS)})") from None
        idx, name = _column(g.path, header, col)
        scale = g.scales.get(col, 1.0)
        cols.append((topic.strip("/"), idx, name, scale))
    for col in g.scales:
        if col not in {c for c, _ in g.maps}:
            raise UserError(f"--scale {col}=...: column {col!r} is not mapped in {g.path}")
    data = [r for r in rows[1:] if any(c.strip() for c in r)]
    if not data:
        raise UserError(f"{g.path}: no data rows after the header")
    times: list[float] = []
    values: dict[str, list[float]] = {c[0]: [] for c in cols}
    prev = -math.inf
    for r, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        t = _number(g.path, row, r, ti, tname)
        if t <= prev:
            raise UserError(f"{g.path}: row {r}, column {tname}: time does not increase "
                            f"({t:g} s after {prev:g} s)")
        prev = t
        times.append(t)
        for topic, idx, name, scale in cols:
            values[topic].append(_number(g.path, row, r, idx, name) * scale)
    return times, values


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.bags.cdr import encode_value  # the CDR without rclpy: a plain install imports too
    from tire_start_ros.bags.topics import qualify, topic_type
    from tire_start_ros.bags.writer import BagWriteError, BagWriter

    groups = _groups(args)
    seen: dict[str, Path] = {}
    for g in groups:
        for _, topic in g.maps:
            key = topic.strip("/")
            if key in seen:
                raise UserError(f"topic {key} is mapped twice ({seen[key]} and {g.path})")
            seen[key] = g.path
    loaded = [load_group(g) for g in groups]
    if args.out.exists():
        raise UserError(f"{args.out} already exists; choose a new bag path")
    first = min(ts[0] for ts, _ in loaded)
    epoch = args.epoch if args.epoch is not None else (0.0 if first >= _ABSOLUTE_S else DEFAULT_EPOCH_S)
    if not math.isfinite(epoch):
        raise UserError("--epoch must be finite")
    out_of_range = UserError("times out of range for a bag (before 1970 or after 2262)")
    if not abs(epoch) < BAG_TIME_LIMIT_S:
        raise out_of_range
    epoch_ns = int(round(epoch * 1e9))
    events = []
    for ts, vals in loaded:
        if ts and not (abs(ts[0]) < BAG_TIME_LIMIT_S and abs(ts[-1]) < BAG_TIME_LIMIT_S):
            raise out_of_range  # checked before converting: 1e299 s is finite, its nanoseconds are not
        ns = [epoch_ns + int(round(t * 1e9)) for t in ts]
        for topic, vs in vals.items():
            events += [(n, topic, v) for n, v in zip(ns, vs, strict=True)]
    events.sort(key=lambda e: e[0])  # stable: equal times keep file and column order
    if events and (events[0][0] < 0 or events[-1][0] >= 2**63):
        raise out_of_range
    try:
        with BagWriter(args.out, compression=args.compression, wall_clock=False) as w:
            for topic in seen:
                w.add_topic(topic, topic_type(topic))
            for n, topic, v in events:
                w.write(topic, encode_value(topic_type(topic), v, n), n)
            counts = w.counts
    except BagWriteError as exc:
        raise UserError(str(exc)) from None
    doc = {"out": str(args.out), "epoch_s": epoch,
           "topics": {qualify(t): counts[qualify(t)] for t in seen},
           "start_ns": events[0][0], "end_ns": events[-1][0]}
    if args.json:
        print_json(doc)
    else:
        for t, n in doc["topics"].items():
            print(f"{t}: {n} messages")
        print(f"wrote {args.out}")
    return 0
