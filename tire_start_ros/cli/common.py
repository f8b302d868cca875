"""What every subcommand shares: the user-error type and the one JSON document on stdout."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
from typing import Any

from tire_start_ros.node.entry import missing_ros

__all__ = ["RosSession", "UserError", "missing_ros", "print_json", "require_ros"]


class UserError(Exception):
    """A mistake in the command line or its input files: reported in one line, exit 2."""


def require_ros() -> None:
    """Stop a live command in one line (UserError) when ROS 2 is not there.

    The offline commands (simulate, replay, diagnose, ...) work from a plain install; only the
    ones that talk DDS need the ``[ros]`` extra (contract §6).
    """
    why = missing_ros()
    if why is not None:
        raise UserError(why)


def print_json(doc: Any) -> None:
    """The one JSON document a ``--json`` command writes on stdout."""
    json.dump(doc, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


class RosSession:
    """A private rclpy context for a command that publishes or records until told to stop.

    SIGINT and SIGTERM set ``stop["flag"]`` instead of raising, so the command finishes its bag or
    its progress line; :meth:`close` shuts the context down and restores the signal handlers.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        self.stop = {"flag": False}
        self._old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.context = rclpy.Context()
        try:
            rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        except BaseException:
            self._restore()
            raise

    def _on_signal(self, signum: int, frame: Any) -> None:
        self.stop["flag"] = True

    def _restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    def close(self) -> None:
        with contextlib.suppress(Exception):  # shutting down after an error
            self.context.try_shutdown()
        self._restore()
