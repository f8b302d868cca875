"""``tire-start info``: what a bag holds (topics, types, counts, time span), with recovery."""

from __future__ import annotations

import argparse

from tire_start_ros.cli.common import UserError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="topics, types, counts and time span of a bag",
                       description="Summarise a rosbag2 directory or .mcap file. A damaged file "
                       "(killed recorder, full disk) is recovered chunk by chunk, with a warning.")
    p.add_argument("bag", help="a rosbag2 directory or an .mcap file")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tire_start_ros.bags.reader import BagError
    from tire_start_ros.cli.bag_open import open_bag, print_warnings

    reader = open_bag(args.bag, "info")
    seen = len(reader.warnings)
    try:
        span = reader.time_range_ns()  # reads every message: finds corrupt chunks too
    except BagError as exc:
        raise UserError(str(exc)) from None
    print_warnings(reader, "info", seen)
    doc = {
        "path": str(args.bag),
        "message_count": reader.message_count,
        "start_ns": span[0] if span else None,
        "end_ns": span[1] if span else None,
        "duration_s": (span[1] - span[0]) / 1e9 if span else 0.0,
        "topics": {t: {"type": ty, "count": n} for t, (ty, n) in reader.topics().items()},
        "recovered": reader.recovered,
        "warnings": reader.warnings,
    }
    if args.json:
        print_json(doc)
        return 0
    print(f"bag:       {args.bag}")
    print(f"messages:  {doc['message_count']}")
    print(f"duration:  {doc['duration_s']:.3f} s")
    width = max((len(t) for t in doc["topics"]), default=0)
    for t, v in doc["topics"].items():
        print(f"  {t:<{width}}  {v['count']:>9}  {v['type']}")
    return 0
