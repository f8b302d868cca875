"""``tire-start``: one entry point, one module per subcommand (contract §4).

Each subcommand module has ``register(subparsers)``, which adds its parser and sets
``func=run``. A user mistake raises :class:`UserError` (or ``ParameterError``/``ValueError`` from the
core) and is printed as one line on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# The model's matrices are 4x4 to 7x7: BLAS worker threads only spin and take the second core
# from the rest of the stack. One thread unless the user says otherwise (before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from collections.abc import Sequence

from tire_start_ros import __version__
from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.model.params import ParameterError

__all__ = ["UserError", "main", "print_json"]

# Subcommand modules, in the order `--help` lists them.
SUBCOMMANDS = ("simulate", "reproduce", "warmup", "record", "play", "replay", "import_csv", "info", "monitor",
               "diagnose", "synth")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tire-start",
        description="Quarter car with a cold-start tire: simulate, reproduce the seed paper, "
        "model the warm-up, and (with ROS 2) run, record and analyse.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"tire_start_ros.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ParameterError, ValueError, OSError) as exc:
        print(f"tire-start {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tire-start {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
