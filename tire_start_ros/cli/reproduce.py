"""``tire-start reproduce``: the seed's Figures 3-6 and its normal-vs-adverse table."""

from __future__ import annotations

import argparse
from pathlib import Path

from tire_start_ros.cli.common import print_json
from tire_start_ros.paper.reproduce import markdown_table, reproduce


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="the seed's Figures 3-6 (unit step, normal vs adverse) and a table of modes and amplitudes",
    )
    p.add_argument("--out", type=Path, default=Path("reproduce_out"), help="folder for PNGs and table.md")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    doc = reproduce(args.out)
    if args.json:
        print_json(doc)
        return 0
    print(markdown_table(doc["table"]))  # type: ignore[arg-type]
    check = doc["toeplitz_check"]
    print(f"\nconvolution vs dense Toeplitz (eq. 8) on the first {check['window_s']} s: "  # type: ignore[index]
          f"max relative difference {check['max_relative_difference']:.2e}")  # type: ignore[index]
    print(f"figures: {', '.join(doc['figures'])}")  # type: ignore[arg-type]
    return 0
