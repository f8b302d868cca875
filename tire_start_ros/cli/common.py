"""What every subcommand shares: the user-error type and the one JSON document on stdout."""

from __future__ import annotations

import json
import sys
from typing import Any


class UserError(Exception):
    """A mistake in the command line or its input files: reported in one line, exit 2."""


def print_json(doc: Any) -> None:
    """The one JSON document a ``--json`` command writes on stdout."""
    json.dump(doc, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")
