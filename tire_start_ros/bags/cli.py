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
    prefix = f"tire-start {command}: " if command else "tire-start: "
    for w in reader.warnings:
        print(f"{prefix}warning: {w}", file=sys.stderr)
    return reader
