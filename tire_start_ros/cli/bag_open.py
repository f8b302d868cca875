"""What the command-line tools share for bags: open one, warn in one line, never a traceback."""

from __future__ import annotations

import sys
from pathlib import Path

from tire_start_ros.bags.reader import BagError, BagReader
from tire_start_ros.cli.common import UserError


def open_bag(path: str | Path, command: str = "") -> BagReader:
    """A BagReader; BagError becomes a UserError, and each warning is one line on stderr."""
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    print_warnings(reader, command)
    return reader


def print_warnings(reader: BagReader, command: str = "", start: int = 0) -> int:
    """Print ``reader.warnings[start:]`` one line each; returns how many there are now.

    Opening a bag finds the damage to its summary; a corrupt chunk is found only when it is read,
    so the tools call this again after reading."""
    prefix = f"tire-start {command}: " if command else "tire-start: "
    for w in reader.warnings[start:]:
        print(f"{prefix}warning: {w}", file=sys.stderr)
    return len(reader.warnings)
