"""``tire-start``: one entry point, one module per subcommand (contract §4).

Each subcommand module has ``register(subparsers)``, which adds its parser and sets
``func=run``. A user mistake raises :class:`UserError` (or ``ParameterError``/``ValueError`` from the
core) and is printed as one line on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

# The model's matrices are 4x4 to 7x7: BLAS worker threads only spin and take the second core
# from the rest of the stack. One thread unless the user says otherwise (before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from collections.abc import Sequence

from tire_start_ros import __version__
from tire_start_ros.cli.common import UserError, print_json
from tire_start_ros.core.errors import ParameterError

__all__ = ["UserError", "main", "print_json"]

# Subcommand modules, in the order `--help` lists them.
SUBCOMMANDS = ("simulate", "reproduce", "warmup", "record", "play", "replay", "import_csv", "info", "monitor",
               "diagnose", "synth", "fleet")


def subcommands_for(argv: Sequence[str]) -> tuple[str, ...]:
    """The subcommand modules to import for this command line.

    Importing all of them costs ~0.5 s (``synth`` alone pulls in scipy.signal), more than
    ``tire-start simulate`` needs for a small run. When the first non-option word names a
    subcommand (module ``import_csv`` is command ``import-csv``), only its module is imported;
    otherwise (``--help``, no command, a typo) all are, so the listing and the "invalid choice"
    message show every subcommand.
    """
    word = next((a for a in argv if not a.startswith("-")), None)
    only = tuple(n for n in SUBCOMMANDS if n.replace("_", "-") == word)
    return only or SUBCOMMANDS


def build_parser(subcommands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser with ``subcommands`` (default: all of :data:`SUBCOMMANDS`) registered."""
    parser = argparse.ArgumentParser(
        prog="tire-start",
        description="Quarter car with a cold-start tire: simulate, reproduce the seed paper, "
        "model the warm-up, and (with ROS 2) run, record and analyse.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS if subcommands is None else subcommands:
        importlib.import_module(f"tire_start_ros.cli.{name}").register(sub)
    return parser


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail a second time."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(subcommands_for(argv))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # `tire-start info BAG | head`: the reader stopped reading, not an error
        _quiet_stdout()
        return 128 + signal.SIGPIPE  # what a process killed by SIGPIPE reports, as `cat` does
    except (UserError, ParameterError, ValueError, OSError) as exc:
        print(f"tire-start {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tire-start {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
